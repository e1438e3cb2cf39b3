//! Estimator accuracy, bias, σ calibration and rejection on synthetic data.
//!
//! Run with `cargo test --test it offsets::estimator -- --nocapture` to see the figures
//! quoted in docs/offsets.md. All seeds are fixed.
use fgmcal::offsets::synth::{generate, SynthConfig, SynthData};
use fgmcal::offsets::{
    estimate_interval, to_sensor_offsets, EstimatorConfig, InitialGuess, Nuisance, OffsetEstimate,
    RejectReason,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

fn synth(cfg: &SynthConfig, seed: u64) -> SynthData {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    generate(cfg, &mut rng)
}

fn run(cfg: &SynthConfig, seed: u64, ecfg: &EstimatorConfig) -> OffsetEstimate {
    let s = synth(cfg, seed);
    estimate_interval(&s.times, &s.b_omb, &s.spin_boundaries, ecfg).expect("valid input")
}

/// Random quiet configuration: |B| 20–100 nT, isotropic direction, any α, |d| ≤ 5 nT
/// (uniform in the disc), red noise 0.01–0.1 nT/√Hz at f_s with corner 1–100 mHz,
/// slow trends up to 3 nT, 8 or 16 S/s, spin period 19.8–20.2 s with drift.
fn random_config(seed: u64, log_asd: (f64, f64)) -> SynthConfig {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_5eed);
    let u: f64 = rng.gen_range(-1.0..1.0);
    let r: f64 = 5.0 * rng.gen::<f64>().sqrt();
    let th: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
    SynthConfig {
        sample_rate_hz: if rng.gen_bool(0.5) { 16.0 } else { 8.0 },
        spin_period_s: rng.gen_range(19.8..20.2),
        spin_drift: rng.gen_range(-3e-4..3e-4),
        sensor1_azimuth_deg: rng.gen_range(0.0..360.0),
        b_magnitude_nt: rng.gen_range(20.0..100.0),
        b_elevation_deg: u.asin().to_degrees(),
        b_azimuth_deg: rng.gen_range(0.0..360.0),
        red_asd_nt: 10f64.powf(rng.gen_range(log_asd.0..log_asd.1)),
        red_corner_hz: 10f64.powf(rng.gen_range(-3.0..-1.0)),
        trend_amplitude_nt: rng.gen_range(0.0..3.0),
        trend_period_s: rng.gen_range(1800.0..7200.0),
        offset_nt: [r * th.cos(), r * th.sin()],
        ..SynthConfig::default()
    }
}

fn percentile(v: &[f64], p: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let k = ((v.len() - 1) as f64 * p).round() as usize;
    v[k]
}

struct Stats {
    accepted: usize,
    total: usize,
    err_pt: Vec<f64>,
    sigma_pt: Vec<f64>,
    z: [Vec<f64>; 2],
}

impl Stats {
    fn frac_within(&self, k: usize, n_sigma: f64) -> f64 {
        let z = &self.z[k];
        z.iter().filter(|x| x.abs() <= n_sigma).count() as f64 / z.len() as f64
    }
    fn frac_within_all(&self, n_sigma: f64) -> f64 {
        0.5 * (self.frac_within(0, n_sigma) + self.frac_within(1, n_sigma))
    }
}

fn collect(cases: &[(SynthConfig, u64)], ecfg: &EstimatorConfig, require_accept: bool) -> Stats {
    let res: Vec<(SynthConfig, OffsetEstimate)> = cases
        .par_iter()
        .map(|(c, seed)| (*c, run(c, *seed, ecfg)))
        .collect();
    let mut st = Stats {
        accepted: 0,
        total: res.len(),
        err_pt: vec![],
        sigma_pt: vec![],
        z: [vec![], vec![]],
    };
    for (c, r) in &res {
        let fit = if require_accept {
            r.accepted()
        } else {
            r.fit.as_ref()
        };
        if r.reason.is_none() {
            st.accepted += 1;
        }
        if let Some(f) = fit {
            for k in 0..2 {
                let e = f.d_nt[k] - c.offset_nt[k];
                st.err_pt.push(1e3 * e.abs());
                st.sigma_pt.push(1e3 * f.sigma_nt[k]);
                st.z[k].push(e / f.sigma_nt[k]);
            }
        }
    }
    st
}

/// ≥ 500 random quiet intervals: error against truth and σ calibration.
#[test]
fn quiet_accuracy_and_sigma_calibration() {
    let ecfg = EstimatorConfig::default();
    let cases: Vec<_> = (0..520u64)
        .map(|i| (random_config(i, (-2.0, -1.0)), 1000 + i))
        .collect();
    let st = collect(&cases, &ecfg, true);
    let (w1x, w1y) = (st.frac_within(0, 1.0), st.frac_within(1, 1.0));
    let (w2x, w2y) = (st.frac_within(0, 2.0), st.frac_within(1, 2.0));
    println!(
        "QUIET: {}/{} accepted; |error| median {:.3} pT, p95 {:.3} pT, max {:.3} pT; \
         sigma median {:.3} pT (p5 {:.3}, p95 {:.3})",
        st.accepted,
        st.total,
        percentile(&st.err_pt, 0.5),
        percentile(&st.err_pt, 0.95),
        percentile(&st.err_pt, 1.0),
        percentile(&st.sigma_pt, 0.5),
        percentile(&st.sigma_pt, 0.05),
        percentile(&st.sigma_pt, 0.95),
    );
    println!(
        "QUIET calibration: within 1σ x {:.1} % y {:.1} %; within 2σ x {:.1} % y {:.1} % \
         ({} intervals, per component)",
        100.0 * w1x,
        100.0 * w1y,
        100.0 * w2x,
        100.0 * w2y,
        st.z[0].len()
    );
    assert!(st.accepted as f64 >= 0.97 * st.total as f64);
    assert!(percentile(&st.err_pt, 0.5) < 5.0);
    assert!(percentile(&st.err_pt, 0.95) < 20.0);
    for w in [w1x, w1y] {
        assert!((0.63..=0.73).contains(&w), "1σ fraction {w}");
    }
    for w in [w2x, w2y] {
        assert!((0.93..=0.975).contains(&w), "2σ fraction {w}");
    }
}

/// σ calibration also holds for noisier (but still accepted) intervals, where the
/// error is dominated by natural fluctuations near f_s.
#[test]
fn moderate_activity_sigma_calibration() {
    let ecfg = EstimatorConfig::default();
    let cases: Vec<_> = (0..300u64)
        .map(|i| (random_config(50_000 + i, (-1.0, -0.3)), 60_000 + i))
        .collect();
    let st = collect(&cases, &ecfg, false);
    println!(
        "MODERATE: {}/{} accepted; |error| median {:.3} pT, p95 {:.3} pT; sigma median {:.3} pT; \
         within 1σ {:.1} %, within 2σ {:.1} % ({} intervals x 2 components)",
        st.accepted,
        st.total,
        percentile(&st.err_pt, 0.5),
        percentile(&st.err_pt, 0.95),
        percentile(&st.sigma_pt, 0.5),
        100.0 * st.frac_within_all(1.0),
        100.0 * st.frac_within_all(2.0),
        st.z[0].len()
    );
    assert!((0.63..=0.73).contains(&st.frac_within_all(1.0)));
    assert!((0.93..=0.975).contains(&st.frac_within_all(2.0)));
}

/// Bias check over |d| ∈ {0, 1, 5} nT, α ∈ 0..360°, strong and weak spin-plane field.
/// Also shows the bias of a single first-order step from d = 0 (no iteration).
#[test]
fn unbiased_over_offset_alpha_and_field() {
    let ecfg = EstimatorConfig::default();
    let one_step = EstimatorConfig {
        initial_guess: InitialGuess::Zero,
        max_iterations: 1,
        ..EstimatorConfig::default()
    };
    let from_zero = EstimatorConfig {
        initial_guess: InitialGuess::Zero,
        ..EstimatorConfig::default()
    };
    // (label, |B| nT, elevation deg): |B⊥| = 50 nT and 3 nT
    let fields = [
        ("strong B_perp=50nT", 50.0, 0.0),
        ("weak B_perp=3nT", 50.0, 86.56),
    ];
    let mut worst_z: f64 = 0.0;
    for (label, bmag, el) in fields {
        for dmag in [0.0, 1.0, 5.0] {
            let cases: Vec<_> = (0..8)
                .flat_map(|ia| (0..3).map(move |rep| (ia, rep)))
                .map(|(ia, rep)| {
                    let seed = 7000 + 100 * ia + rep + (1000.0 * dmag) as u64 + (el as u64);
                    let dir = (37.0 * (ia * 3 + rep) as f64).to_radians();
                    let c = SynthConfig {
                        sample_rate_hz: 8.0,
                        sensor1_azimuth_deg: 45.0 * ia as f64 + 10.0,
                        b_magnitude_nt: bmag,
                        b_elevation_deg: el,
                        b_azimuth_deg: 123.0,
                        trend_amplitude_nt: 0.2,
                        offset_nt: [dmag * dir.cos(), dmag * dir.sin()],
                        ..SynthConfig::default()
                    };
                    (c, seed)
                })
                .collect();
            let res: Vec<_> = cases
                .par_iter()
                .map(|(c, s)| {
                    (
                        *c,
                        run(c, *s, &ecfg),
                        run(c, *s, &one_step),
                        run(c, *s, &from_zero),
                    )
                })
                .collect();
            let mut sum = [0.0; 2];
            let mut s2 = [0.0; 2];
            let mut one = [0.0_f64; 2];
            let mut maxabs: f64 = 0.0;
            let mut iters = 0usize;
            let mut zero_max: f64 = 0.0;
            let mut zero_iters = 0usize;
            for (c, r, r1, r0) in &res {
                let f0 = r0.accepted().expect("zero start converges");
                zero_iters = zero_iters.max(f0.iterations);
                let f = r
                    .accepted()
                    .unwrap_or_else(|| panic!("{label} rejected: {:?}", r.reason));
                iters = iters.max(f.iterations);
                for k in 0..2 {
                    let e = f.d_nt[k] - c.offset_nt[k];
                    sum[k] += e;
                    s2[k] += f.sigma_nt[k].powi(2);
                    maxabs = maxabs.max(e.abs());
                    let f1 = r1.fit.expect("one-step fit");
                    one[k] = one[k].max((f1.d_nt[k] - c.offset_nt[k]).abs());
                    zero_max = zero_max.max((f0.d_nt[k] - c.offset_nt[k]).abs());
                }
            }
            let n = res.len() as f64;
            let mean = [sum[0] / n, sum[1] / n];
            let se = [(s2[0] / n).sqrt() / n.sqrt(), (s2[1] / n).sqrt() / n.sqrt()];
            let z = [mean[0] / se[0], mean[1] / se[1]];
            worst_z = worst_z.max(z[0].abs()).max(z[1].abs());
            println!(
                "BIAS {label:20} |d|={dmag} nT, alpha 10..325 deg ({n} runs): mean error \
                 ({:+.3}, {:+.3}) pT = ({:+.2}, {:+.2}) s.e.; max |error| {:.3} pT; \
                 max iterations {iters}; single first-order step from 0: max |error| {:.3} pT; \
                 iterated from 0: max |error| {:.3} pT in <= {zero_iters} iterations",
                1e3 * mean[0],
                1e3 * mean[1],
                z[0],
                z[1],
                1e3 * maxabs,
                1e3 * one[0].max(one[1]),
                1e3 * zero_max,
            );
            assert!(maxabs < 0.02, "max error {maxabs}");
        }
    }
    assert!(worst_z < 3.5, "bias z {worst_z}");
}

/// Strong fluctuation power at f_s gives σ above the threshold: rejected. Quiet
/// intervals with the same geometry are accepted.
#[test]
fn active_rejected_quiet_accepted() {
    let ecfg = EstimatorConfig::default();
    let mk = |asd: f64, i: u64| {
        let mut c = random_config(90_000 + i, (-2.0, -1.0));
        c.red_asd_nt = asd;
        c.b_elevation_deg = c.b_elevation_deg.clamp(-60.0, 60.0);
        c
    };
    let act: Vec<_> = (0..60u64)
        .map(|i| (mk(10f64.powf(0.0 + (i % 10) as f64 * 0.07), i), 91_000 + i))
        .collect();
    let qui: Vec<_> = (0..60u64).map(|i| (mk(0.03, i), 92_000 + i)).collect();
    let ra: Vec<_> = act
        .par_iter()
        .map(|(c, s)| (*c, run(c, *s, &ecfg)))
        .collect();
    let rq: Vec<_> = qui
        .par_iter()
        .map(|(c, s)| (*c, run(c, *s, &ecfg)))
        .collect();
    let n_rej = ra
        .iter()
        .filter(|(_, r)| matches!(r.reason, Some(RejectReason::SigmaTooLarge { .. })))
        .count();
    let n_acc = rq.iter().filter(|(_, r)| r.reason.is_none()).count();
    let sig_a: Vec<f64> = ra
        .iter()
        .filter_map(|(_, r)| r.fit)
        .map(|f| 1e3 * f.sigma_nt[0])
        .collect();
    let sig_q: Vec<f64> = rq
        .iter()
        .filter_map(|(_, r)| r.fit)
        .map(|f| 1e3 * f.sigma_nt[0])
        .collect();
    // the σ of the rejected active intervals is still honest
    let z: Vec<f64> = ra
        .iter()
        .filter_map(|(c, r)| r.fit.map(|f| (f, c)))
        .flat_map(|(f, c)| (0..2).map(move |k| (f.d_nt[k] - c.offset_nt[k]) / f.sigma_nt[k]))
        .collect();
    let w1 = z.iter().filter(|x| x.abs() <= 1.0).count() as f64 / z.len() as f64;
    println!(
        "ACTIVE (1-4.3 nT/sqrt(Hz) at f_s): {n_rej}/{} rejected SigmaTooLarge, sigma min {:.1} pT \
         median {:.1} pT, within 1σ {:.0} %; QUIET (0.03 nT/sqrt(Hz)): {n_acc}/{} accepted, \
         sigma max {:.2} pT",
        ra.len(),
        percentile(&sig_a, 0.0),
        percentile(&sig_a, 0.5),
        100.0 * w1,
        rq.len(),
        percentile(&sig_q, 1.0),
    );
    assert_eq!(n_rej, ra.len());
    assert_eq!(n_acc, rq.len());
}

/// Spline nuisance vs per-spin polynomials and no detrending, on fields with a strong
/// slow trend and steep red noise.
#[test]
fn nuisance_models_compared() {
    let models = [
        ("cubic spline (default)", Nuisance::CubicSpline),
        ("per-spin mean", Nuisance::PerSpinPolynomial { degree: 0 }),
        ("per-spin linear", Nuisance::PerSpinPolynomial { degree: 1 }),
        (
            "per-spin quadratic",
            Nuisance::PerSpinPolynomial { degree: 2 },
        ),
    ];
    let cases: Vec<_> = (0..80u64)
        .map(|i| {
            let mut c = random_config(30_000 + i, (-1.5, -1.0));
            c.trend_amplitude_nt = 8.0;
            c.trend_period_s = 1200.0;
            c.red_corner_hz = 1e-4;
            c.b_elevation_deg = c.b_elevation_deg.clamp(-60.0, 60.0);
            (c, 31_000 + i)
        })
        .collect();
    for (label, nz) in models {
        let ecfg = EstimatorConfig {
            nuisance: nz,
            ..EstimatorConfig::default()
        };
        let st = collect(&cases, &ecfg, false);
        println!(
            "NUISANCE {label:24}: |error| median {:.3} pT p95 {:.3} pT; sigma median {:.3} pT; \
             within 1σ {:.0} %, 2σ {:.0} %",
            percentile(&st.err_pt, 0.5),
            percentile(&st.err_pt, 0.95),
            percentile(&st.sigma_pt, 0.5),
            100.0 * st.frac_within_all(1.0),
            100.0 * st.frac_within_all(2.0),
        );
        if nz == Nuisance::CubicSpline {
            assert!(percentile(&st.err_pt, 0.95) < 20.0);
            assert!((0.6..=0.76).contains(&st.frac_within_all(1.0)));
        }
    }
}

/// Degenerate inputs give rejection reasons or errors, never panics.
#[test]
fn degenerate_inputs() {
    let ecfg = EstimatorConfig::default();
    let base = SynthConfig {
        sample_rate_hz: 8.0,
        ..SynthConfig::default()
    };
    // field along the spin axis: |B⊥| ≈ 0
    let c = SynthConfig {
        b_elevation_deg: 90.0,
        trend_amplitude_nt: 0.0,
        offset_nt: [0.0, 0.0],
        ..base
    };
    let r = run(&c, 1, &ecfg);
    assert!(
        matches!(
            r.reason,
            Some(RejectReason::WeakSpinPlaneField { .. }) | Some(RejectReason::DegenerateGeometry)
        ),
        "{:?}",
        r.reason
    );
    let s = synth(&base, 2);
    // fewer than 3 spins
    let r = estimate_interval(&s.times, &s.b_omb, &s.spin_boundaries[..3], &ecfg).unwrap();
    assert_eq!(r.reason, Some(RejectReason::TooFewSpins { spins: 2 }));
    // empty input
    let r = estimate_interval(&[], &[], &[], &ecfg).unwrap();
    assert!(r.reason.is_some());
    let r = estimate_interval(&[], &[], &s.spin_boundaries, &ecfg).unwrap();
    assert!(matches!(r.reason, Some(RejectReason::DataGap { .. })));
    // length mismatch and unsorted times are API errors
    assert!(estimate_interval(&s.times[1..], &s.b_omb, &s.spin_boundaries, &ecfg).is_err());
    let mut t = s.times.clone();
    t.swap(10, 11);
    assert!(estimate_interval(&t, &s.b_omb, &s.spin_boundaries, &ecfg).is_err());
    let mut t = s.times.clone();
    t[5] = f64::NAN;
    assert!(estimate_interval(&t, &s.b_omb, &s.spin_boundaries, &ecfg).is_err());
    // a few NaN samples are tolerated, many are rejected, all-NaN too
    let mut b = s.b_omb.clone();
    for i in (0..b.len()).step_by(97) {
        b[i] = [f64::NAN; 3];
    }
    let r = estimate_interval(&s.times, &b, &s.spin_boundaries, &ecfg).unwrap();
    let f = r.accepted().expect("1 % NaN accepted");
    assert!((f.d_nt[0] - base.offset_nt[0]).abs() < 0.01);
    let mut b = s.b_omb.clone();
    for i in (0..b.len()).step_by(3) {
        b[i][1] = f64::NAN;
    }
    let r = estimate_interval(&s.times, &b, &s.spin_boundaries, &ecfg).unwrap();
    assert!(matches!(
        r.reason,
        Some(RejectReason::TooManyInvalid { .. })
    ));
    let b = vec![[f64::NAN; 3]; s.b_omb.len()];
    let r = estimate_interval(&s.times, &b, &s.spin_boundaries, &ecfg).unwrap();
    assert!(matches!(
        r.reason,
        Some(RejectReason::TooManyInvalid { .. })
    ));
    // infinite values
    let mut b = s.b_omb.clone();
    b[100][0] = f64::INFINITY;
    let r = estimate_interval(&s.times, &b, &s.spin_boundaries, &ecfg).unwrap();
    assert!(r.accepted().is_some());
    // a gap inside the interval
    let keep: Vec<usize> = (0..s.times.len())
        .filter(|&i| !(2000..2040).contains(&i))
        .collect();
    let t: Vec<f64> = keep.iter().map(|&i| s.times[i]).collect();
    let b: Vec<[f64; 3]> = keep.iter().map(|&i| s.b_omb[i]).collect();
    let r = estimate_interval(&t, &b, &s.spin_boundaries, &ecfg).unwrap();
    assert!(
        matches!(r.reason, Some(RejectReason::DataGap { .. })),
        "{:?}",
        r.reason
    );
    // constant (non-rotating) data: no spin tone information
    let b = vec![[5.0, 3.0, 1.0]; s.times.len()];
    let r = estimate_interval(&s.times, &b, &s.spin_boundaries, &ecfg).unwrap();
    assert!(r.accepted().is_none(), "{:?}", r.reason);
    // short interval: fit possible, spectrum not
    let r = estimate_interval(&s.times, &s.b_omb, &s.spin_boundaries[..6], &ecfg).unwrap();
    assert_eq!(r.reason, Some(RejectReason::InsufficientSpectrum));
    // invalid configuration
    let bad = EstimatorConfig {
        psd_band_outer: 2.5,
        ..EstimatorConfig::default()
    };
    assert!(estimate_interval(&s.times, &s.b_omb, &s.spin_boundaries, &bad).is_err());
    // Display of every reason path used above works
    println!(
        "DEGENERATE reasons print as e.g. '{}'",
        RejectReason::InsufficientSpectrum
    );
}

/// End to end through the sensor model: b_123 = M B_OMB + O_true, calibrated with
/// O_prior; the estimated d converted with M gives back O_true within σ.
#[test]
fn sensor_offsets_end_to_end() {
    let m = [
        [1.012, 0.021, -0.013],
        [-0.008, 0.987, 0.017],
        [0.011, -0.006, 1.004],
    ];
    let minv = invert(&m);
    let o_true = [2.3, -1.7, 0.4];
    let o_prior = [0.4, 1.1, 0.4]; // ΔO3 = 0
    let mut zs = vec![];
    for seed in 0..40u64 {
        let c = SynthConfig {
            sample_rate_hz: 8.0,
            offset_nt: [0.0, 0.0],
            sensor1_azimuth_deg: 9.0 * seed as f64,
            b_azimuth_deg: 17.0 * seed as f64,
            ..SynthConfig::default()
        };
        let s = synth(&c, 500 + seed);
        let b_cal: Vec<[f64; 3]> = s
            .b_omb
            .iter()
            .map(|b| {
                let raw: Vec<f64> = (0..3)
                    .map(|r| (0..3).map(|k| m[r][k] * b[k]).sum::<f64>() + o_true[r])
                    .collect();
                let x: Vec<f64> = (0..3).map(|r| raw[r] - o_prior[r]).collect();
                [0, 1, 2].map(|r| (0..3).map(|k| minv[r][k] * x[k]).sum::<f64>())
            })
            .collect();
        let r = estimate_interval(
            &s.times,
            &b_cal,
            &s.spin_boundaries,
            &EstimatorConfig::default(),
        )
        .unwrap();
        let fit = r.accepted().expect("accepted");
        let so = to_sensor_offsets(fit, &m, o_prior[0], o_prior[1]).unwrap();
        zs.push((so.o1_nt - o_true[0]) / so.sigma_o1_nt);
        zs.push((so.o2_nt - o_true[1]) / so.sigma_o2_nt);
        assert!((so.o1_nt - o_true[0]).abs() < 0.01 && (so.o2_nt - o_true[1]).abs() < 0.01);
    }
    let w2 = zs.iter().filter(|z| z.abs() <= 2.0).count() as f64 / zs.len() as f64;
    println!(
        "SENSOR: O1, O2 recovered; {:.0} % within 2σ ({} values)",
        100.0 * w2,
        zs.len()
    );
    assert!(w2 > 0.85);
    // singular matrix is an error
    let sing = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let c = SynthConfig::default();
    let fit = run(&c, 3, &EstimatorConfig::default()).fit.unwrap();
    assert!(to_sensor_offsets(&fit, &sing, 0.0, 0.0).is_err());
    // identity M: O = prior + d, σ unchanged
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let so = to_sensor_offsets(&fit, &id, 1.0, 2.0).unwrap();
    assert!((so.o1_nt - 1.0 - fit.d_nt[0]).abs() < 1e-12);
    assert!((so.sigma_o2_nt - fit.sigma_nt[1]).abs() < 1e-15);
}

#[allow(clippy::needless_range_loop)]
fn invert(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let mut inv = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            let (r1, r2) = ((c + 1) % 3, (c + 2) % 3);
            let (c1, c2) = ((r + 1) % 3, (r + 2) % 3);
            inv[r][c] = (m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]) / det;
        }
    }
    inv
}

/// Longer σ-calibration study by background spectral shape (release mode,
/// `cargo test --release --test it -- --ignored calibration_by_spectral_shape --nocapture`;
/// `CAL_N` intervals per shape, 1000 by default).
#[test]
#[ignore]
fn calibration_by_spectral_shape() {
    let ecfg = EstimatorConfig::default();
    let n: u64 = std::env::var("CAL_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    for (label, corner, asd, white, trend) in [
        (
            "red f^-2 (corner 0.1 mHz), trend 8 nT",
            1e-4,
            0.3,
            0.005,
            8.0,
        ),
        ("red f^-2 (corner 0.1 mHz), no trend", 1e-4, 0.3, 0.005, 0.0),
        ("AR(1) corner 10 mHz", 1e-2, 0.3, 0.005, 2.0),
        ("AR(1) corner 200 mHz (flat)", 0.2, 0.3, 0.005, 2.0),
        ("white sensor noise only", 1e-2, 0.0, 0.05, 2.0),
    ] {
        let cases: Vec<_> = (0..n)
            .map(|i| {
                let mut c = random_config(200_000 + i, (-1.0, -1.0 + 1e-9));
                c.red_corner_hz = corner;
                c.red_asd_nt = asd;
                c.white_asd_nt = white;
                c.trend_amplitude_nt = trend;
                c.b_elevation_deg = c.b_elevation_deg.clamp(-70.0, 70.0);
                (c, 300_000 + i)
            })
            .collect();
        let st = collect(&cases, &ecfg, false);
        let rms = |z: &[f64]| (z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64).sqrt();
        println!(
            "CAL {label:40}: rms z x {:.3} y {:.3}; within 1σ {:.1} %, 2σ {:.1} % ({} intervals)",
            rms(&st.z[0]),
            rms(&st.z[1]),
            100.0 * st.frac_within_all(1.0),
            100.0 * st.frac_within_all(2.0),
            st.z[0].len()
        );
        // A calibrated σ makes z standard normal: rms(z) = 1 and 68.3 % / 95.4 % within
        // 1σ / 2σ, to within 4 standard errors of m intervals (x and y counted apart,
        // as if independent). Measured at m = 1000 (docs/offsets.md §6): rms 0.971–1.019,
        // 67.7–71.0 % and 95.0–95.9 %; 4 standard errors are 0.09, 4.2 % and 1.9 %.
        let m = st.z[0].len() as f64;
        assert!(m >= 0.9 * n as f64, "{label}: {m} of {n} accepted");
        let se = |p: f64| (p * (1.0 - p) / (2.0 * m)).sqrt();
        for k in 0..2 {
            let r = rms(&st.z[k]);
            assert!(
                (r - 1.0).abs() < 4.0 / (2.0 * m).sqrt(),
                "{label}: rms(z) {r}"
            );
        }
        for (within, p) in [
            (st.frac_within_all(1.0), 0.683),
            (st.frac_within_all(2.0), 0.954),
        ] {
            assert!(
                (within - p).abs() < 4.0 * se(p),
                "{label}: {within} within, {p} expected"
            );
        }
    }
}

/// Noise-free check of the bias of a single first-order step from d = 0:
/// it is d |d|² / (8 |B⊥|²) along d (docs/offsets.md, "Second-order terms").
#[test]
fn first_step_bias_is_third_order() {
    let one_step = EstimatorConfig {
        initial_guess: InitialGuess::Zero,
        max_iterations: 1,
        ..EstimatorConfig::default()
    };
    for (bperp, dmag) in [(50.0, 5.0), (20.0, 2.0), (10.0, 1.0), (10.0, 3.0)] {
        let c = SynthConfig {
            sample_rate_hz: 8.0,
            b_magnitude_nt: bperp,
            b_elevation_deg: 0.0,
            red_asd_nt: 0.0,
            white_asd_nt: 0.0,
            trend_amplitude_nt: 0.0,
            spin_drift: 0.0,
            offset_nt: [dmag * 0.6, dmag * 0.8],
            ..SynthConfig::default()
        };
        let r1 = run(&c, 1, &one_step).fit.expect("fit");
        let r = run(&c, 1, &EstimatorConfig::default()).fit.expect("fit");
        let along = (r1.d_nt[0] - c.offset_nt[0]) * 0.6 + (r1.d_nt[1] - c.offset_nt[1]) * 0.8;
        let mean_only = EstimatorConfig {
            nuisance: Nuisance::PerSpinPolynomial { degree: 0 },
            ..one_step
        };
        let pm = run(&c, 1, &mean_only).fit.expect("fit");
        let along_mean = (pm.d_nt[0] - c.offset_nt[0]) * 0.6 + (pm.d_nt[1] - c.offset_nt[1]) * 0.8;
        let predicted = dmag.powi(3) / (8.0 * bperp * bperp);
        let it_err = (r.d_nt[0] - c.offset_nt[0]).hypot(r.d_nt[1] - c.offset_nt[1]);
        println!(
            "FIRSTSTEP |B_perp|={bperp} nT |d|={dmag} nT: d^3/(8 B^2) = {:.4} pT; one-step error \
             along d: spline nuisance {:.4} pT (ratio {:.3}), per-spin means {:.4} pT (ratio {:.3}); \
             iterated error {:.2e} pT",
            1e3 * predicted,
            1e3 * along,
            along / predicted,
            1e3 * along_mean,
            along_mean / predicted,
            1e3 * it_err
        );
        assert!((along / predicted - 1.0).abs() < 0.2);
        if dmag / bperp <= 0.1 {
            assert!((along_mean / predicted - 1.0).abs() < 0.02);
        }
        assert!(it_err < 1e-5);
    }
}
