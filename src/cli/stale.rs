//! `fgmcal stale --out ROOT`: the plan of the next `reprocess`, exactly: every
//! file it would write, with the reasons. It is `reprocess --dry-run`: the offsets
//! of changed orbits and the tables are computed, nothing is written.
//! `--from-catalogue` gives the older, cheaper view from the catalogue alone
//! (superseded inputs and tables, no refit), which can differ from the plan.

use fgmcal::catalogue::stale::{stale, StaleOptions};
use fgmcal::io::dataset::Format;
use fgmcal::pipeline::reprocess::{reprocess_with, Options};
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
    #[command(flatten)]
    select: crate::cli::Selection,
    /// Product formats the run would write, as `reprocess --format`.
    #[arg(long, value_delimiter = ',', default_value = "nc,cdf")]
    format: Vec<Format>,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
    /// Also estimate the time the run would take (see docs/reprocess.md).
    #[arg(long)]
    cost: bool,
    /// The catalogue's view only: current products whose recorded inputs or tables
    /// were superseded (no refit; an approximation of the plan).
    #[arg(long)]
    from_catalogue: bool,
}

/// The time estimate of `stale --cost`.
#[derive(serde::Serialize)]
struct Cost {
    /// What the dry run took: the offsets of the changed orbits and the tables,
    /// which the run computes again.
    computed_s: f64,
    /// Products the run would write.
    product_files: usize,
    /// Seconds per file written by the newest run of this tree that wrote any.
    seconds_per_file: Option<f64>,
    /// computed_s + product_files × seconds_per_file.
    estimate_s: Option<f64>,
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
    if a.from_catalogue {
        return from_catalogue(&a, &cat, &cfg);
    }
    let l1 = match a
        .l1
        .clone()
        .map_or_else(|| cat.last_l1_root(), |p| Ok(Some(p)))
    {
        Ok(Some(p)) => p,
        Ok(None) => {
            eprintln!(
                "error: {}: the catalogue names no L1 archive; give --l1 ROOT",
                a.out.display()
            );
            return 2;
        }
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let archive = match crate::cli::scan_archive(&l1) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let select = |sc, inst| a.select.matches(sc, inst);
    let opts = Options {
        dry_run: true,
        ..Options::new(&select)
    };
    let report = match reprocess_with(&archive, &a.out, &opts, &cfg, &|_| {}) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let cost = a.cost.then(|| {
        let product_files = report
            .planned
            .iter()
            .flatten()
            .filter(|p| p.kind == "l2pre" || p.kind == "l2")
            .count();
        let rate = cat.seconds_per_file().ok().flatten();
        Cost {
            computed_s: report.total_s,
            product_files,
            seconds_per_file: rate,
            estimate_s: rate.map(|r| report.total_s + r * product_files as f64),
        }
    });
    if a.json {
        let v = serde_json::json!({
            "planned": report.planned.clone().unwrap_or_default(),
            "errors": &report.errors,
            "cost": cost,
        });
        return crate::cli::print_json(&v).map_or_else(|rc| rc, |()| 0);
    }
    crate::cli::reprocess::print_plan(&report);
    if let Some(c) = cost {
        match (c.seconds_per_file, c.estimate_s) {
            (Some(r), Some(e)) => println!(
                "cost: about {e:.0} s ({:.1} s of offsets and tables, as this plan took, and {} product files at {r:.2} s each, the rate of the newest run here)",
                c.computed_s, c.product_files
            ),
            _ => println!(
                "cost: {:.1} s of offsets and tables, and {} product files (no earlier run here to take a rate from)",
                c.computed_s, c.product_files
            ),
        }
    }
    0
}

fn from_catalogue(
    a: &Args,
    cat: &fgmcal::catalogue::Catalogue,
    cfg: &fgmcal::pipeline::Config,
) -> i32 {
    let report = match stale(
        cat,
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
        "{} of {} current products are stale (from the catalogue alone; `fgmcal stale` without --from-catalogue gives the run's plan)",
        report.stale.len(),
        report.checked
    );
    0
}
