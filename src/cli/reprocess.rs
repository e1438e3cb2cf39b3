//! `fgmcal reprocess`: the whole chain for every spacecraft and instrument of an
//! archive, skipping what is up to date.

use fgmcal::io::product::Format;
use fgmcal::pipeline::reprocess::reprocess;
use fgmcal::pipeline::Config;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// L1 archive root.
    #[arg(long)]
    l1: PathBuf,
    /// Output root.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    select: crate::cli::Selection,
    /// Product formats, comma-separated: nc, cdf, h5.
    #[arg(long, value_delimiter = ',', default_value = "nc,cdf")]
    format: Vec<Format>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> i32 {
    if let Some(n) = a.jobs {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global();
    }
    let archive = match crate::cli::scan_archive(&a.l1) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let mut cfg = Config::default();
    cfg.products.formats = a.format.clone();
    let pb = crate::cli::progress(1, "reprocess");
    let r = reprocess(
        &archive,
        &a.out,
        &|sc, inst| a.select.matches(sc, inst),
        &cfg,
        &|stage, d, n| {
            pb.set_prefix(stage.to_string());
            pb.set_length(n);
            pb.set_position(d);
        },
    );
    pb.finish_and_clear();
    let report = match r {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    if a.json {
        match serde_json::to_string_pretty(&report) {
            Ok(s) => println!("{s}"),
            Err(e) => {
                eprintln!("error: {e}");
                return 2;
            }
        }
    } else {
        println!("instrument  orbits  intervals  good   rows/orbit  jumps  products written/skipped  time offsets/l2pre/tables/l2 (s)");
        for i in &report.instruments {
            println!(
                "{} {}   {:6} {:10} {:5.1} %  {:5.1} {:3}  {:5}  {:8} / {:<8}  {:.1} / {:.1} / {:.1} / {:.1}",
                i.spacecraft,
                i.instrument,
                i.orbits,
                i.intervals,
                100.0 * i.good_fraction,
                i.rows_per_orbit_mean,
                i.rows_per_orbit_max,
                i.jumps,
                i.products_written,
                i.products_skipped,
                i.times.offsets_s,
                i.times.l2pre_s,
                i.times.tables_s,
                i.times.l2_s
            );
            for n in &i.notes {
                println!("  note: {n}");
            }
            for w in &i.inputs.warnings {
                println!("  warning: {w}");
            }
            for a in &i.accounting {
                println!(
                    "  {}: {} samples read, {} written, {} in up-to-date products, dropped {:?}, {} flagged{}",
                    a.level,
                    a.samples_read,
                    a.samples_written,
                    a.samples_unchanged,
                    a.dropped,
                    a.flagged_any,
                    if a.balanced { "" } else { " (NOT BALANCED)" }
                );
            }
        }
        let written: usize = report.instruments.iter().map(|i| i.products_written).sum();
        if written == 0 && report.errors.is_empty() {
            println!("everything was up to date: nothing written");
        }
        for e in &report.errors {
            println!("error: {e}");
        }
    }
    i32::from(!report.errors.is_empty())
}
