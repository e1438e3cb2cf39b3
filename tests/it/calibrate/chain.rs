//! The calibration chain: 12-parameter inverse, despin, DMPA → GSE, GSM inside
//! `calibrate`, parallel determinism and bad inputs.

#![allow(clippy::needless_range_loop)] // component loops over [x, y, z] read best indexed

use fgmcal::calibrate::{
    calibrate, calibrate_sample, dmpa_basis_gse, flag, gse_to_gsm_matrix, omb_to_dmpa, positions,
    CalibrateConfig, CalibrateError, CalibrateInput, SpinPhase,
};
use fgmcal::sensor::{mat_vec, CalParams};
use fgmcal::table::{CalRow, CalTable, TableEval};
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::TAU;

const S: i64 = 1_000_000_000;

fn t0() -> i64 {
    Tt2000::parse_utc("2016-07-02T06:00:00Z").unwrap().0
}

fn params_low() -> CalParams {
    CalParams {
        g: [1.0123, 0.9871, 1.0042],
        dtheta: [0.31, -0.22],
        dphi: [0.45, -0.38],
        u3: [0.011, -0.007],
        o: [3.2, -1.7, 0.9],
    }
}

fn params_high() -> CalParams {
    CalParams {
        g: [0.9912, 1.0077, 0.9958],
        dtheta: [-0.41, 0.27],
        dphi: [-0.18, 0.52],
        u3: [-0.009, 0.013],
        o: [-12.5, 8.25, 4.0],
    }
}

fn table(header: &[(&str, &str)], rows: Vec<(i64, FieldRange, CalParams)>) -> CalTable {
    CalTable {
        header: header
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
        rows: rows
            .into_iter()
            .map(|(t, range, params)| CalRow {
                valid_from: Tt2000(t),
                range,
                params,
                sigma: None,
            })
            .collect(),
    }
}

/// Irregular, drifting sun pulses from `start` for `n` spins.
fn drifting_pulses(start: i64, n: usize, rng: &mut ChaCha8Rng) -> Vec<i64> {
    let mut t = start;
    let mut v = vec![t];
    for k in 0..n {
        let p = 20.0 * (1.0 + 0.004 * (k as f64 / 7.0).sin()) + rng.gen_range(-0.01..0.01);
        t += (p * 1e9) as i64;
        v.push(t);
    }
    v
}

/// φ by the contract's words, by linear scan (independent of the library).
fn phase_by_definition(t: i64, sun: &[i64]) -> f64 {
    let k = sun.iter().rposition(|&p| p <= t).unwrap();
    TAU * (t - sun[k]) as f64 / (sun[k + 1] - sun[k]) as f64
}

/// B_OMB from B_DMPA by the contract's equations.
fn spin_up(b: [f64; 3], psi: f64) -> [f64; 3] {
    [
        psi.cos() * b[0] + psi.sin() * b[1],
        -psi.sin() * b[0] + psi.cos() * b[1],
        b[2],
    ]
}

fn true_dmpa(t: i64) -> [f64; 3] {
    let s = (t - t0()) as f64 * 1e-9;
    [
        40.0 + 15.0 * (s / 300.0).sin(),
        -25.0 + 10.0 * (s / 170.0).cos(),
        12.0 + 3.0 * (s / 90.0).sin(),
    ]
}

struct Scene {
    epoch: Vec<i64>,
    b_123: Vec<[f32; 3]>,
    range: Vec<u8>,
    sun: Vec<i64>,
    state_epoch: Vec<i64>,
    axis: Vec<[f64; 3]>,
    alpha_deg: f64,
    omb: Vec<[f64; 3]>,
}

impl Scene {
    fn input(&self) -> CalibrateInput<'_> {
        CalibrateInput {
            epoch: &self.epoch,
            b_123: &self.b_123,
            range: &self.range,
            sun_epoch: &self.sun,
            state_epoch: &self.state_epoch,
            spin_axis_gse: &self.axis,
            sensor1_azimuth_deg: self.alpha_deg,
        }
    }
}

/// One hour at 16 S/s, high range in the middle third, a known DMPA field spun up
/// with drifting pulses, through the forward sensor model of each range.
fn scene(seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = t0();
    let n = 3600 * 16;
    let epoch: Vec<i64> = (0..n).map(|i| start + i as i64 * S / 16).collect();
    let sun = drifting_pulses(start - 30 * S, 190, &mut rng);
    let state_epoch: Vec<i64> = (-2..125).map(|k| start + k * 30 * S).collect();
    let axis: Vec<[f64; 3]> = state_epoch
        .iter()
        .map(|&t| {
            let a = 0.05 + 0.01 * ((t - start) as f64 * 1e-9 / 3600.0);
            let v = [a.sin() * 0.3, -a.sin(), a.cos()];
            let m = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / m, v[1] / m, v[2] / m]
        })
        .collect();
    let alpha_deg: f64 = 37.5;
    let range: Vec<u8> = (0..n)
        .map(|i| u8::from(i >= n / 3 && i < 2 * n / 3))
        .collect();
    let mut omb = Vec::with_capacity(n);
    let mut b_123 = Vec::with_capacity(n);
    for (i, &t) in epoch.iter().enumerate() {
        let psi = phase_by_definition(t, &sun) + alpha_deg.to_radians();
        let o = spin_up(true_dmpa(t), psi);
        let p = if range[i] == 1 {
            params_high()
        } else {
            params_low()
        };
        let raw = p.forward(o);
        omb.push(o);
        b_123.push([raw[0] as f32, raw[1] as f32, raw[2] as f32]);
    }
    Scene {
        epoch,
        b_123,
        range,
        sun,
        state_epoch,
        axis,
        alpha_deg,
        omb,
    }
}

fn scene_table() -> CalTable {
    table(
        &[],
        vec![
            (t0() - 3600 * S, FieldRange::Low, params_low()),
            (t0() - 3600 * S, FieldRange::High, params_high()),
        ],
    )
}

#[test]
fn twelve_parameter_inverse_recovers_omb() {
    let sc = scene(1);
    let eval = TableEval::new(&scene_table()).unwrap();
    let fr = calibrate(&sc.input(), &eval, &CalibrateConfig::default()).unwrap();
    assert_eq!(fr.flags.len(), sc.epoch.len());
    assert_eq!(fr.counts.range_change, 2 * (2 * 2 * 16 + 2));
    let mut max_abs = 0.0f64;
    let mut max_rel = 0.0f64;
    for (i, o) in sc.omb.iter().enumerate() {
        // Only the two range changes of the scene are flagged.
        assert_eq!(fr.flags[i] & !flag::RANGE_CHANGE, 0, "sample {i}");
        let m = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
        for k in 0..3 {
            let e = (fr.bcs[i][k] as f64 - o[k]).abs();
            max_abs = max_abs.max(e);
            max_rel = max_rel.max(e / m);
        }
        assert!((fr.bcs[i][3] as f64 - m).abs() / m < 1e-6);
    }
    // b_123 is float32 in L1 and the products are float32: the error is that rounding.
    println!("12-parameter inverse through calibrate(): max |ΔB| = {max_abs:.3e} nT, max relative {max_rel:.3e}");
    assert!(max_rel < 5e-7, "{max_rel}");

    // In f64 the inverse is exact to rounding, for both ranges.
    let mut worst = 0.0f64;
    for (range, p) in [
        (FieldRange::Low, params_low()),
        (FieldRange::High, params_high()),
    ] {
        let cal = eval.at(range, Tt2000(t0())).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..10_000 {
            let b = [
                rng.gen_range(-600.0..600.0),
                rng.gen_range(-600.0..600.0),
                rng.gen_range(-600.0..600.0),
            ];
            let back = calibrate_sample(&cal, p.forward(b));
            for k in 0..3 {
                worst = worst.max((back[k] - b[k]).abs());
            }
        }
    }
    println!("12-parameter inverse in f64: max |ΔB| = {worst:.3e} nT (|B| ≤ 1040 nT)");
    assert!(worst < 1e-11, "{worst}");
}

#[test]
fn linear_offsets_are_interpolated() {
    let t_a = t0();
    let t_b = t0() + 3600 * S;
    let mut pa = params_low();
    let mut pb = params_low();
    pa.o = [1.0, -2.0, 0.5];
    pb.o = [3.0, 2.0, 0.5];
    pb.g[0] = 1.5; // must not be used before t_b: gains step
    let tab = table(
        &[("offset_interpolation", "linear")],
        vec![(t_a, FieldRange::Low, pa), (t_b, FieldRange::Low, pb)],
    );
    let eval = TableEval::new(&tab).unwrap();
    let t = t_a + 900 * S; // a quarter of the way
    let mut truth = pa;
    truth.o = [1.5, -1.0, 0.5];
    let b = [100.0, -50.0, 20.0];
    let back = calibrate_sample(
        &eval.at(FieldRange::Low, Tt2000(t)).unwrap(),
        truth.forward(b),
    );
    for k in 0..3 {
        assert!((back[k] - b[k]).abs() < 1e-11);
    }
}

#[test]
fn despin_round_trip_with_drifting_spin() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let start = t0();
    let sun = drifting_pulses(start, 400, &mut rng);
    let model = SpinPhase::new(&sun, 1.5).unwrap();
    // Exactness of the phase between pulses.
    for k in 0..sun.len() - 1 {
        assert_eq!(model.phase(sun[k]), Some(0.0));
        let d = sun[k + 1] - sun[k];
        if d % 2 == 0 {
            assert_eq!(model.phase(sun[k] + d / 2), Some(std::f64::consts::PI));
        }
        assert!(model.phase(sun[k + 1] - 1).unwrap() < TAU);
    }
    let alpha = 123.4f64.to_radians();
    let mut cur = model.cursor();
    let mut worst = 0.0f64;
    let t_end = *sun.last().unwrap();
    let mut t = start;
    while t < t_end {
        let phi_def = phase_by_definition(t, &sun);
        let phi = cur.phase(t).unwrap();
        assert!((phi - phi_def).abs() <= 1e-15 * TAU, "{phi} {phi_def}");
        let b = true_dmpa(t);
        let omb = spin_up(b, phi_def + alpha);
        let back = omb_to_dmpa(omb, phi + alpha);
        let m = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        for k in 0..3 {
            worst = worst.max((back[k] - b[k]).abs() / m);
        }
        t += 62_500_000 + rng.gen_range(0..1000); // ~16 S/s with jitter
    }
    println!("despin round trip: max relative error {worst:.3e}");
    assert!(worst < 1e-12, "{worst}");
}

#[test]
fn calibrate_despins_to_the_true_dmpa_field() {
    let sc = scene(2);
    let eval = TableEval::new(&scene_table()).unwrap();
    let fr = calibrate(&sc.input(), &eval, &CalibrateConfig::default()).unwrap();
    let mut worst = 0.0f64;
    for (i, &t) in sc.epoch.iter().enumerate() {
        let b = true_dmpa(t);
        let m = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        for k in 0..3 {
            worst = worst.max((fr.dmpa[i][k] as f64 - b[k]).abs() / m);
        }
    }
    println!("calibrate() DMPA vs truth: max relative error {worst:.3e} (float32 in and out)");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn dmpa_basis_properties() {
    let id = dmpa_basis_gse([0.0, 0.0, 1.0]).unwrap();
    for (i, row) in id.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            assert_eq!(*v, if i == j { 1.0 } else { 0.0 });
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..1000 {
        let a = [
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0f64),
        ];
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        if n < 0.1 || (a[0] / n).abs() > 0.999 {
            continue;
        }
        let m = dmpa_basis_gse(a).unwrap();
        let col = |j: usize| [m[0][j], m[1][j], m[2][j]];
        let (x, y, z) = (col(0), col(1), col(2));
        let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        for (u, v, want) in [
            (x, x, 1.0),
            (y, y, 1.0),
            (z, z, 1.0),
            (x, y, 0.0),
            (y, z, 0.0),
            (x, z, 0.0),
        ] {
            assert!((dot(u, v) - want).abs() < 1e-14);
        }
        // z is the axis; right-handed; x in the X–z plane, towards the Sun; y ⊥ GSE X.
        for k in 0..3 {
            assert!((z[k] - a[k] / n).abs() < 1e-15);
        }
        let cross = [
            x[1] * y[2] - x[2] * y[1],
            x[2] * y[0] - x[0] * y[2],
            x[0] * y[1] - x[1] * y[0],
        ];
        for k in 0..3 {
            assert!((cross[k] - z[k]).abs() < 1e-14);
        }
        assert!(x[0] > 0.0 && y[0].abs() < 1e-15);
    }
}

#[test]
fn gse_equals_dmpa_for_an_axis_along_gse_z() {
    let mut sc = scene(4);
    for a in sc.axis.iter_mut() {
        *a = [0.0, 0.0, 1.0];
    }
    let eval = TableEval::new(&scene_table()).unwrap();
    let fr = calibrate(&sc.input(), &eval, &CalibrateConfig::default()).unwrap();
    for i in 0..sc.epoch.len() {
        assert_eq!(fr.gse[i], fr.dmpa[i]);
    }
}

#[test]
fn gse_and_gsm_follow_the_pieces() {
    let sc = scene(5);
    let eval = TableEval::new(&scene_table()).unwrap();
    let fr = calibrate(&sc.input(), &eval, &CalibrateConfig::default()).unwrap();
    let att = fgmcal::calibrate::Attitude::new(&sc.state_epoch, &sc.axis, 300.0).unwrap();
    for i in (0..sc.epoch.len()).step_by(97) {
        let t = sc.epoch[i];
        let d = [
            fr.dmpa[i][0] as f64,
            fr.dmpa[i][1] as f64,
            fr.dmpa[i][2] as f64,
        ];
        let g = mat_vec(&att.basis_at(t).unwrap(), d);
        let m = gse_to_gsm_matrix(Tt2000(t)).unwrap();
        let gg = mat_vec(&m, g);
        let mag = fr.dmpa[i][3] as f64;
        for k in 0..3 {
            assert!((fr.gse[i][k] as f64 - g[k]).abs() < 1e-6 * mag);
            assert!((fr.gsm[i][k] as f64 - gg[k]).abs() < 1e-6 * mag);
        }
        assert_eq!(fr.gse[i][3], fr.bcs[i][3]);
        assert_eq!(fr.gsm[i][3], fr.bcs[i][3]);
    }
    let r = positions(
        &sc.state_epoch,
        &vec![[60000.0, -20000.0, 5000.0]; sc.state_epoch.len()],
    )
    .unwrap();
    assert_eq!(r.r_gse.len(), sc.state_epoch.len());
    let want_r = (60000.0f64.powi(2) + 20000.0f64.powi(2) + 5000.0f64.powi(2)).sqrt();
    assert!((r.r_gsm[3][3] as f64 - want_r).abs() < 1e-2);
    assert_eq!(r.r_gsm[3][0], 60000.0);
}

#[test]
fn result_does_not_depend_on_threads_or_chunking() {
    let sc = scene(6);
    let eval = TableEval::new(&scene_table()).unwrap();
    let base = calibrate(&sc.input(), &eval, &CalibrateConfig::default()).unwrap();
    let cfg = CalibrateConfig {
        chunk_len: 777,
        ..Default::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let one = pool
        .install(|| calibrate(&sc.input(), &eval, &cfg))
        .unwrap();
    // Bitwise equal (NaN-free here).
    assert_eq!(base, one);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let sc = scene(8);
    let eval = TableEval::new(&scene_table()).unwrap();
    let cfg = CalibrateConfig::default();
    let mut inp = sc.input();
    let short = &sc.range[..10];
    inp.range = short;
    assert!(matches!(
        calibrate(&inp, &eval, &cfg),
        Err(CalibrateError::LengthMismatch { what: "range", .. })
    ));
    let mut r = sc.range.clone();
    r[5] = 2;
    let mut inp = sc.input();
    inp.range = &r;
    assert_eq!(
        calibrate(&inp, &eval, &cfg),
        Err(CalibrateError::BadRange { index: 5, value: 2 })
    );
    let mut e = sc.epoch.clone();
    e[9] = e[8];
    let mut inp = sc.input();
    inp.epoch = &e;
    assert!(matches!(
        calibrate(&inp, &eval, &cfg),
        Err(CalibrateError::NotIncreasing {
            series: "epoch",
            index: 9,
            ..
        })
    ));
    let mut s = sc.sun.clone();
    s.swap(3, 4);
    let mut inp = sc.input();
    inp.sun_epoch = &s;
    assert!(matches!(
        calibrate(&inp, &eval, &cfg),
        Err(CalibrateError::NotIncreasing {
            series: "sun_epoch",
            ..
        })
    ));
    let bad = CalibrateConfig {
        chunk_len: 0,
        ..Default::default()
    };
    assert!(matches!(
        calibrate(&sc.input(), &eval, &bad),
        Err(CalibrateError::Config(_))
    ));
    // Empty input is fine.
    let empty = CalibrateInput {
        epoch: &[],
        b_123: &[],
        range: &[],
        sun_epoch: &[],
        state_epoch: &[],
        spin_axis_gse: &[],
        sensor1_azimuth_deg: 0.0,
    };
    let fr = calibrate(&empty, &eval, &cfg).unwrap();
    assert!(fr.flags.is_empty());
}
