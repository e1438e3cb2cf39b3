//! Accuracy of the final tables against truth on a simulated week, for every
//! instrument, beside the original method (`make accuracy`; not a test).
//!
//! `accuracy_week PHASE DAYS RATE_SLOW RATE_FAST OUTDIR`, e.g. `1x 7 1 2 build/acc`.

use chrono::NaiveDate;
use fgmcal::l1::Archive;
use fgmcal::pipeline::offsets_instrument::run_offsets;
use fgmcal::pipeline::tables_instrument::run_tables;
use fgmcal::pipeline::Config;
use fgmcal::pipeline::InstrumentJob;
use fgmcal::sim::{read_events, read_truth_day, simulate, Phase, SimConfig};
use fgmcal::table::TableEval;
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;
use std::path::PathBuf;

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|e| e * e).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

fn p99(x: &[f64]) -> f64 {
    let mut v: Vec<f64> = x.iter().map(|e| e.abs()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(((v.len().max(1) - 1) as f64 * 0.99) as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let phase: Phase = a.get(1).map_or("1x", |s| s.as_str()).parse()?;
    let days: u32 = a.get(2).map_or(Ok(7), |s| s.parse())?;
    let slow: f64 = a.get(3).map_or(Ok(1.0), |s| s.parse())?;
    let fast: f64 = a.get(4).map_or(Ok(2.0), |s| s.parse())?;
    let dir = PathBuf::from(a.get(5).map_or("build/accuracy", |s| s.as_str()));
    // ACC_REUSE=1 keeps an existing simulation; ACC_ONLY=mms3:dfg picks instruments.
    let reuse = std::env::var("ACC_REUSE").is_ok() && dir.join("sim/l1").is_dir();
    let only = std::env::var("ACC_ONLY").ok();
    if !reuse {
        let _ = std::fs::remove_dir_all(&dir);
    }
    let _ = std::fs::remove_dir_all(dir.join("out"));
    let mut sc = SimConfig::new(
        dir.join("sim"),
        phase,
        NaiveDate::from_ymd_opt(2016, 7, 1).ok_or("date")?,
        days,
    );
    sc.rate_slow = slow;
    sc.rate_fast = fast;
    let t = std::time::Instant::now();
    if !reuse {
        simulate(&sc, &|_, _| {})?;
    }
    println!(
        "simulated {phase:?} {days} days at {slow}/{fast} S/s, all 8 instruments, in {:.0} s",
        t.elapsed().as_secs_f64()
    );
    let archive = Archive::scan(&dir.join("sim/l1"))?;
    let out = dir.join("out");
    let cfg = Config::default();
    println!("instrument  final RMS  final p99  original RMS  orig/final (eclipse to +6 h)  rows/orbit mean max  jumps");
    for &(s, i) in archive.days.keys() {
        if only.as_ref().is_some_and(|o| *o != format!("{s}:{i}")) {
            continue;
        }
        let off = run_offsets(&archive, s, i, &out, &cfg, None, &|_, _| {})?;
        let job = InstrumentJob::new(&archive, s, i, &out, &cfg);
        let tab = run_tables(
            &job,
            &off.plan,
            &off.orbits,
            &off.prior,
            std::slice::from_ref(&off.prior_ref),
        )?;
        let fin = TableEval::new(&tab.table.table)?;
        let pre = TableEval::new(&off.preliminary.table)?;
        let tdir = dir.join("sim/truth").join(s.to_string()).join(i.as_str());
        let ev = read_events(&tdir.join(format!("{s}_{i}_truth_events.json")))?;
        let (mut ef, mut ep, mut ef_d, mut ep_d) = (vec![], vec![], vec![], vec![]);
        let mut files: Vec<_> = std::fs::read_dir(&tdir)?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "nc"))
            .collect();
        files.sort();
        for f in files {
            let d = read_truth_day(&f)?;
            for k in 0..d.epoch.len() {
                let x = d.epoch[k];
                if d.range[k] != 0
                    || !ev
                        .roi
                        .iter()
                        .any(|r| x >= r.start_tt2000 && x < r.end_tt2000)
                {
                    continue;
                }
                let (Some(a), Some(b)) = (
                    fin.at(FieldRange::Low, Tt2000(x)),
                    pre.at(FieldRange::Low, Tt2000(x)),
                ) else {
                    continue;
                };
                let dist = ev
                    .eclipses
                    .iter()
                    .any(|e| x >= e.start_tt2000 && x < e.end_tt2000 + 6 * 3_600_000_000_000);
                for c in 0..2 {
                    let o = d.offsets[k][c] as f64;
                    ef.push(a.o[c] - o);
                    ep.push(b.o[c] - o);
                    if dist {
                        ef_d.push(a.o[c] - o);
                        ep_d.push(b.o[c] - o);
                    }
                }
            }
        }
        // Jumps: matched within one interval (910 s) and 30 pT per axis.
        let mut matched = vec![false; tab.model.jumps.len()];
        for j in &ev.jumps {
            let best = tab
                .model
                .jumps
                .iter()
                .enumerate()
                .min_by_key(|(_, m)| (m.t - j.tt2000).abs());
            let ok = best.is_some_and(|(k, m)| {
                let hit = (m.t - j.tt2000).abs() <= 910_000_000_000
                    && (m.d[0] - j.d_o1).abs() <= 0.030
                    && (m.d[1] - j.d_o2).abs() <= 0.030;
                if hit {
                    matched[k] = true;
                }
                hit
            });
            if !ok {
                println!(
                    "   missed jump {} {:?} d {:+.4} {:+.4}{}",
                    j.time,
                    j.cause,
                    j.d_o1,
                    j.d_o2,
                    best.map_or(String::new(), |(_, m)| format!(
                        " (nearest found {} d {:+.4} {:+.4})",
                        fgmcal::time::Tt2000(m.t),
                        m.d[0],
                        m.d[1]
                    ))
                );
            }
        }
        for (k, m) in tab.model.jumps.iter().enumerate() {
            if !matched[k] {
                println!(
                    "   unmatched found jump {} d {:+.4} {:+.4}",
                    fgmcal::time::Tt2000(m.t),
                    m.d[0],
                    m.d[1]
                );
            }
        }
        // Rows per orbit that the model and the truth itself need at other tolerances
        // (low-range ROI-or-not truth samples, the jumps as breaks).
        let (mut tt, mut to1, mut to2) = (vec![], vec![], vec![]);
        let mut tfiles: Vec<_> = std::fs::read_dir(&tdir)?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "nc"))
            .collect();
        tfiles.sort();
        for f in tfiles {
            let d = read_truth_day(&f)?;
            for k in 0..d.epoch.len() {
                if d.range[k] == 0 && tt.last().is_none_or(|&l| d.epoch[k] > l) {
                    tt.push(d.epoch[k]);
                    to1.push(d.offsets[k][0] as f64);
                    to2.push(d.offsets[k][1] as f64);
                }
            }
        }
        let n_orb = tab.per_orbit.len().max(1) as f64;
        let jt: Vec<i64> = ev.jumps.iter().map(|j| j.tt2000).collect();
        let [m1, m2] = tab.model.eval(&tt);
        let mut floor = String::new();
        for tol in [0.010, 0.015, 0.020, 0.030] {
            let c = fgmcal::table::compress::CompressConfig {
                tolerance_nt: tol,
                ..Default::default()
            };
            let nt = fgmcal::table::compress::compress(&tt, &to1, &to2, &jt, &c)?
                .knots
                .len();
            let nm = fgmcal::table::compress::compress(&tt, &m1, &m2, &tab.model.breaks(), &c)?
                .knots
                .len();
            floor += &format!(
                "  {:.0} pT: model {:.1} truth {:.1}",
                tol * 1e3,
                nm as f64 / n_orb,
                nt as f64 / n_orb
            );
        }
        println!("   rows/orbit at{floor}");
        let rows: Vec<usize> = tab.per_orbit.iter().map(|o| o.rows).collect();
        println!(
            "{s} {i}   {:7.1} pT {:7.1} pT   {:8.1} pT   {:>10}   {:8.1} {:3}   {} found / {} in truth",
            rms(&ef) * 1e3,
            p99(&ef) * 1e3,
            rms(&ep) * 1e3,
            if ef_d.is_empty() { "no eclipse".to_string() } else { format!("x{:.1}", rms(&ep_d) / rms(&ef_d)) },
            rows.iter().sum::<usize>() as f64 / rows.len().max(1) as f64,
            rows.iter().max().copied().unwrap_or(0),
            tab.model.jumps.len(),
            ev.jumps.len()
        );
    }
    Ok(())
}
