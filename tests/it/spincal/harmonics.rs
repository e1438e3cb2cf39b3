//! The harmonic equations on synthetic rotations with known parameters: a field
//! that varies slowly in DMPA, seen by a sensor `truth` and calibrated with a prior
//! that differs from it; the harmonic estimate and the parameter update, repeated,
//! must give the truth's observable parameters (docs/spin-harmonics.md).

use crate::support::{self, sensor_model};
use fgmcal::offsets::{interval_harmonics, HarmonicConfig};
use fgmcal::sensor::{mat_vec, CalParams};
use fgmcal::spincal::{self, gain_ratio, moved, orthogonality_deg};

/// One 15-min interval: 16 S/s, 45 spins of 20 s, sun pulses at 0, 20, … s.
struct Rotation {
    t: Vec<f64>,
    bounds: Vec<f64>,
    /// The true field in OMB.
    b_omb: Vec<[f64; 3]>,
}

/// Sensor 1's azimuth in DMPA (unknown to the estimator: it must not need it).
const ALPHA_DEG: f64 = 37.25;

/// The true field: a polynomial of degree ≤ 2 in time in DMPA, so that the cubic
/// spline nuisance holds it exactly, with `noise` (nT per component, white, from a
/// fixed-seed generator) on top.
fn rotation(bperp: f64, noise: f64, seed: u64) -> Rotation {
    let (fs, period, spins) = (16.0, 20.0, 45usize);
    let n = (spins as f64 * period * fs) as usize;
    let mut rng = Lcg(seed);
    let t: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) / fs).collect();
    let bounds: Vec<f64> = (0..=spins).map(|k| k as f64 * period).collect();
    let alpha = ALPHA_DEG.to_radians();
    let b_omb = t
        .iter()
        .map(|&s| {
            let u = s / 900.0;
            let bx = bperp * (0.8 + 0.15 * u - 0.05 * u * u);
            let by = bperp * (-0.6 + 0.1 * u + 0.08 * u * u);
            let bz = 0.7 * bperp * (1.0 - 0.3 * u);
            let psi = std::f64::consts::TAU * s / period + alpha;
            let (sn, cs) = psi.sin_cos();
            [
                cs * bx + sn * by + noise * rng.gauss(),
                -sn * bx + cs * by + noise * rng.gauss(),
                bz + noise * rng.gauss(),
            ]
        })
        .collect();
    Rotation { t, bounds, b_omb }
}

/// The sensor's readings of the field, calibrated with `cal`.
fn calibrated(r: &Rotation, truth: &CalParams, cal: &CalParams) -> Vec<[f64; 3]> {
    let inv = cal.inverse_matrix().unwrap();
    r.b_omb
        .iter()
        .map(|&b| {
            let raw = truth.forward(b);
            mat_vec(
                &inv,
                [raw[0] - cal.o[0], raw[1] - cal.o[1], raw[2] - cal.o[2]],
            )
        })
        .collect()
}

fn truth() -> CalParams {
    CalParams {
        g: [1.0123, 0.9871, 1.0042],
        dtheta: [0.31, -0.22],
        dphi: [0.45, -0.38],
        u3: [0.011, -0.007],
        o: [3.2, -1.7, 0.9],
    }
}

/// A prior off along the observable directions (G2/G1 by 1e-3, the orthogonality
/// by 0.06°, U3 by sin 0.03° and 0.02°) and in its offsets by 0.2–0.4 nT.
fn prior() -> CalParams {
    let mut p = moved(
        &truth(),
        [-5e-4, 0.03, 0.03_f64.to_radians(), -0.02_f64.to_radians()],
    );
    p.o = [3.4, -2.1, 0.9];
    p
}

/// Harmonics and update, repeated `n` times from the prior; the parameters after
/// each step.
fn iterate(r: &Rotation, n: usize) -> Vec<spincal::InFlight> {
    let (t, p0) = (truth(), prior());
    let mut cur = p0;
    let mut out = Vec::new();
    for _ in 0..n {
        let c = calibrated(r, &t, &cur);
        let h = interval_harmonics(&r.t, &c, &r.bounds, &HarmonicConfig::default())
            .unwrap()
            .expect("an estimate");
        let up = spincal::update(&cur, &spincal::single(&h)).unwrap();
        cur = up.params;
        out.push(up);
    }
    out
}

fn errors(p: &CalParams) -> [f64; 4] {
    let t = truth();
    [
        gain_ratio(p) - gain_ratio(&t),
        orthogonality_deg(p) - orthogonality_deg(&t),
        p.u3[0] - t.u3[0],
        p.u3[1] - t.u3[1],
    ]
}

#[test]
fn noise_free_rotation_recovers_the_observable_parameters_to_1e_7() {
    let r = rotation(60.0, 0.0, 1);
    let steps = iterate(&r, 3);
    let e: Vec<[f64; 4]> = steps.iter().map(|s| errors(&s.params)).collect();
    let worst = |e: &[f64; 4]| e.iter().map(|x| x.abs()).fold(0.0, f64::max);
    eprintln!("errors per step (G2/G1, orth °, U3a, U3b): {e:?}");
    // The prior is off by 1e-3 and 0.06°: the first step must take it to the
    // second order, the next to the truth.
    assert!(worst(&e[0]) < 1e-5, "{:?}", e[0]);
    for ek in &e[1..] {
        assert!(ek[0].abs() < 1e-7 && ek[2].abs() < 1e-7 && ek[3].abs() < 1e-7);
        assert!(ek[1].abs() < 1e-7, "{ek:?}");
    }
    // What the spin cannot see stays the prior's.
    let (p0, last) = (prior(), steps[2].params);
    assert!((last.g[0] * last.g[1] - p0.g[0] * p0.g[1]).abs() < 1e-14);
    assert!((last.dphi[0] + last.dphi[1] - p0.dphi[0] - p0.dphi[1]).abs() < 1e-12);
    assert_eq!((last.g[2], last.dtheta, last.o), (p0.g[2], p0.dtheta, p0.o));
}

#[test]
fn the_sigma_of_an_interval_matches_the_scatter_over_noise_realisations() {
    // 1 nT white noise on a 60 nT field: the scatter is 1e-5 to 1e-4, far above
    // the noise-free bias (< 1e-7, the test above).
    let (t, p) = (truth(), prior());
    let cfg = HarmonicConfig::default();
    let n = 40;
    let mut pulls: Vec<[f64; 4]> = Vec::new();
    for seed in 0..n {
        let r = rotation(60.0, 1.0, 100 + seed);
        let clean = rotation(60.0, 0.0, 1);
        let h = interval_harmonics(&r.t, &calibrated(&r, &t, &p), &r.bounds, &cfg)
            .unwrap()
            .unwrap();
        let h0 = interval_harmonics(&clean.t, &calibrated(&clean, &t, &p), &clean.bounds, &cfg)
            .unwrap()
            .unwrap();
        pulls.push([
            (h.s[0] - h0.s[0]) / h.s_sigma[0],
            (h.s[1] - h0.s[1]) / h.s_sigma[1],
            (h.ez[0] - h0.ez[0]) / h.ez_sigma[0],
            (h.ez[1] - h0.ez[1]) / h.ez_sigma[1],
        ]);
    }
    for k in 0..4 {
        let rms = (pulls.iter().map(|p| p[k] * p[k]).sum::<f64>() / n as f64).sqrt();
        eprintln!("pull rms, observable {k}: {rms:.3}");
        // 40 realisations: the rms of unit pulls is within ±0.25 at about 2.2σ.
        assert!((0.75..1.3).contains(&rms), "observable {k}: pull rms {rms}");
    }
}

/// The same recovery with tests/python/sensor_model.py as the sensor and as the
/// calibration: the truth's readings and every calibration come from the contract's
/// formulas written independently, so a wrong sign or axis in fgmcal's harmonic
/// equations cannot cancel against the same mistake in `CalParams::matrix`.
#[test]
fn recovery_holds_with_the_independent_sensor_model() {
    let r = rotation(60.0, 0.0, 1);
    let dir = support::tmpdir("spincal-python");
    let sun: Vec<i64> = (0..=46).map(|k| k * 20_000_000_000i64).collect();
    let call = |k: usize, p: &CalParams, raw: &[[f64; 3]]| -> serde_json::Value {
        let inp = serde_json::json!({
            "prior_csv": sensor_model::prior_csv(p.columns(), p.columns()),
            "sensor1_azimuth_deg": ALPHA_DEG,
            "sun_epoch": sun,
            "samples": r.t.iter().zip(raw).map(|(&t, b)| serde_json::json!({
                "t": (t * 1e9).round() as i64,
                "range": 0,
                "b_123": b,
            })).collect::<Vec<_>>(),
        });
        sensor_model::run(&dir, &k.to_string(), &inp)
    };
    let mat = |v: &serde_json::Value| -> [[f64; 3]; 3] {
        let m: Vec<Vec<f64>> = serde_json::from_value(v["matrix"]["low"].clone()).unwrap();
        [
            [m[0][0], m[0][1], m[0][2]],
            [m[1][0], m[1][1], m[1][2]],
            [m[2][0], m[2][1], m[2][2]],
        ]
    };
    // The truth's readings from Python's matrix of the truth.
    let t = truth();
    let mt = mat(&call(99, &t, &r.b_omb[..1]));
    let raw: Vec<[f64; 3]> = r
        .b_omb
        .iter()
        .map(|&b| {
            let m = mat_vec(&mt, b);
            [m[0] + t.o[0], m[1] + t.o[1], m[2] + t.o[2]]
        })
        .collect();
    let mut cur = prior();
    let mut last = [f64::NAN; 4];
    for k in 0..3 {
        let out = call(k, &cur, &raw);
        let c: Vec<[f64; 3]> = out["samples"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| serde_json::from_value(s["b_omb"].clone()).unwrap())
            .collect();
        let h = interval_harmonics(&r.t, &c, &r.bounds, &HarmonicConfig::default())
            .unwrap()
            .unwrap();
        cur = spincal::update(&cur, &spincal::single(&h)).unwrap().params;
        last = errors(&cur);
    }
    eprintln!("errors after 3 steps through sensor_model.py: {last:?}");
    assert!(last[0].abs() < 1e-7 && last[2].abs() < 1e-7 && last[3].abs() < 1e-7);
    assert!(last[1].abs() < 1e-7, "{last:?}");
}

/// Deterministic pseudo-random numbers.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// A standard normal deviate (Box–Muller).
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.next(), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}
