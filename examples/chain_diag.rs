//! Diagnostics of the temperature model on the committed 1x archive against truth
//! (a printout, not a test): `cargo run --release --example chain_diag`.

#[path = "../tests/it/support/mod.rs"]
mod support;

use fgmcal::sim::read_truth_day;
use fgmcal::time::Tt2000;
use support::truth;

/// RMS for the printout; NaN for an empty category.
fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        f64::NAN
    } else {
        truth::rms(x)
    }
}

fn main() {
    let chain = truth::chain();
    let m = truth::block_models(chain);
    let truth::Chain {
        root,
        cfg,
        off,
        tab,
        truth: t,
        ..
    } = chain;
    let dir = root.join("truth/mms1/afg");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "nc"))
        .collect();
    files.sort();
    let (mut ht, mut ho, mut ha, mut htemp) = (vec![], vec![], vec![], vec![]);
    for f in files {
        let d = read_truth_day(&f).unwrap();
        ht.extend(d.hk_epoch);
        ho.extend(d.o12_low);
        ha.extend(d.o12_adiabatic);
        htemp.extend(d.temp_sensor_true);
    }
    // Days overlap at midnight: one sample per time, sorted.
    let mut idx: Vec<usize> = (0..ht.len()).collect();
    idx.sort_by_key(|&i| ht[i]);
    idx.dedup_by_key(|i| ht[*i]);
    let ht: Vec<i64> = idx.iter().map(|&i| ht[i]).collect();
    let ho: Vec<[f64; 2]> = idx.iter().map(|&i| ho[i]).collect();
    let ha: Vec<[f64; 2]> = idx.iter().map(|&i| ha[i]).collect();
    let htemp: Vec<f64> = idx.iter().map(|&i| htemp[i]).collect();
    let [e1, e2] = m.eval(&ht);
    let h = 3_600_000_000_000i64;
    let ecl = &t.events.eclipses;
    let cat = |x: i64| -> usize {
        for e in ecl {
            if x >= e.start_tt2000 - h && x < e.start_tt2000 {
                return 1;
            }
            if x >= e.start_tt2000 && x < e.end_tt2000 {
                return 2;
            }
            let dt = x - e.end_tt2000;
            if (0..h).contains(&dt) {
                return 3;
            }
            if (h..3 * h).contains(&dt) {
                return 4;
            }
            if (3 * h..6 * h).contains(&dt) {
                return 5;
            }
            if (6 * h..12 * h).contains(&dt) {
                return 6;
            }
        }
        0
    };
    let names = [
        "other",
        "1h before",
        "eclipse",
        "exit+0-1h",
        "exit+1-3h",
        "exit+3-6h",
        "exit+6-12h",
    ];
    let mut errs = vec![vec![]; 7];
    let mut terr = vec![vec![]; 7];
    let mut hval = vec![vec![]; 7];
    for i in 0..ht.len() {
        if !e1[i].is_finite() {
            continue;
        }
        let c = cat(ht[i]);
        errs[c].push(e1[i] - ho[i][0]);
        errs[c].push(e2[i] - ho[i][1]);
        let temp = m
            .at(ht[i])
            .map_or(f64::NAN, |m| m.smoothed.temp_at(Tt2000(ht[i])));
        terr[c].push(temp - htemp[i]);
        hval[c].push(ho[i][0] - ha[i][0]);
    }
    for c in 0..7 {
        println!(
            "{:12} n {:6} model rms {:6.1} pT  T_S−T rms {:.3} °C  mean {:+.3}  mean h1 {:+.3} nT",
            names[c],
            errs[c].len(),
            rms(&errs[c]) * 1e3,
            rms(&terr[c]),
            terr[c].iter().sum::<f64>() / terr[c].len().max(1) as f64,
            hval[c].iter().sum::<f64>() / hval[c].len().max(1) as f64,
        );
    }
    // Intervals: dynamic offset vs truth and model, by category.
    let mut ds = vec![vec![]; 7];
    let mut ms = vec![vec![]; 7];
    let mut ecl_lab = [(0usize, 0usize); 7];
    for o in &off.orbits {
        for r in &o.rows {
            if !r.good {
                continue;
            }
            let tr = t.mean_offsets(r.t_start, r.t_end);
            let c = cat(r.t_center);
            let mv = m
                .at(r.t_center)
                .map_or([f64::NAN; 2], |m| m.eval_at(Tt2000(r.t_center)));
            for k in 0..2 {
                ds[c].push(r.o[k] - tr[k]);
                ms[c].push(mv[k] - tr[k]);
            }
            ecl_lab[c].0 += 1;
            if r.dtemp_dt < cfg.tempmodel.thermal.dtdt_threshold {
                ecl_lab[c].1 += 1;
            }
        }
    }
    for c in 0..7 {
        println!(
            "intervals {:12} n {:4} (E-labelled {:4}) dyn−truth rms {:6.1} pT  model−truth rms {:6.1} pT",
            names[c], ecl_lab[c].0, ecl_lab[c].1, rms(&ds[c]) * 1e3, rms(&ms[c]) * 1e3
        );
    }
    for e in ecl {
        let i = ht.partition_point(|&x| x < e.end_tt2000);
        let j = ht.partition_point(|&x| x < e.end_tt2000 + h);
        println!(
            "eclipse {} {:.2} h: h at exit {:+.3} {:+.3}, 1 h later {:+.3} {:+.3}; T exit {:.2}",
            e.start,
            e.duration_s / 3600.0,
            ho[i][0] - ha[i][0],
            ho[i][1] - ha[i][1],
            ho[j][0] - ha[j][0],
            ho[j][1] - ha[j][1],
            htemp[i]
        );
    }
    for e in ecl {
        let mut v = [vec![], vec![], vec![]];
        for i in 0..ht.len() {
            let x = ht[i];
            let c = if x >= e.start_tt2000 - h && x < e.start_tt2000 {
                0
            } else if x >= e.start_tt2000 && x < e.end_tt2000 {
                1
            } else if x >= e.end_tt2000 && x < e.end_tt2000 + 3 * h {
                2
            } else {
                continue;
            };
            if e1[i].is_finite() {
                v[c].push(e1[i] - ho[i][0]);
                v[c].push(e2[i] - ho[i][1]);
            }
        }
        println!(
            "eclipse {}: rms before {:.1} in {:.1} after {:.1} pT",
            e.start,
            rms(&v[0]) * 1e3,
            rms(&v[1]) * 1e3,
            rms(&v[2]) * 1e3
        );
    }
    if let Some(e) = ecl.get(3) {
        let i0 = ht.partition_point(|&x| x < e.start_tt2000 - 2 * h);
        let i1 = ht.partition_point(|&x| x < e.end_tt2000 + 2 * h);
        for i in (i0..i1).step_by(30) {
            println!(
                "  {} T {:.2} model {:+.4} {:+.4} truth {:+.4} {:+.4} err {:+.1} {:+.1} pT",
                fgmcal::time::Tt2000(ht[i]),
                htemp[i],
                e1[i],
                e2[i],
                ho[i][0],
                ho[i][1],
                (e1[i] - ho[i][0]) * 1e3,
                (e2[i] - ho[i][1]) * 1e3
            );
        }
    }
    let stretches = m.in_force().into_iter().flat_map(|(lo, hi, b)| {
        b.smoothed
            .stretches
            .iter()
            .filter(move |s| s.0 >= lo && s.0 < hi)
            .map(move |&s| (s, b))
    });
    for (s, b) in stretches {
        let [a, b] = b.eval(&[s.0 - 1, s.0, s.1 - 1, s.1]);
        println!(
            "stretch {} – {}: step at entry {:+.1} {:+.1} pT, at exit {:+.1} {:+.1} pT",
            fgmcal::time::Tt2000(s.0),
            fgmcal::time::Tt2000(s.1),
            (a[1] - a[0]) * 1e3,
            (b[1] - b[0]) * 1e3,
            (a[3] - a[2]) * 1e3,
            (b[3] - b[2]) * 1e3
        );
    }
    // Rows the truth itself needs at the same tolerance (hk times, breaks at the jumps).
    let jt: Vec<i64> = t.events.jumps.iter().map(|j| j.tt2000).collect();
    let o1t: Vec<f64> = ho.iter().map(|o| o[0]).collect();
    let o2t: Vec<f64> = ho.iter().map(|o| o[1]).collect();
    let ct = fgmcal::table::compress::compress(&ht, &o1t, &o2t, &jt, &cfg.compress).unwrap();
    let cm = fgmcal::table::compress::compress(&ht, &e1, &e2, &m.breaks(), &cfg.compress).unwrap();
    println!(
        "rows at hk times: truth {}, model {}; final table {}",
        ct.knots.len(),
        cm.knots.len(),
        tab.knots.len()
    );
    for j in &t.events.jumps {
        println!(
            "truth jump {} {:?} d {:+.4} {:+.4}",
            j.time, j.cause, j.d_o1, j.d_o2
        );
    }
    for j in &tab.model.jumps {
        println!(
            "model jump {} d {:+.4} {:+.4}",
            fgmcal::time::Tt2000(j.t),
            j.d[0],
            j.d[1]
        );
    }
    for o in &off.orbits {
        for r in &o.rows {
            if r.t_center > 520_860_000_000_000_000 && r.t_center < 520_872_000_000_000_000 {
                let tr = t.mean_offsets(r.t_start, r.t_end);
                println!(
                    "  iv {} – {} good {} reason {} o {:+.4} {:+.4} truth {:+.4} {:+.4}",
                    fgmcal::time::Tt2000(r.t_start),
                    fgmcal::time::Tt2000(r.t_end),
                    r.good,
                    r.reason,
                    r.o[0],
                    r.o[1],
                    tr[0],
                    tr[1]
                );
            }
        }
    }
    // Where the final table spends its rows.
    let mut by_cat = [0usize; 7];
    for k in &tab.knots {
        by_cat[cat(k.t)] += 1;
    }
    for c in 0..7 {
        println!("knots {:12} {}", names[c], by_cat[c]);
    }
    let mut tk = [0usize; 7];
    for k in &ct.knots {
        tk[cat(k.t)] += 1;
    }
    for c in 0..7 {
        println!("truth knots {:12} {}", names[c], tk[c]);
    }
    for o in &tab.per_orbit {
        println!(
            "orbit {} rows {} jumps {} ecl {:.3}",
            o.orbit, o.rows, o.jumps, o.eclipse_fraction
        );
    }
}
