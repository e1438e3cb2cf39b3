//! Fits the temperature model to a synthetic 14-orbit history and prints the figures
//! quoted in docs/temperature-model.md.
//!
//! cargo run --release --example tempmodel_synth -- [seed] [samples_per_s] [jumps:0|1] [bump:0|1]
use fgmcal::table::compress::{compress, max_deviation, CompressConfig};
use fgmcal::tempmodel::synth::{EShape, SynthConfig, SynthHistory};
use fgmcal::tempmodel::{fit, thermal, TempModelConfig};
use fgmcal::time::Tt2000;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).map_or(1, |s| s.parse().unwrap());
    let rate: f64 = args.get(2).map_or(1.0, |s| s.parse().unwrap());
    let with_jumps = args.get(3).is_none_or(|s| s != "0");
    let mut sc = SynthConfig {
        seed,
        ..SynthConfig::default()
    };
    if !with_jumps {
        sc.jumps.clear();
    }
    if args.get(4).is_some_and(|s| s == "1") {
        sc.e_shape = EShape::Bump;
    }
    let h = SynthHistory::generate(sc);
    let cfg = TempModelConfig::default();

    // 1. Thermal classification.
    let sm = thermal::smooth(&h.hk_t, &h.hk_temp, &cfg.thermal).unwrap();
    let thr = cfg.thermal.dtdt_threshold;
    let crossings = h.true_breaks();
    let w_ns = (cfg.thermal.dtdt_window_s * 1e9) as i64;
    let (mut n_far, mut ok_far, mut n_all, mut ok_all, mut n_m, mut ok_m) = (0, 0, 0, 0, 0, 0);
    let mut noise = Vec::new();
    for (i, &t) in sm.t.iter().enumerate() {
        let (_, d, _) = h.true_temp(t);
        let est = sm.dtdt[i];
        if !est.is_finite() {
            continue;
        }
        let right = (d < thr) == (est < thr);
        n_all += 1;
        ok_all += right as usize;
        let far = crossings.iter().all(|&c| (t - c).abs() > w_ns);
        if far {
            n_far += 1;
            ok_far += right as usize;
            noise.push(est - d);
        }
        if (d - thr).abs() > 1e-4 {
            n_m += 1;
            ok_m += right as usize;
        }
    }
    let rms_noise = (noise.iter().map(|x| x * x).sum::<f64>() / noise.len() as f64).sqrt();
    println!(
        "thermal: right {:.4}% of {} samples > W from a true step, {:.4}% of {} with |dT/dt−thr|>1e-4, {:.4}% of all {}; rms(est−true) away from steps {:.2e} °C/s",
        100.0 * ok_far as f64 / n_far as f64, n_far,
        100.0 * ok_m as f64 / n_m as f64, n_m,
        100.0 * ok_all as f64 / n_all as f64, n_all, rms_noise
    );

    let (mut d0, mut d1) = (Vec::new(), Vec::new());
    for (s, e) in sm.stretches.iter().zip(h.eclipse_spans()) {
        d0.push((s.0 - e.0) as f64 / 1e9);
        d1.push((s.1 - e.1) as f64 / 1e9);
    }
    println!(
        "stretches: {} found for {} eclipses; entry offsets {:?} s, exit offsets {:?} s",
        sm.stretches.len(),
        h.eclipse_spans().len(),
        d0.iter().map(|x| x.round()).collect::<Vec<_>>(),
        d1.iter().map(|x| x.round()).collect::<Vec<_>>()
    );

    // 2. Fit.
    let t_fit = Instant::now();
    let m = fit(&h.samples, &h.hk_t, &h.hk_temp, &h.orbits, &cfg).unwrap();
    let dt_fit = t_fit.elapsed();
    let ts: Vec<i64> = h.samples.iter().map(|s| s.t).collect();
    let o = m.eval(&ts);
    let mut err: Vec<f64> = Vec::new();
    let mut worst = (0.0, 0i64);
    for (i, &t) in ts.iter().enumerate() {
        let tr = h.true_offset(t);
        for a in 0..2 {
            let e = (o[a][i] - tr[a]).abs();
            err.push(e);
            if e > worst.0 {
                worst = (e, t);
            }
        }
    }
    let rms = (err.iter().map(|x| x * x).sum::<f64>() / err.len() as f64).sqrt();
    err.sort_by(f64::total_cmp);
    let p99 = err[(0.99 * (err.len() - 1) as f64) as usize];
    println!(
        "fit: {:?}; {} windows; o(t) vs truth at {} interval times × 2 axes: rms {:.1} pT, p99 {:.1} pT, max {:.1} pT (at orbit phase {:.3}, eclipse {})",
        dt_fit, m.windows.len(), ts.len(), rms * 1e3, p99 * 1e3, err.last().unwrap() * 1e3,
        ((worst.1 - h.orbits[0].start_tt2000_ns) as f64 / (h.cfg.period_s * 1e9)), m.is_eclipse(Tt2000(worst.1))
    );
    for j in &m.jumps {
        println!(
            "jump at t={} (orbits {}|{}): d=({:+.4}, {:+.4}) ± ({:.4}, {:.4}) nT",
            j.t, j.orbit_before, j.orbit_after, j.d[0], j.d[1], j.sigma[0], j.sigma[1]
        );
    }
    let max_nonjump = m
        .boundary_tests
        .iter()
        .filter(|b| !b.jump)
        .map(|b| {
            (
                b.d[0].abs().max(b.d[1].abs()),
                (b.d[0] / b.sigma[0]).abs().max((b.d[1] / b.sigma[1]).abs()),
            )
        })
        .fold((0.0f64, 0.0f64), |a, b| (a.0.max(b.0), a.1.max(b.1)));
    println!(
        "largest non-jump boundary level difference: {:.4} nT, {:.1} σ",
        max_nonjump.0, max_nonjump.1
    );

    // 3. Block boundaries: step of o(t) across each orbit boundary vs truth.
    let mut worst_step: f64 = 0.0;
    for k in 1..h.orbits.len() {
        let tb = h.orbits[k].start_tt2000_ns;
        let a = m.eval(&[tb - 1, tb]);
        let (ta, tb_) = (h.true_offset(tb - 1), h.true_offset(tb));
        for ax in 0..2 {
            let s = (a[ax][1] - a[ax][0]) - (tb_[ax] - ta[ax]);
            worst_step = worst_step.max(s.abs());
        }
    }
    println!(
        "orbit boundaries: largest |model step − true step| {:.2} pT",
        worst_step * 1e3
    );
    // What a switch between neighbouring windows at the boundary would show unblended.
    let mut naive: f64 = 0.0;
    for wpair in m.windows.windows(2) {
        let tb = h
            .orbits
            .iter()
            .find(|o| o.start_tt2000_ns > wpair[0].t_centre)
            .unwrap()
            .start_tt2000_ns;
        let temp = m.smoothed.temp_at(Tt2000(tb));
        let seg = m.segment_at(Tt2000(tb));
        for ax in 0..2 {
            let (x, s) = m.drive_at(ax, Tt2000(tb));
            let d =
                wpair[1].value(ax, tb, temp, seg, &x, s) - wpair[0].value(ax, tb, temp, seg, &x, s);
            naive = naive.max(d.abs());
        }
    }
    println!(
        "unblended: largest step between neighbouring windows at an orbit boundary {:.2} pT",
        naive * 1e3
    );

    // 4. Compression at `rate` samples/s.
    let t0 = h.orbits[0].start_tt2000_ns;
    let t1 = h.orbits.last().unwrap().end_tt2000_ns;
    let dt = (1e9 / rate) as i64;
    let st: Vec<i64> = (0..).map(|i| t0 + i * dt).take_while(|&t| t < t1).collect();
    let te = Instant::now();
    let [o1, o2] = m.eval(&st);
    let dt_eval = te.elapsed();
    let tc = Instant::now();
    let c = compress(&st, &o1, &o2, &m.breaks(), &CompressConfig::default()).unwrap();
    let dt_c = tc.elapsed();
    let dev = max_deviation(&c.knots, &st, &o1, &o2);
    let per: Vec<usize> = h
        .orbits
        .iter()
        .map(|o| c.knots.iter().filter(|k| o.contains(k.t)).count())
        .collect();
    println!(
        "compress: {} samples ({} S/s), eval {:?}, compress {:?}; {} rows, per orbit mean {:.2} max {} ({:?}); breaks {}; independent max deviation {:.3} pT",
        st.len(), rate, dt_eval, dt_c, c.knots.len(),
        c.knots.len() as f64 / h.orbits.len() as f64, per.iter().max().unwrap(), per,
        m.breaks().len(), dev * 1e3
    );
}
