//! The temperature model on synthetic 14-orbit histories with known truth
//! (`fgmcal::tempmodel::synth`). Figures are printed (run with `--nocapture`).
#![allow(clippy::needless_range_loop)]
use fgmcal::table::compress::{compress, CompressConfig, Knot};
use fgmcal::tempmodel::synth::{SynthConfig, SynthHistory};
use fgmcal::tempmodel::{fit_auto, thermal, FitInputs, TempModel, TempModelConfig};

fn history(seed: u64, jumps: bool) -> SynthHistory {
    let mut c = SynthConfig {
        seed,
        ..SynthConfig::default()
    };
    if !jumps {
        c.jumps.clear();
    }
    SynthHistory::generate(c)
}

/// The model as the pipeline fits it (residual-step candidates, no spin candidates)
/// with `cfg`.
pub(super) fn model_with(h: &SynthHistory, cfg: &TempModelConfig) -> TempModel {
    fit_auto(
        &h.samples,
        &h.hk_t,
        &h.hk_temp,
        &h.orbits,
        &FitInputs::default(),
        cfg,
    )
    .unwrap()
}

/// As the pipeline fits: with the residual-step candidates, no spin candidates.
fn model(h: &SynthHistory) -> TempModel {
    model_with(h, &TempModelConfig::default())
}

#[test]
fn derivative_classifies_the_threshold() {
    for seed in [1, 2] {
        let h = history(seed, true);
        let cfg = TempModelConfig::default().thermal;
        let sm = thermal::smooth(&h.hk_t, &h.hk_temp, &cfg).unwrap();
        let steps = h.true_breaks();
        let w = (cfg.dtdt_window_s * 1e9) as i64;
        let (mut n, mut ok) = (0usize, 0usize);
        for (i, &t) in sm.t.iter().enumerate() {
            if steps.iter().any(|&c| (t - c).abs() <= w) || !sm.dtdt[i].is_finite() {
                continue;
            }
            let (_, d, _) = h.true_temp(t);
            n += 1;
            ok += ((d < cfg.dtdt_threshold) == (sm.dtdt[i] < cfg.dtdt_threshold)) as usize;
        }
        let frac = ok as f64 / n as f64;
        println!(
            "seed {seed}: classification right for {:.4}% of {n} hk samples > {} s from a step",
            100.0 * frac,
            cfg.dtdt_window_s
        );
        assert!(frac > 0.99);
        // The stretches match the true eclipses within a window.
        let spans = h.eclipse_spans();
        assert_eq!(sm.stretches.len(), spans.len());
        for (s, e) in sm.stretches.iter().zip(&spans) {
            assert!(
                (s.0 - e.0).abs() < w / 2 && (s.1 - e.1).abs() < w / 2,
                "{s:?} {e:?}"
            );
        }
    }
}

// Bounds about 1.5x the figures measured on these seeds (printed with --nocapture).
/// o(t) − truth at the interval times, nT: measured RMS 5.62 pT, p99 10.20 pT.
const MODEL_RMS: f64 = 0.0085;
const MODEL_P99: f64 = 0.015;
/// Found − injected jump size per axis, nT: measured at most 2.9 pT.
const JUMP_SIZE: f64 = 0.0045;
/// Table − model half-way between samples, nT: the 10 pT tolerance holds at the
/// samples; measured 10.0013 pT between them.
const DEV_MID: f64 = 0.011;
/// Table − truth RMS at 1 S/s, nT: measured 9.04 pT.
const RMS_TRUTH: f64 = 0.0135;
/// The in-orbit jump's size per axis, nT: measured 1.6 pT off.
const IN_ORBIT_JUMP_SIZE: f64 = 0.0025;

fn errors(h: &SynthHistory, m: &TempModel) -> (f64, f64) {
    let ts: Vec<i64> = h.samples.iter().map(|s| s.t).collect();
    let o = m.eval(&ts);
    let mut e: Vec<f64> = Vec::new();
    for (i, &t) in ts.iter().enumerate() {
        let tr = h.true_offset(t);
        e.push((o[0][i] - tr[0]).abs());
        e.push((o[1][i] - tr[1]).abs());
    }
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    e.sort_by(f64::total_cmp);
    (rms, e[(0.99 * (e.len() - 1) as f64) as usize])
}

#[test]
fn offsets_jumps_boundaries_and_table() {
    let h = history(1, true);
    let m = model(&h);
    let (rms, p99) = errors(&h, &m);
    println!(
        "o(t) − truth at the interval times: rms {:.2} pT, p99 {:.2} pT",
        rms * 1e3,
        p99 * 1e3
    );
    assert!(
        rms <= MODEL_RMS && p99 <= MODEL_P99,
        "rms {rms} nT, p99 {p99} nT"
    );

    // Jumps: the injected ones, at the right boundary, within JUMP_SIZE.
    assert_eq!(m.jumps.len(), h.cfg.jumps.len(), "{:?}", m.jumps);
    for (j, &(p, d)) in m.jumps.iter().zip(&h.cfg.jumps) {
        assert_eq!(j.t, h.orbits[p].end_tt2000_ns);
        for a in 0..2 {
            println!(
                "jump {}: axis {} found {:+.4} ± {:.4} nT, injected {:+.3}",
                j.t,
                a + 1,
                j.d[a],
                j.sigma[a],
                d[a]
            );
            assert!(
                (j.d[a] - d[a]).abs() <= JUMP_SIZE,
                "jump {} axis {}",
                j.t,
                a + 1
            );
        }
    }

    // Orbit (block) boundaries: the model's step equals the truth's.
    let mut worst_plain: f64 = 0.0;
    let mut worst_jump: f64 = 0.0;
    let (mut n_plain, mut n_jump) = (0usize, 0usize);
    for k in 1..h.orbits.len() {
        let tb = h.orbits[k].start_tt2000_ns;
        let v = m.eval(&[tb - 1, tb]);
        let (ta, tb_) = (h.true_offset(tb - 1), h.true_offset(tb));
        let is_jump = h.cfg.jumps.iter().any(|&(p, _)| p + 1 == k);
        if is_jump {
            n_jump += 1;
        } else {
            n_plain += 1;
        }
        for a in 0..2 {
            let s = ((v[a][1] - v[a][0]) - (tb_[a] - ta[a])).abs();
            if is_jump {
                worst_jump = worst_jump.max(s);
            } else {
                worst_plain = worst_plain.max(s);
            }
        }
    }
    println!("orbit boundaries: |model step − true step| ≤ {:.2e} nT without a jump, ≤ {:.4} nT at jumps", worst_plain, worst_jump);
    assert!(
        n_plain >= 10 && n_jump == h.cfg.jumps.len(),
        "{n_plain} plain and {n_jump} jump boundaries"
    );
    assert!(worst_plain < 1e-12, "{worst_plain} nT");
    assert!(
        worst_jump <= JUMP_SIZE,
        "model step at jumps {worst_jump} nT"
    );

    // The table at 1 S/s, < 10 rows per orbit. Checked independently of
    // `compress` (whose own check, `max_deviation`, only sees the samples it was
    // given): the table read with the contract's linear interpolation, written out
    // here, against the model itself (`eval_exact`, not the node grid that compress
    // was fed) at every sample and half-way between samples, where a table that
    // bridged a jump between two samples would be far off.
    let (t0, t1) = (
        h.orbits[0].start_tt2000_ns,
        h.orbits.last().unwrap().end_tt2000_ns,
    );
    let st: Vec<i64> = (0..)
        .map(|i| t0 + i * 1_000_000_000)
        .take_while(|&t| t < t1)
        .collect();
    let [o1, o2] = m.eval(&st);
    let c = compress(&st, &o1, &o2, &m.breaks(), &CompressConfig::default()).unwrap();
    let mid: Vec<i64> = st.windows(2).map(|w| (w[0] + w[1]) / 2).collect();
    let worst = |ts: &[i64]| -> f64 {
        let exact = m.eval_exact(ts);
        let mut w: f64 = 0.0;
        for (i, &t) in ts.iter().enumerate() {
            let v = table_at(&c.knots, t);
            let d = (v[0] - exact[0][i]).abs().max((v[1] - exact[1][i]).abs());
            // NaN (no row, or no model value) is a failure, not skipped by max.
            w = if d.is_finite() {
                w.max(d)
            } else {
                f64::INFINITY
            };
        }
        w
    };
    let (dev_samples, dev_mid) = (worst(&st), worst(&mid));
    // compress saw the node form, which differs from the model where the eclipse
    // response's lag is curved between nodes (tests/it/table/grid.rs bounds it).
    let exact = m.eval_exact(&st);
    let node_form = (0..st.len())
        .map(|i| (o1[i] - exact[0][i]).abs().max((o2[i] - exact[1][i]).abs()))
        .fold(0.0, f64::max);
    // Measured 1.77e-5 nT (8.1e-7 before the cooling-rate inputs: the rate,
    // interpolated between housekeeping samples, times the T_S polynomial is curved
    // between nodes; 0.018 pT beside the 10 pT tolerance).
    assert!(node_form < 2.7e-5, "node form − model {node_form} nT");
    // And against the truth: the table's error is the model's plus at most 10 pT.
    let mut e = Vec::with_capacity(2 * st.len());
    for &t in &st {
        let (v, tr) = (table_at(&c.knots, t), h.true_offset(t));
        e.push(v[0] - tr[0]);
        e.push(v[1] - tr[1]);
    }
    assert!(e.len() > 1_000_000, "{} sample components", e.len());
    let rms_truth = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    let per: Vec<usize> = h
        .orbits
        .iter()
        .map(|o| c.knots.iter().filter(|k| o.contains(k.t)).count())
        .collect();
    let mean = c.knots.len() as f64 / h.orbits.len() as f64;
    println!(
        "table: {} rows for {} samples, per orbit mean {:.2} max {} {:?}; |table − model| ≤ {:.4} pT \
         at the samples, ≤ {:.4} pT half-way between (node form − model ≤ {:.2e} nT); table − truth RMS {:.2} pT",
        c.knots.len(),
        st.len(),
        mean,
        per.iter().max().unwrap(),
        per,
        dev_samples * 1e3,
        dev_mid * 1e3,
        node_form,
        rms_truth * 1e3
    );
    assert!(
        dev_samples <= 0.010 * (1.0 + 1e-9) + node_form,
        "table − model at the samples {dev_samples} nT (node form {node_form} nT)"
    );
    assert!(
        dev_mid <= DEV_MID,
        "table − model between samples {dev_mid} nT"
    );
    assert!(rms_truth <= RMS_TRUTH, "table − truth RMS {rms_truth} nT");
    // Rows are about √(16ε/|o''|) apart, plus two per break: measured 95 rows, 6.79
    // per orbit (max 12, in the eclipse orbits). Below 10, about 1.5 times that: a
    // compressor that placed rows by a fixed step or kept redundant ones would fail.
    assert!(mean < 10.0, "{mean} rows per orbit");
    assert_eq!(c.skipped, 0);
}

#[test]
fn no_jumps_in_jump_free_histories() {
    let mut worst: (f64, f64) = (0.0, 0.0);
    for seed in 100..120 {
        let h = history(seed, false);
        let m = model(&h);
        assert!(m.jumps.is_empty(), "seed {seed}: {:?}", m.jumps);
        for b in &m.boundary_tests {
            for a in 0..2 {
                worst.0 = worst.0.max(b.d[a].abs());
                worst.1 = worst.1.max((b.d[a] / b.sigma[a]).abs());
            }
        }
    }
    println!(
        "20 jump-free seeds: largest level difference {:.4} nT, largest significance {:.2} σ",
        worst.0, worst.1
    );
}

/// A jump inside an orbit with no candidate from the spin period: the residual steps
/// place it within one interval, and without them it is not found there.
#[test]
fn jump_inside_an_orbit_found_from_the_residuals() {
    let mut h = history(7, false);
    let (a, b) = (h.orbits[9].start_tt2000_ns, h.orbits[9].end_tt2000_ns);
    let tj = a + (b - a) * 3 / 5;
    let d = [0.12, -0.08];
    for s in h.samples.iter_mut().filter(|s| s.t >= tj) {
        s.o[0] += d[0];
        s.o[1] += d[1];
    }
    let m = model(&h);
    assert_eq!(m.jumps.len(), 1, "{:?}", m.jumps);
    let j = &m.jumps[0];
    println!(
        "in-orbit jump: found dt {:+.0} s, d {:+.4} {:+.4} nT (injected {:+.3} {:+.3})",
        (j.t - tj) as f64 * 1e-9,
        j.d[0],
        j.d[1],
        d[0],
        d[1]
    );
    assert!((j.t - tj).abs() <= 910_000_000_000);
    assert!(
        (j.d[0] - d[0]).abs() <= IN_ORBIT_JUMP_SIZE && (j.d[1] - d[1]).abs() <= IN_ORBIT_JUMP_SIZE,
        "in-orbit jump size {:?}",
        j.d
    );
    let off = model_with(
        &h,
        &TempModelConfig {
            residual_steps: false,
            ..TempModelConfig::default()
        },
    );
    assert!(
        off.jumps.iter().all(|j| (j.t - tj).abs() > 910_000_000_000),
        "{:?}",
        off.jumps
    );
}

/// The table at `t` as the contract reads it: linear between the surrounding rows,
/// the last row's value after the end; NaN before the first row.
fn table_at(knots: &[Knot], t: i64) -> [f64; 2] {
    let Some(k) = knots.partition_point(|k| k.t <= t).checked_sub(1) else {
        return [f64::NAN; 2];
    };
    let a = &knots[k];
    match knots.get(k + 1) {
        None => a.o,
        Some(b) => {
            let f = (t - a.t) as f64 / (b.t - a.t) as f64;
            [
                a.o[0] + f * (b.o[0] - a.o[0]),
                a.o[1] + f * (b.o[1] - a.o[1]),
            ]
        }
    }
}
