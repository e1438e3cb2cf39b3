//! The in-flight spin-harmonic estimates of a simulated archive against the
//! simulator's true sensor (docs/spin-harmonics.md §7).
//!
//! `spincal_diag OUT SC INST [SEED] [FIRST_DAY]`: OUT is a run's output with its
//! offsets products (e.g. build/accuracy-1x/out-mms1-afg), the prior is read from
//! the archive beside it (OUT/../sim/l1/SC/INST/cal). Prints per orbit and range the
//! estimate over `spincal.window_orbits` orbits (as the final table takes it), its σ
//! and its error against the truth and against the truth's equivalent in the prior's
//! unobservables (the values that leave no harmonic with the prior's G3, common gain
//! and phase: what a perfect estimate gives), and the fraction within 2σ.

use chrono::NaiveDate;
use fgmcal::pipeline::spincal_orbit::OrbitInFlight;
use fgmcal::products::dynoff;
use fgmcal::sim::instrument::InstModel;
use fgmcal::spincal::{self, Observed, SpinCalConfig};
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(a.get(1).ok_or("OUT")?);
    let (sc, inst) = (a.get(2).ok_or("SC")?, a.get(3).ok_or("INST")?);
    let seed: u64 = a.get(4).map_or(Ok(1), |s| s.parse())?;
    let first =
        NaiveDate::parse_from_str(a.get(5).map_or("2016-07-01", |s| s.as_str()), "%Y-%m-%d")?;
    let cal = out.join("../sim/l1").join(sc).join(inst).join("cal");
    let prior_path = std::fs::read_dir(&cal)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "csv"))
        .ok_or("no prior")?;
    let prior = fgmcal::l1::read_prior(&prior_path)?;
    let model = InstModel::generate(
        seed,
        sc.parse()?,
        inst.parse()?,
        Tt2000::from_date(first)?.0,
    );
    let truth = [Observed::of(&model.cal_low), Observed::of(&model.cal_high)];
    let equivalent = |range: usize| -> Result<Observed, Box<dyn std::error::Error>> {
        let r = if range == 0 {
            FieldRange::Low
        } else {
            FieldRange::High
        };
        let t = if range == 0 {
            model.cal_low
        } else {
            model.cal_high
        };
        let mut cur = prior.rows_of(r).next().ok_or("no prior row")?.params;
        for _ in 0..4 {
            let o = spincal::observables(&spincal::error_matrix(&cur, &t)?);
            cur = spincal::moved(&cur, spincal::solve_step(&cur, o)?.0);
        }
        Ok(Observed::of(&cur))
    };
    let equiv = [equivalent(0)?, equivalent(1)?];
    let mut files: Vec<PathBuf> = std::fs::read_dir(out.join(sc).join(inst).join("offsets"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "nc"))
        .collect();
    files.sort();
    let cfg = SpinCalConfig::default();
    let names = ["G2/G1", "orth deg", "U3a", "U3b"];
    let (mut within, mut n) = ([0usize; 4], [0usize; 4]);
    let mut worst = [0.0f64; 4];
    let read: Vec<dynoff::OrbitOffsets> = files
        .iter()
        .map(|p| dynoff::read(p))
        .collect::<Result<_, _>>()?;
    let half = cfg.window_orbits.saturating_sub(1) / 2;
    let (mut within_eq, mut worst_eq) = ([0usize; 4], [0.0f64; 4]);
    for o in &read {
        let rows: Vec<_> = read
            .iter()
            .filter(|q| q.orbit.abs_diff(o.orbit) as usize <= half)
            .flat_map(|q| q.rows.iter().cloned())
            .collect();
        let mid = Tt2000(o.orbit_start / 2 + o.orbit_end / 2);
        let f = OrbitInFlight::from_rows(&rows, &prior, mid, &cfg);
        for (r, e) in f.ranges.iter().enumerate() {
            let Some(e) = e else { continue };
            let (ev, tv, qv) = (e.estimate.values(), truth[r].values(), equiv[r].values());
            let mut line = format!("orbit {} range {r} n {:3}", o.orbit, e.combined.n);
            for k in 0..4 {
                let (err, erq) = (ev[k] - tv[k], ev[k] - qv[k]);
                line += &format!(
                    " | {} err {:+.1e} (equiv {:+.1e}) σ {:.1e}{}",
                    names[k],
                    err,
                    erq,
                    e.sigma[k],
                    if e.applied[k] { "" } else { " (not applied)" }
                );
                n[k] += 1;
                within[k] += usize::from(err.abs() <= 2.0 * e.sigma[k]);
                within_eq[k] += usize::from(erq.abs() <= 2.0 * e.sigma[k]);
                worst[k] = worst[k].max(err.abs());
                worst_eq[k] = worst_eq[k].max(erq.abs());
            }
            line += &format!(
                " | chi2/dof {:.2} {:.2}",
                e.combined.chi2_dof[0], e.combined.chi2_dof[1]
            );
            println!("{line}");
        }
    }
    for r in 0..2 {
        let (t, q) = (truth[r].values(), equiv[r].values());
        println!(
            "range {r}: the truth's equivalent in the prior's unobservables differs from it by {:+.1e} {:+.1e} {:+.1e} {:+.1e}",
            q[0] - t[0], q[1] - t[1], q[2] - t[2], q[3] - t[3]
        );
    }
    for k in 0..4 {
        println!(
            "{}: {} estimates; against the truth {:.0} % within 2σ, worst |error| {:.2e}; against its equivalent {:.0} %, {:.2e}",
            names[k],
            n[k],
            100.0 * within[k] as f64 / n[k].max(1) as f64,
            worst[k],
            100.0 * within_eq[k] as f64 / n[k].max(1) as f64,
            worst_eq[k]
        );
    }
    Ok(())
}
