//! Does the temperature model overfit? Hold out one whole orbit at a time: fit the
//! model without that orbit's dynamic offsets (the orbit stays in the plan, so its
//! 7-orbit window is fitted on the 6 others), and score o(t) against the simulator's
//! true O1, O2 on the held-out orbit, beside the score of the fit that saw it.
//!
//! `holdout DIR [SC:INST,...]`: DIR is a `make accuracy` folder (its `sim/` is
//! used, nothing else is read). Figures: rms of o(t) − truth over the low-range
//! samples of the orbit in the sunlit ROI, and within the eclipses and the 30 min
//! after each exit, both components, after taking out the orbit's mean error per
//! component. Without its data an orbit between two jumps has no level at all (the
//! level of a segment is only seen in its own data), so the raw error of a held-out
//! orbit next to a jump is that jump; the shape is what the other orbits predict.
//! The raw figure is printed too.

use fgmcal::l1::Archive;
use fgmcal::pipeline::offsets_instrument::run_offsets;
use fgmcal::pipeline::tables::fit_model;
use fgmcal::pipeline::Config;
use fgmcal::pipeline::InstrumentJob;
use fgmcal::sim::{read_events, read_truth_day};
use std::path::{Path, PathBuf};

const MIN: i64 = 60_000_000_000;

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(d)
        .map(|rd| rd.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    v.retain(|p| p.extension().is_some_and(|e| e == "nc"));
    v.sort();
    v
}

fn rms(s: (f64, usize)) -> f64 {
    (s.0 / s.1.max(1) as f64).sqrt()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(a.get(1).map_or("build/accuracy-1x", |s| s.as_str()));
    let only: Option<Vec<String>> = a.get(2).map(|s| s.split(',').map(String::from).collect());
    let archive = Archive::scan(&dir.join("sim/l1"))?;
    let mut cfg = Config::default();
    cfg.products.formats = vec![fgmcal::io::dataset::Format::Nc];
    // ACC_TEMPMODEL (JSON) sets temperature-model parameters, as in accuracy_week.
    if let Ok(j) = std::env::var("ACC_TEMPMODEL") {
        cfg.tempmodel = serde_json::from_str(&j)?;
    }
    println!("orbit held out: rms of o(t) − truth (pT) less the orbit's mean, sunlit ROI and eclipse + 30 min after exit, fitted with / without the orbit");
    let mut total = [(0.0, 0usize); 4];
    for &(s, i) in archive.days.keys() {
        if only
            .as_ref()
            .is_some_and(|o| !o.contains(&format!("{s}:{i}")))
        {
            continue;
        }
        let out = dir.join(format!("holdout-{s}-{i}"));
        let _ = std::fs::remove_dir_all(&out);
        let off = run_offsets(&archive, s, i, &out, &cfg, None, &|_, _| {})?;
        let tdir = dir.join("sim/truth").join(s.to_string()).join(i.as_str());
        let ev = read_events(&tdir.join(format!("{s}_{i}_truth_events.json")))?;
        let (mut tt, mut to, mut tr) = (vec![], vec![], vec![]);
        for p in walk(&tdir) {
            let d = read_truth_day(&p)?;
            tt.extend(d.epoch);
            to.extend(d.offsets);
            tr.extend(d.range);
        }
        let roi = |x: i64| {
            ev.roi
                .iter()
                .any(|r| x >= r.start_tt2000 && x < r.end_tt2000)
        };
        let edge = |x: i64| {
            ev.eclipses
                .iter()
                .any(|e| x >= e.start_tt2000 && x < e.end_tt2000 + 30 * MIN)
        };
        // (sum of squares, count) for sunlit ROI and eclipse+after-exit, over [a, b).
        let score = |m: &fgmcal::tempmodel::TempModel, a: i64, b: i64| {
            let (k0, k1) = (
                tt.partition_point(|&x| x < a),
                tt.partition_point(|&x| x < b),
            );
            let idx: Vec<usize> = (k0..k1).filter(|&k| tr[k] == 0).collect();
            let t: Vec<i64> = idx.iter().map(|&k| tt[k]).collect();
            let [o1, o2] = m.eval(&t);
            // (class, axis, error) of every scored value, then the orbit's mean per
            // axis out: [sunlit, eclipse+exit, raw sunlit, raw eclipse+exit].
            let mut v: Vec<(usize, usize, f64)> = Vec::new();
            for (j, &k) in idx.iter().enumerate() {
                let c = if edge(tt[k]) {
                    1
                } else if roi(tt[k]) {
                    0
                } else {
                    continue;
                };
                for (ax, (o, tru)) in [(o1[j], to[k][0]), (o2[j], to[k][1])]
                    .into_iter()
                    .enumerate()
                {
                    if o.is_finite() {
                        v.push((c, ax, o - tru as f64));
                    }
                }
            }
            let mut mean = [0.0; 2];
            for (ax, m) in mean.iter_mut().enumerate() {
                let e: Vec<f64> = v.iter().filter(|x| x.1 == ax).map(|x| x.2).collect();
                *m = e.iter().sum::<f64>() / e.len().max(1) as f64;
            }
            let mut out = [(0.0, 0usize); 4];
            for &(c, ax, e) in &v {
                out[c].0 += (e - mean[ax]).powi(2);
                out[c].1 += 1;
                out[c + 2].0 += e * e;
                out[c + 2].1 += 1;
            }
            out
        };
        let job = InstrumentJob::new(&archive, s, i, &out, &cfg);
        let full = fit_model(&job, &off.plan, &off.orbits, &off.prior)?;
        for (n, o) in off.plan.orbits.iter().enumerate() {
            let mut held: Vec<_> = off.orbits.clone();
            for x in held.iter_mut().filter(|x| x.orbit == o.number) {
                x.rows.clear();
            }
            let Ok(m) = fit_model(&job, &off.plan, &held, &off.prior) else {
                println!("{s} {i} orbit {}: no fit without it", o.number);
                continue;
            };
            let (a, b) = (o.start_tt2000_ns, o.end_tt2000_ns);
            let with = score(&full.model, a, b);
            let without = score(&m.model, a, b);
            let jumps = ev
                .jumps
                .iter()
                .filter(|j| j.tt2000 >= a - MIN && j.tt2000 <= b + MIN)
                .count();
            println!(
                "{s} {i} orbit {:4} ({}/{}): sunlit {:5.1} / {:5.1}   eclipse+exit {:5.1} / {:5.1}   (raw, without: {:6.1} {:6.1}; {} true jumps at or in it)",
                o.number,
                n + 1,
                off.plan.orbits.len(),
                rms(with[0]) * 1e3,
                rms(without[0]) * 1e3,
                rms(with[1]) * 1e3,
                rms(without[1]) * 1e3,
                rms(without[2]) * 1e3,
                rms(without[3]) * 1e3,
                jumps
            );
            for (k, x) in [with[0], without[0], with[1], without[1]]
                .into_iter()
                .enumerate()
            {
                total[k].0 += x.0;
                total[k].1 += x.1;
            }
        }
    }
    println!(
        "all: sunlit {:.1} / {:.1} pT, eclipse+exit {:.1} / {:.1} pT (with / without the orbit)",
        rms(total[0]) * 1e3,
        rms(total[1]) * 1e3,
        rms(total[2]) * 1e3,
        rms(total[3]) * 1e3
    );
    Ok(())
}
