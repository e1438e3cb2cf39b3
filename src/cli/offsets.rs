//! `fgmcal offsets`: dynamic spin-plane offsets per interval and the
//! preliminary (orbit-constant) table, per spacecraft and instrument.

use fgmcal::pipeline::offsets_instrument::run_offsets;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    stage: crate::cli::StageArgs,
    /// Only these orbit numbers, comma-separated.
    #[arg(long, value_delimiter = ',')]
    orbits: Vec<i64>,
    /// Machine-readable summary on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> i32 {
    let st = match a.stage.open("offsets", |_| {}) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let (archive, cfg) = (&st.archive, &st.cfg);
    let mut summaries = Vec::new();
    let mut rc = 0;
    for &(sc, inst) in archive.days.keys() {
        if !a.stage.select.matches(sc, inst) {
            continue;
        }
        let pb = crate::cli::progress(1, &format!("{sc} {inst}"));
        let filter = (!a.orbits.is_empty()).then_some(a.orbits.as_slice());
        let r = run_offsets(archive, sc, inst, &a.stage.out, cfg, filter, &|d, n| {
            pb.set_length(n);
            pb.set_position(d);
        });
        pb.finish_and_clear();
        match r {
            Ok(run) => {
                if !a.json {
                    let s = &run.summary;
                    println!(
                        "{sc} {inst}: {} orbits, {} intervals, {} good ({:.1} %), preliminary table {}",
                        s.orbits,
                        s.intervals,
                        s.good,
                        100.0 * s.good as f64 / s.intervals.max(1) as f64,
                        run.preliminary.describe()
                    );
                    for (k, v) in &s.rejected {
                        println!("  rejected {v:5} {k}");
                    }
                    for n in &s.notes {
                        println!("  note: {n}");
                    }
                    for v in &run.prelim_values {
                        println!(
                            "  orbit {:5}: O1 {:+.4} nT, O2 {:+.4} nT from {} good ROI intervals ({:?})",
                            v.orbit, v.o[0], v.o[1], v.n_good, v.source
                        );
                    }
                }
                summaries.push(run.summary);
            }
            Err(e) => {
                eprintln!("error: {sc} {inst}: {e}");
                rc = 1;
            }
        }
    }
    if a.json {
        if let Err(rc) = crate::cli::print_json(&summaries) {
            return rc;
        }
    }
    rc
}
