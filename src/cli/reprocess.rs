//! `fgmcal reprocess`: the whole chain for every spacecraft and instrument of an
//! archive, skipping what is up to date.

use chrono::NaiveDate;
use fgmcal::io::product::Format;
use fgmcal::pipeline::reprocess::{reprocess_with, Options, Progress, Report};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Mutex;

#[derive(clap::Args)]
pub struct Args {
    /// L1 archive root.
    #[arg(long)]
    l1: PathBuf,
    /// Output root.
    #[arg(long)]
    out: PathBuf,
    /// Pipeline parameters (TOML; see `fgmcal config --print-defaults`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(flatten)]
    select: crate::cli::Selection,
    /// First UTC day to make products for, YYYY-MM-DD (the orbits overlapping the
    /// days are processed whole; see docs/reprocess.md).
    #[arg(long, value_name = "DATE")]
    from: Option<NaiveDate>,
    /// Last UTC day to make products for, YYYY-MM-DD, inclusive.
    #[arg(long, value_name = "DATE")]
    to: Option<NaiveDate>,
    /// Product formats, comma-separated: nc, cdf, h5 (default: products.formats of
    /// the configuration, nc,cdf).
    #[arg(long, value_delimiter = ',')]
    format: Option<Vec<Format>>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
}

/// One bar per instrument and stage, kept on screen when done.
struct Bars {
    multi: MultiProgress,
    bars: Mutex<HashMap<String, ProgressBar>>,
}

impl Bars {
    fn new() -> Bars {
        Bars {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
            bars: Mutex::new(HashMap::new()),
        }
    }

    fn update(&self, p: &Progress) {
        let key = format!("{} {} {}", p.spacecraft, p.instrument, p.stage);
        let Ok(mut bars) = self.bars.lock() else {
            return;
        };
        let pb = bars.entry(key.clone()).or_insert_with(|| {
            let unit = match p.stage {
                "offsets" => "orbits",
                "tables" => "day passes",
                _ => "days",
            };
            let pb = self.multi.add(crate::cli::progress(p.total.max(1), &key));
            pb.set_message(unit);
            pb
        });
        pb.set_length(p.total.max(1));
        pb.set_position(p.done);
        if p.done >= p.total && p.done > 0 {
            pb.finish();
        }
    }

    fn finish(&self) {
        if let Ok(bars) = self.bars.lock() {
            for b in bars.values() {
                if !b.is_finished() {
                    b.finish();
                }
            }
        }
    }
}

fn print_report(r: &Report) {
    // Columns as in the rows below; w/s: written/skipped.
    println!("instrument orbits intervals   good rows/orbit jumps  products w/s offsets w/s  vectors  time offsets/l2pre/tables/l2 (s)");
    for i in &r.instruments {
        println!(
            "{:<10} {:>6} {:>9} {:>5.1}% {:>5.1}/{:<4} {:>5} {:>6}/{:<6} {:>4}/{:<4} {:>8}  {:.1} / {:.1} / {:.1} / {:.1}",
            format!("{} {}", i.spacecraft, i.instrument),
            i.orbits,
            i.intervals,
            100.0 * i.good_fraction,
            i.rows_per_orbit_mean,
            i.rows_per_orbit_max,
            i.jumps,
            i.products_written,
            i.products_skipped,
            i.offsets_written,
            i.offsets_skipped,
            i.vectors,
            i.times.offsets_s,
            i.times.l2pre_s,
            i.times.tables_s,
            i.times.l2_s
        );
        for n in &i.notes {
            println!("  note: {n}");
        }
    }
    if !r.removed_temp_files.is_empty() {
        println!(
            "removed {} temporary file(s) left by an interrupted run",
            r.removed_temp_files.len()
        );
    }
    let written: usize = r.instruments.iter().map(|i| i.products_written).sum();
    let skipped: usize = r.instruments.iter().map(|i| i.products_skipped).sum();
    if r.nothing_to_do {
        println!(
            "nothing to do: everything was up to date ({skipped} products skipped, nothing written)"
        );
    } else {
        println!("{written} products written, {skipped} skipped (up to date)");
    }
    println!(
        "{} instrument(s) in {:.1} s on {} thread(s)",
        r.instruments.len(),
        r.total_s,
        r.threads
    );
    for e in &r.errors {
        println!("error: {e}");
    }
}

pub fn run(a: Args) -> i32 {
    if let Some(n) = a.jobs {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global();
    }
    let mut cfg = match crate::cli::config::load(a.config.as_deref()) {
        Ok(c) => c,
        Err(rc) => return rc,
    };
    if let Some(f) = &a.format {
        cfg.products.formats = f.clone();
    }
    let archive = match crate::cli::scan_archive(&a.l1) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let bars = Bars::new();
    let opts = Options {
        select: &|sc, inst| a.select.matches(sc, inst),
        from: a.from,
        to: a.to,
    };
    let r = reprocess_with(&archive, &a.out, &opts, &cfg, &|p| bars.update(p));
    bars.finish();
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
        print_report(&report);
    }
    i32::from(!report.errors.is_empty())
}
