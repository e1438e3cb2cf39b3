//! Calibrated with the true table (the simulator's true ten parameters, which the
//! hard archive's prior misses by up to 1.5e-3 and 0.05°, and the true offsets at
//! every sample), L2 DMPA equals the simulator's true field to within the sensor
//! noise and quantisation.
//!
//! The simulator and the calibration share `CalParams::matrix()`, so that test alone
//! cannot see an error in the sensor model's convention. The sensor model and the
//! despin are therefore also checked against an independent NumPy implementation of
//! the contract's formulas (tests/python/sensor_model.py) and against values
//! computed by hand.

use crate::support;

use fgmcal::calibrate::{self, CalibrateConfig, CalibrateInput};
use fgmcal::l1::{load_span, parse_prior, Archive};
use fgmcal::sensor::CalParams;
use fgmcal::table::{CalRow, CalTable, TableEval};
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};
use std::path::Path;
use support::sensor_model::{self, prior_csv};
use support::truth;

#[test]
fn true_table_gives_the_true_field_within_noise() {
    let root = truth::testdata();
    let archive = Archive::scan(&root.join("l1")).unwrap();
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let t = truth::load(&root, "mms1", "afg");
    let days = &archive.days[&(sc, inst)];
    let (d0, _) = days.iter().nth(2).unwrap();
    let t0 = Tt2000::from_date(*d0).unwrap();
    let t1 = Tt2000::from_date(d0.succ_opt().unwrap()).unwrap();
    let span = load_span(days, t0, t1, 600.0).unwrap();
    // One row per sample with the true offsets, linear between: the truth at every sample.
    let mut rows = Vec::new();
    let r = t.span(t0.0, t1.0);
    for i in r.clone() {
        let range = FieldRange::from_code(t.range[i]).unwrap();
        // The true ten parameters (the hard archive's prior carries errors in them).
        let o = [
            t.offsets[i][0] as f64,
            t.offsets[i][1] as f64,
            t.offsets[i][2] as f64,
        ];
        let p = t
            .events
            .instrument_model
            .params(range == FieldRange::High, o);
        rows.push(CalRow {
            valid_from: Tt2000(t.epoch[i]),
            range,
            params: p,
            sigma: None,
        });
    }
    rows.sort_by_key(|r| (r.range, r.valid_from));
    let table = CalTable {
        header: vec![("offset_interpolation".into(), "linear".into())],
        rows,
    };
    let eval = TableEval::new(&table).unwrap();
    let f = calibrate::calibrate(
        &fgmcal::pipeline::calibrate_input(&span),
        &eval,
        &CalibrateConfig::default(),
    )
    .unwrap();
    assert_eq!(span.epoch, t.epoch[r.clone()].to_vec());
    let im = &t.events.instrument_model;
    let rate = 1.0; // the test archive's fast-survey rate; slow is 0.5 S/s
    let noise = (im.noise_asd_nt.powi(2) * rate / 2.0 + im.lsb_low_nt.powi(2) / 12.0).sqrt();
    // The spin-plane magnitude and the spin-axis component: the hard archive's sun
    // pulses are jittered (3 ms, ~1e-3 rad of despin phase, ~40 pT of a 40 nT spin-plane
    // field), and the contract's phase is linear between the pulses as recorded, so
    // the DMPA x and y of L2 differ from the truth's by that rotation. The despin itself
    // is checked against NumPy and hand values below.
    let mut sq = [0.0f64; 2];
    let mut n = 0usize;
    for (k, i) in r.enumerate() {
        if f.flags[k] != 0 || t.range[i] != 0 {
            continue;
        }
        let (b, tb) = (f.dmpa[k], t.b_dmpa[i]);
        let perp = (b[0] as f64).hypot(b[1] as f64) - (tb[0] as f64).hypot(tb[1] as f64);
        sq[0] += perp * perp;
        sq[1] += (b[2] as f64 - tb[2] as f64).powi(2);
        n += 1;
    }
    assert!(n >= 30_000, "{n} good low-range samples");
    let rms: Vec<f64> = sq.iter().map(|s| (s / n as f64).sqrt()).collect();
    println!(
        "true table, low range, {n} samples: DMPA - truth RMS |B_perp| {:.2} z {:.2} pT; noise + quantisation per component at most {:.2} pT",
        rms[0] * 1e3,
        rms[1] * 1e3,
        noise * 1e3
    );
    for x in rms {
        assert!(x <= 1.5 * noise, "{x} nT against {noise} nT");
    }
}

/// Deterministic pseudo-random numbers in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// fgmcal's calibration of the prior's rows (parsed by fgmcal) against
/// tests/python/sensor_model.py on the same CSV text and readings: the matrix, B_OMB
/// in f64 (`TableEval` + `calibrate_sample`, as `calibrate` does it), the simulator's
/// forward model, and `calibrate`'s f32 BCS and DMPA outputs.
#[test]
fn sensor_model_matches_an_independent_implementation_of_the_contract() {
    // G1 G2 G3 dTheta1 dTheta2 dPhi1 dPhi2 U3a U3b O1 O2 O3 (degrees, nT).
    let sets: [([f64; 12], [f64; 12]); 4] = [
        // The contract's example prior.
        (
            [
                1.0012, 0.9987, 1.0003, 0.012, -0.008, 0.021, -0.015, 0.0011, -0.0007, 0.10, -0.20,
                -1.25,
            ],
            [
                1.0020, 0.9979, 1.0010, 0.015, -0.006, 0.020, -0.013, 0.0012, -0.0006, 2.10, -1.40,
                -3.00,
            ],
        ),
        // Large gains, angles of degrees and offsets of nT.
        (
            [
                1.08, 0.93, 1.12, 2.5, -1.7, 3.1, -2.4, 0.04, -0.03, 5.5, -3.25, 12.0,
            ],
            [
                0.91, 1.07, 0.95, -1.9, 2.2, -2.8, 1.6, -0.035, 0.045, -25.0, 40.0, -8.5,
            ],
        ),
        // Near the prior's bounds (schemas/prior_cal.json), signs the other way.
        (
            [
                0.8, 1.25, 1.05, -4.8, 4.5, 4.9, -3.7, -0.095, 0.08, -1.0, 2.0, -3.0,
            ],
            [
                1.2, 0.85, 0.9, 4.2, -4.9, -3.3, 4.7, 0.09, -0.1, 150.0, -75.0, 30.0,
            ],
        ),
        // Each term alone: dTheta1, dPhi2 and U3b in low; gains and offsets in high.
        (
            [1.0, 1.0, 1.0, 5.0, 0.0, 0.0, 4.0, 0.0, 0.1, 0.0, 0.0, 0.0],
            [
                1.5, 0.5, 1.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 7.0, -9.0, 11.0,
            ],
        ),
    ];
    let dir = support::tmpdir("sensor-model");
    let date = chrono::NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let t0 = Tt2000::from_date(date).unwrap().0;
    let ns = 1_000_000_000i64;
    let mut rng = Lcg(20);
    // Sun pulses about 20 s apart with a few ms of jitter, for 10 spins.
    let sun: Vec<i64> = (0..12)
        .map(|k| t0 + k * 20 * ns + (rng.next() * 5e6) as i64)
        .collect();
    // 60 samples over the spins (the last sample still before the last pulse); the
    // first half in low range, the second in high.
    let n = 60usize;
    let epoch: Vec<i64> = (0..n as i64)
        .map(|i| sun[0] + 1 + i * 3_300_000_000 + (rng.next().abs() * 1e9) as i64)
        .collect();
    let range: Vec<u8> = (0..n).map(|i| u8::from(i >= n / 2)).collect();
    let b_123: Vec<[f32; 3]> = range
        .iter()
        .map(|&r| {
            let s = if r == 0 { 500.0 } else { 5000.0 };
            [
                (s * rng.next()) as f32,
                (s * rng.next()) as f32,
                (s * rng.next()) as f32,
            ]
        })
        .collect();
    let state_epoch: Vec<i64> = (-10..=10).map(|k| t0 + k * 60 * ns).collect();
    let spin_axis = vec![[0.0, 0.0, 1.0]; state_epoch.len()];
    let alpha = 37.25;
    let (mut worst_m, mut worst_omb, mut worst_fwd, mut worst_f32, mut compared) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0usize);
    for (k, (low, high)) in sets.iter().enumerate() {
        let csv = prior_csv(*low, *high);
        let table = parse_prior(Path::new("mms1_afg_prior_cal_v1.0.0.csv"), &csv).unwrap();
        let eval = TableEval::new(&table).unwrap();
        let inp = serde_json::json!({
            "prior_csv": csv,
            "sensor1_azimuth_deg": alpha,
            "sun_epoch": sun,
            "samples": (0..n).map(|i| serde_json::json!({
                "t": epoch[i],
                "range": range[i],
                "b_123": b_123[i].iter().map(|&x| x as f64).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        });
        let py = sensor_model::run(&dir, &k.to_string(), &inp);
        let f64s = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        // The matrix, of the rows fgmcal parsed.
        for (name, fr) in [("low", FieldRange::Low), ("high", FieldRange::High)] {
            let m = eval.row_params(fr, Tt2000(t0)).unwrap().matrix();
            for i in 0..3 {
                let want = f64s(&py["matrix"][name][i]);
                for j in 0..3 {
                    let d = (m[i][j] - want[j]).abs();
                    worst_m = worst_m.max(d);
                    assert!(
                        d <= 1e-12,
                        "set {k} {name}: M[{i}][{j}] = {} against the contract's {}",
                        m[i][j],
                        want[j]
                    );
                }
            }
        }
        let f = calibrate::calibrate(
            &CalibrateInput {
                epoch: &epoch,
                b_123: &b_123,
                range: &range,
                sun_epoch: &sun,
                state_epoch: &state_epoch,
                spin_axis_gse: &spin_axis,
                sensor1_azimuth_deg: alpha,
            },
            &eval,
            &CalibrateConfig::default(),
        )
        .unwrap();
        for i in 0..n {
            let fr = FieldRange::from_code(range[i]).unwrap();
            let b = b_123[i].map(|x| x as f64);
            let want_omb = f64s(&py["samples"][i]["b_omb"]);
            let want_dmpa = f64s(&py["samples"][i]["b_dmpa"]);
            let scale = norm(&want_omb);
            // f64: the calibration of one sample as `calibrate` does it.
            let cal = eval.at(fr, Tt2000(epoch[i])).unwrap();
            let omb = calibrate::calibrate_sample(&cal, b);
            // The simulator's forward model of the contract's B_OMB gives the reading back.
            let p = eval.row_params(fr, Tt2000(epoch[i])).unwrap();
            let fwd = p.forward([want_omb[0], want_omb[1], want_omb[2]]);
            for c in 0..3 {
                let d = (omb[c] - want_omb[c]).abs() / scale;
                worst_omb = worst_omb.max(d);
                assert!(
                    d <= 1e-12,
                    "set {k} sample {i} ({fr:?}): B_OMB[{c}] {} against the contract's {}",
                    omb[c],
                    want_omb[c]
                );
                let d = (fwd[c] - b[c]).abs() / norm(&b);
                worst_fwd = worst_fwd.max(d);
                assert!(
                    d <= 1e-12,
                    "set {k} sample {i}: forward model b_123[{c}] {} against the reading {}",
                    fwd[c],
                    b[c]
                );
            }
            // f32 outputs of `calibrate`: BCS (= OMB) and the despun DMPA.
            use calibrate::flag::{FILL, NO_CALIBRATION, NO_SPIN_PHASE};
            let missing = FILL | NO_CALIBRATION | NO_SPIN_PHASE;
            assert_eq!(
                f.flags[i] & missing,
                0,
                "sample {i} flags {:#x}",
                f.flags[i]
            );
            for c in 0..3 {
                for (what, got, want) in [
                    ("BCS", f.bcs[i][c], want_omb[c]),
                    ("DMPA", f.dmpa[i][c], want_dmpa[c]),
                ] {
                    let d = (got as f64 - want).abs() / scale;
                    worst_f32 = worst_f32.max(d);
                    assert!(
                        d <= 8e-8,
                        "set {k} sample {i} ({fr:?}): {what}[{c}] {got} against the contract's {want}"
                    );
                }
            }
            compared += 1;
        }
    }
    println!(
        "{compared} samples in {} parameter sets: |M - contract| <= {worst_m:.1e}; relative to |B|: \
         B_OMB (f64) {worst_omb:.1e}, forward model {worst_fwd:.1e}, BCS and DMPA (f32) {worst_f32:.1e}",
        sets.len()
    );
    assert_eq!(compared, sets.len() * n);
}

fn params(g: [f64; 3], dtheta: [f64; 2], dphi: [f64; 2], u3: [f64; 2], o: [f64; 3]) -> CalParams {
    CalParams {
        g,
        dtheta,
        dphi,
        u3,
        o,
    }
}

/// B_OMB of one reading with `p` in both ranges, through `TableEval` as calibration does.
fn omb(p: CalParams, b: [f64; 3]) -> [f64; 3] {
    let rows = [FieldRange::Low, FieldRange::High]
        .map(|range| CalRow {
            valid_from: Tt2000(0),
            range,
            params: p,
            sigma: None,
        })
        .to_vec();
    let eval = TableEval::new(&CalTable {
        header: vec![],
        rows,
    })
    .unwrap();
    let cal = eval.at(FieldRange::High, Tt2000(1)).unwrap();
    calibrate::calibrate_sample(&cal, b)
}

fn assert_close(got: [f64; 3], want: [f64; 3], what: &str) {
    for c in 0..3 {
        assert!(
            (got[c] - want[c]).abs() <= 1e-12 * (1.0 + want[c].abs()),
            "{what}: got {got:?}, by hand {want:?}"
        );
    }
}

/// Values computed by hand from the contract's formulas.
#[test]
fn sensor_model_hand_computed_values() {
    let b = [10.0, -20.0, 30.0];
    let z = [0.0; 2];
    // Identity: B_OMB = b.
    assert_close(omb(CalParams::IDENTITY, b), b, "identity");
    // Pure offset: B_OMB = b − O.
    let p = params([1.0; 3], z, z, z, [1.5, -2.0, 3.0]);
    assert_close(omb(p, b), [8.5, -18.0, 27.0], "pure offset");
    // Gains alone: B_OMB,i = b_i / G_i.
    let p = params([2.0, 0.5, 4.0], z, z, z, [0.0; 3]);
    assert_close(omb(p, b), [5.0, -40.0, 7.5], "gains");
    // dPhi1 = 90°, dPhi2 = −90°: sensor 1 along y, sensor 2 along x.
    let p = params([1.0; 3], z, [90.0, -90.0], z, [0.0; 3]);
    assert_close(omb(p, b), [-20.0, 10.0, 30.0], "axes 1 and 2 swapped");
    // dTheta1 = 30°: θ1 = 60°, row 1 = (√3/2, 0, 1/2); b = (1, 0, 2) is B = (0, 0, 2).
    let p = params([1.0; 3], [30.0, 0.0], z, z, [0.0; 3]);
    assert_close(omb(p, [1.0, 0.0, 2.0]), [0.0, 0.0, 2.0], "dTheta1");
    // dTheta2 = −30°: θ2 = 120°, row 2 = (0, √3/2, −1/2); b = (0, −1, 2) is B = (0, 0, 2).
    let p = params([1.0; 3], [0.0, -30.0], z, z, [0.0; 3]);
    assert_close(omb(p, [0.0, -1.0, 2.0]), [0.0, 0.0, 2.0], "dTheta2");
    // U3 = (0.6, 0): row 3 = (0.6, 0, 0.8); b = (1, 0, 0.6) is B = (1, 0, 0).
    let p = params([1.0; 3], z, z, [0.6, 0.0], [0.0; 3]);
    assert_close(omb(p, [1.0, 0.0, 0.6]), [1.0, 0.0, 0.0], "U3a");
    // U3 = (0, −0.8), G3 = 2: row 3 = (0, −1.6, 1.2); b = (0, 1, −0.4) is B = (0, 1, 1).
    let p = params([1.0, 1.0, 2.0], z, z, [0.0, -0.8], [0.0; 3]);
    assert_close(omb(p, [0.0, 1.0, -0.4]), [0.0, 1.0, 1.0], "U3b");

    // Despin: identity sensor, α = 0, a quarter spin after a sun pulse, B_OMB = x̂
    // is DMPA ŷ (ψ = 90°); with α = 90° at a pulse the same.
    let ns = 1_000_000_000i64;
    let t0 = Tt2000::from_date(chrono::NaiveDate::from_ymd_opt(2016, 7, 2).unwrap())
        .unwrap()
        .0;
    let sun: Vec<i64> = (0..8).map(|k| t0 + k * 20 * ns).collect();
    let eval = TableEval::new(&CalTable {
        header: vec![],
        rows: vec![CalRow {
            valid_from: Tt2000(0),
            range: FieldRange::Low,
            params: CalParams::IDENTITY,
            sigma: None,
        }],
    })
    .unwrap();
    let state_epoch: Vec<i64> = (-10..=10).map(|k| t0 + k * 60 * ns).collect();
    let spin_axis = vec![[0.0, 0.0, 1.0]; state_epoch.len()];
    let despun = |t: i64, alpha: f64, b: [f32; 3]| {
        let f = calibrate::calibrate(
            &CalibrateInput {
                epoch: &[t],
                b_123: &[b],
                range: &[0],
                sun_epoch: &sun,
                state_epoch: &state_epoch,
                spin_axis_gse: &spin_axis,
                sensor1_azimuth_deg: alpha,
            },
            &eval,
            &CalibrateConfig::default(),
        )
        .unwrap();
        assert_eq!(f.flags[0], 0);
        [f.dmpa[0][0], f.dmpa[0][1], f.dmpa[0][2]].map(|x| x as f64)
    };
    let quarter = t0 + 2 * 20 * ns + 5 * ns;
    assert_close3(
        despun(quarter, 0.0, [1.0, 0.0, 5.0]),
        [0.0, 1.0, 5.0],
        "ψ = φ = 90°",
    );
    assert_close3(
        despun(t0 + 2 * 20 * ns, 90.0, [1.0, 0.0, 5.0]),
        [0.0, 1.0, 5.0],
        "ψ = α = 90°",
    );
    // ψ = 30°: B_OMB = ŷ is DMPA (−sin ψ, cos ψ, 0).
    let twelfth = t0 + 3 * 20 * ns + 20 * ns / 12;
    assert_close3(
        despun(twelfth, 0.0, [0.0, 1.0, 0.0]),
        [-0.5, 3f64.sqrt() / 2.0, 0.0],
        "ψ = 30°",
    );
}

/// As `assert_close` at f32 precision (the frames are stored as f32).
fn assert_close3(got: [f64; 3], want: [f64; 3], what: &str) {
    for c in 0..3 {
        assert!(
            (got[c] - want[c]).abs() <= 1e-6,
            "{what}: got {got:?}, by hand {want:?}"
        );
    }
}
