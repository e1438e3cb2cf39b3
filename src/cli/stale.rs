//! `fgmcal stale --out ROOT`: the current products a run with the current
//! configuration and software would make again, and why.

use fgmcal::catalogue::stale::{stale, StaleOptions};
use fgmcal::io::dataset::Format;
use fgmcal::provenance::Software;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output root.
    #[arg(long)]
    out: PathBuf,
    /// L1 archive root (default: the one the catalogue recorded for its newest run).
    #[arg(long)]
    l1: Option<PathBuf>,
    /// Configuration file (TOML, as `reprocess --config`; missing keys take their defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Product formats the run would write, as `reprocess --format`.
    #[arg(long, value_delimiter = ',', default_value = "nc,cdf")]
    format: Vec<Format>,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> i32 {
    // The same TOML file `reprocess --config` reads, so the parameters compare.
    let mut cfg = match crate::cli::config::load(a.config.as_deref()) {
        Ok(c) => c,
        Err(rc) => return rc,
    };
    cfg.products.formats = a.format.clone();
    let cat = match crate::cli::refresh_catalogue(&a.out) {
        Ok(c) => c,
        Err(rc) => return rc,
    };
    let report = match stale(
        &cat,
        &StaleOptions {
            l1_root: a.l1.clone(),
            parameters: cfg.recorded_parameters(),
            software: Software::this(),
        },
    ) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    if a.json {
        return crate::cli::print_json(&report).map_or_else(|rc| rc, |()| 0);
    }
    for s in &report.stale {
        println!("{}", s.product.path);
        for r in &s.reasons {
            println!("  {:<10} {}", r.rule, r.detail);
        }
    }
    for n in &report.notes {
        println!("note: {n}");
    }
    println!(
        "{} of {} current products are stale",
        report.stale.len(),
        report.checked
    );
    0
}
