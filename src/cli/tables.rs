//! `fgmcal tables`: the temperature model and the final (linear) tables, from
//! the dynamic-offset products on disk.

use fgmcal::pipeline::offsets_instrument::load_prior;
use fgmcal::pipeline::plan::plan_orbits;
use fgmcal::pipeline::products_instrument::read_offsets;
use fgmcal::pipeline::tables::run_tables;
use fgmcal::pipeline::InstrumentJob;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Root holding the dynamic-offset products (written by `fgmcal offsets`).
    #[arg(long)]
    offsets: PathBuf,
    #[command(flatten)]
    stage: crate::cli::StageArgs,
}

pub fn run(a: Args) -> i32 {
    let st = match a.stage.open("tables", |_| {}) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let (archive, cfg) = (&st.archive, &st.cfg);
    let mut rc = 0;
    // Instruments are independent: fitted in parallel, reported in order.
    let jobs: Vec<_> = archive
        .days
        .iter()
        .filter(|((sc, inst), _)| a.stage.select.matches(*sc, *inst))
        .collect();
    use rayon::prelude::*;
    let results: Vec<_> = jobs
        .par_iter()
        .map(|(&(sc, inst), days)| {
            let r = (|| -> Result<_, Box<dyn std::error::Error>> {
                let (prior, prior_ref) = load_prior(archive, sc, inst)?;
                let mut parents = vec![prior_ref];
                let plan = plan_orbits(days, cfg)?;
                let (offs, refs) = read_offsets(&a.offsets, sc, inst)?;
                parents.extend(refs);
                let job = InstrumentJob::new(archive, sc, inst, &a.stage.out, cfg);
                Ok(run_tables(&job, &plan, &offs, &prior, &parents)?)
            })();
            (sc, inst, r.map_err(|e| e.to_string()))
        })
        .collect();
    for (sc, inst, r) in results {
        match r {
            Ok(t) => {
                println!(
                    "{sc} {inst}: final table {} ({} low-range rows, max deviation {:.2} pT)",
                    t.tables.describe(),
                    t.knots.len(),
                    t.max_deviation_nt * 1e3
                );
                println!("  orbit  rows  max dev (pT)  jumps  eclipse branch");
                for o in &t.per_orbit {
                    println!(
                        "  {:5} {:5} {:13.2} {:6} {:14.1} %",
                        o.orbit,
                        o.rows,
                        o.max_deviation_nt * 1e3,
                        o.jumps,
                        100.0 * o.eclipse_fraction
                    );
                }
                println!("  {} eclipses (from the ephemeris):", t.eclipses.len());
                println!("  start (UTC)                     duration (s)  umbra (s)  penumbra (s)  drives the model  dT_S/dt stretch - half-light entry/exit (s)");
                for e in &t.eclipses {
                    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:+.0}"));
                    println!(
                        "  {:30} {:12.0} {:10.0} {:13.0}  {:16}  {} / {}{}",
                        e.start,
                        e.duration_s,
                        e.umbra_s,
                        e.penumbra_s,
                        if e.thermal { "yes" } else { "no" },
                        f(e.stretch_entry_s),
                        f(e.stretch_exit_s),
                        if e.truncated {
                            " (cut by the ephemeris)"
                        } else {
                            ""
                        }
                    );
                }
                for j in &t.model.jumps {
                    println!(
                        "  jump at {} (orbit {} -> {}): dO1 {:+.1} ± {:.1} pT, dO2 {:+.1} ± {:.1} pT",
                        fgmcal::time::Tt2000(j.t),
                        j.orbit_before,
                        j.orbit_after,
                        j.d[0] * 1e3,
                        j.sigma[0] * 1e3,
                        j.d[1] * 1e3,
                        j.sigma[1] * 1e3
                    );
                }
            }
            Err(e) => {
                eprintln!("error: {sc} {inst}: {e}");
                rc = 1;
            }
        }
    }
    rc
}
