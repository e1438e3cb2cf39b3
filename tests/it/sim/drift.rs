//! Hard realism `param_drift`: the truth's sensor parameters move with the sensor
//! temperature by the drawn coefficients and slowly with time, the raw b_123 follow
//! them sample for sample, and without the item they are constant.

use crate::support;

use fgmcal::l1::{read_day, L1Day, B123_FILL};
use fgmcal::sensor::CalParams;
use fgmcal::sim::drift::{self, DriftTerm, RangeDrift};
use fgmcal::sim::instrument::{noise_sigma, LSB_HIGH, LSB_LOW, WEEK_S};
use fgmcal::sim::{read_events, read_truth_day, truth, Phase, Realism, TruthDay, TruthEvents};
use fgmcal::types::{Instrument, Spacecraft};
use std::sync::OnceLock;
use support::sim::*;

struct Archive {
    ev: TruthEvents,
    days: Vec<(L1Day, TruthDay)>,
}

fn load(root: &std::path::Path, s: &fgmcal::sim::SimSummary) -> Archive {
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let troot = root.join("truth");
    let ev = read_events(&truth::events_path(&troot, sc, inst)).unwrap();
    let days = nc_files(s)
        .iter()
        .map(|p| {
            let d = read_day(p).unwrap_or_else(|e| panic!("{e}")).day;
            let t = read_truth_day(&truth::truth_path(&troot, sc, inst, d.date)).unwrap();
            (d, t)
        })
        .collect();
    Archive { ev, days }
}

/// 1x, 2 days from 2016-07-01, mms1 AFG, 1/2 S/s, seed 11, every hard item but the
/// pulse jitter (the forward check takes the spin phase from the L1 pulses, and the
/// truth does not carry the unjittered ones). Simulated once per test binary.
fn drifted() -> &'static Archive {
    static A: OnceLock<Archive> = OnceLock::new();
    A.get_or_init(|| {
        let root = support::tmpdir("param-drift");
        let mut c = cfg(&root, Phase::P1x, "2016-07-01", 2, &[1], &[Instrument::Afg]);
        c.seed = 11;
        c.realism = Realism {
            pulse_jitter: false,
            ..Realism::HARD
        };
        let s = run(&c);
        load(&root, &s)
    })
}

/// The six drifting combinations of a row relative to the reference `b`: ln(G1/G2),
/// dPhi1 − dPhi2, dTheta1, dTheta2, U3a, U3b.
fn combos(c: &[f64; 9], b: &[f64; 9]) -> [f64; 6] {
    [
        (c[0] / c[1]).ln() - (b[0] / b[1]).ln(),
        (c[5] - c[6]) - (b[5] - b[6]),
        c[3] - b[3],
        c[4] - b[4],
        c[7] - b[7],
        c[8] - b[8],
    ]
}

fn terms(r: &RangeDrift) -> [DriftTerm; 6] {
    [
        r.gain_ratio,
        r.orthogonality_deg,
        r.dtheta_deg[0],
        r.dtheta_deg[1],
        r.u3[0],
        r.u3[1],
    ]
}

/// Least squares of y on the columns of x (normal equations, Gauss–Jordan).
fn lstsq<const N: usize>(x: &[[f64; N]], y: &[f64]) -> [f64; N] {
    let mut a = [[0.0; N]; N];
    let mut r = [0.0; N];
    for (xi, yi) in x.iter().zip(y) {
        for ((row, ri), xa) in a.iter_mut().zip(r.iter_mut()).zip(xi) {
            *ri += xa * yi;
            for (v, xb) in row.iter_mut().zip(xi) {
                *v += xa * xb;
            }
        }
    }
    for c in 0..N {
        let p = (c..N)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        r.swap(c, p);
        let (pivot, rc) = (a[c], r[c]);
        for (i, (row, ri)) in a.iter_mut().zip(r.iter_mut()).enumerate() {
            if i != c {
                let f = row[c] / pivot[c];
                for (v, pv) in row.iter_mut().zip(pivot) {
                    *v -= f * pv;
                }
                *ri -= f * rc;
            }
        }
    }
    std::array::from_fn(|i| r[i] / a[i][i])
}

#[test]
fn truth_params_follow_the_drawn_temperature_coefficients() {
    let a = drifted();
    let m = &a.ev.instrument_model;
    let d = m.param_drift.expect("param_drift draws a drift");
    assert!(a.ev.parameters.realism.param_drift);
    assert_eq!(d.t_ref_degc, m.thermal_sensor.t_sun);
    for (high, base, rd) in [(false, m.cal_low, d.low), (true, m.cal_high, d.high)] {
        let b = drift::nine(&base);
        // Rows: (T − T_ref, weeks since the reference) and the six combinations.
        let (mut x, mut y) = (Vec::new(), vec![Vec::new(); 6]);
        let (mut tmin, mut tmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, t) in &a.days {
            assert_eq!(t.cal_low.len(), t.hk_epoch.len());
            let rows = if high { &t.cal_high } else { &t.cal_low };
            for (k, c) in rows.iter().enumerate() {
                // The unobservable ones stay: √(G1·G2), dPhi1 + dPhi2, G3.
                assert!(((c[0] * c[1]).sqrt() / (b[0] * b[1]).sqrt() - 1.0).abs() < 1e-13);
                assert!((c[5] + c[6] - b[5] - b[6]).abs() < 1e-13);
                assert_eq!(c[2], b[2]);
                let dt = t.temp_sensor_true[k] - d.t_ref_degc;
                let w = (t.hk_epoch[k] - d.reference_tt2000) as f64 * 1e-9 / WEEK_S;
                (tmin, tmax) = (tmin.min(dt), tmax.max(dt));
                x.push([dt, 1.0, w, w * w, w * w * w]);
                for (yi, v) in y.iter_mut().zip(combos(c, &b)) {
                    yi.push(v);
                }
            }
        }
        // The eclipses cool the sensor by tens of °C: a wide lever arm.
        assert!(
            tmax - tmin > 15.0,
            "sensor T − T_ref in [{tmin:.1}, {tmax:.1}] °C"
        );
        let names = [
            "ln(G1/G2)",
            "dPhi1-dPhi2",
            "dTheta1",
            "dTheta2",
            "U3a",
            "U3b",
        ];
        for ((term, yi), name) in terms(&rd).iter().zip(&y).zip(names) {
            // Fit k·ΔT + a cubic in time (the secular sinusoid over 2 days), knowing
            // neither k nor the sinusoid.
            let f = lstsq(&x, yi);
            // Measured: |rel| ≤ 1.9e-6 on this archive.
            let rel = f[0] / term.per_degc - 1.0;
            assert!(
                rel.abs() < 2e-5,
                "{name} high {high}: fitted {:.6e}/°C, drawn {:.6e}/°C",
                f[0],
                term.per_degc
            );
            // The secular slope at the reference, per week (measured: within 1.8e-4
            // of the amplitude).
            let slope = term.secular_amp * 2.0 * std::f64::consts::PI / term.period_weeks
                * term.phase_rad.cos();
            assert!(
                (f[2] - slope).abs() < 2e-3 * term.secular_amp.abs(),
                "{name} high {high}: secular slope {:.4e}/week, drawn {slope:.4e}",
                f[2]
            );
            let resid = x
                .iter()
                .zip(yi)
                .map(|(r, v)| (v - (0..5).map(|i| f[i] * r[i]).sum::<f64>()).abs())
                .fold(0.0, f64::max);
            // Linear in T: measured misfit ≤ 5.4e-5 of k·1 °C.
            assert!(
                resid < 5e-4 * term.per_degc.abs(),
                "{name} high {high}: misfit {resid:.2e}"
            );
        }
        // The drawn sizes per 10 °C: ratio 0.5–1.5·10⁻⁴, angles 0.0025–0.0075°, U3 the
        // sine of those.
        let size = |t: &DriftTerm, nominal: f64| (10.0 * t.per_degc / nominal).abs();
        assert!((0.5..1.5).contains(&size(&rd.gain_ratio, 1e-4)));
        for t in [rd.orthogonality_deg, rd.dtheta_deg[0], rd.dtheta_deg[1]] {
            assert!((0.5..1.5).contains(&size(&t, 0.005)));
        }
        for t in rd.u3 {
            assert!((0.5..1.5).contains(&size(&t, 0.005f64.to_radians().sin())));
        }
    }
}

/// The truth's parameters of a range linearly interpolated to `t` (hk cadence), with
/// the offsets `o`.
fn cal_at(t: &TruthDay, high: bool, tk: i64, o: [f64; 3]) -> CalParams {
    let j = t.hk_epoch.partition_point(|&h| h <= tk).max(1) - 1;
    let (a, b) = (t.cal(high, j, o).unwrap(), t.cal(high, j + 1, o).unwrap());
    let f = (tk - t.hk_epoch[j]) as f64 / (t.hk_epoch[j + 1] - t.hk_epoch[j]) as f64;
    let l = |x: f64, y: f64| x + f * (y - x);
    CalParams {
        g: std::array::from_fn(|i| l(a.g[i], b.g[i])),
        dtheta: std::array::from_fn(|i| l(a.dtheta[i], b.dtheta[i])),
        dphi: std::array::from_fn(|i| l(a.dphi[i], b.dphi[i])),
        u3: std::array::from_fn(|i| l(a.u3[i], b.u3[i])),
        o,
    }
}

#[test]
fn raw_b123_follow_the_drifting_params() {
    let a = drifted();
    let m = &a.ev.instrument_model;
    // [range][truth params, reference params]: (sum of squares, max |d|, n).
    let mut acc = [[(0.0f64, 0.0f64, 0usize); 2]; 2];
    let mut allowed = [0.0f64; 2];
    for (day, t) in &a.days {
        let alpha = day.sensor1_azimuth_deg.to_radians();
        for k in 0..day.epoch.len() {
            if day.b_123[k][0] == B123_FILL {
                continue;
            }
            let tk = day.epoch[k];
            let (s, c) = (spin_phase(&day.sun_epoch, tk) + alpha).sin_cos();
            let b = t.b_dmpa[k].map(|x| x as f64);
            let omb = [c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2]];
            let high = day.range[k] == 1;
            let o = t.offsets[k].map(|x| x as f64);
            let fast = k + 1 < day.epoch.len() && day.epoch[k + 1] - tk < 700_000_000
                || k > 0 && tk - day.epoch[k - 1] < 700_000_000;
            let fs = if fast { 2.0 } else { 1.0 };
            let lsb = if high { LSB_HIGH } else { LSB_LOW };
            let sigma = noise_sigma(day.instrument, fs);
            // Quantisation within ±LSB/2 and the noise within 6σ.
            allowed[high as usize] = allowed[high as usize].max(0.5 * lsb + 6.0 * sigma);
            let reference = m.params(high, o);
            for (which, p) in [cal_at(t, high, tk, o), reference].iter().enumerate() {
                let model = p.forward(omb);
                let e = &mut acc[high as usize][which];
                for (raw, mi) in day.b_123[k].iter().zip(model) {
                    let d = *raw as f64 - mi;
                    let z = d / (sigma * sigma + lsb * lsb / 12.0).sqrt();
                    e.0 += z * z;
                    e.1 = e.1.max(d.abs());
                    e.2 += 1;
                }
            }
        }
    }
    for rg in [0usize, 1] {
        let [(ss, worst, n), (ss0, worst0, _)] = acc[rg];
        assert!(n > 3000, "range {rg}: {n} values");
        // rms of the residual in units of the documented noise ⊕ quantisation,
        // with the truth's params and with the constant reference ones. Measured:
        // 0.999 in both ranges; the reference ones 1.23 (low), 10.2 (high).
        let (z, z0) = ((ss / n as f64).sqrt(), (ss0 / n as f64).sqrt());
        eprintln!(
            "range {rg}: {n} values, residual {z:.3} of noise (max {worst:.4} nT, allowed \
             {:.4}); with the reference params {z0:.2} (max {worst0:.4} nT)",
            allowed[rg]
        );
        assert!(
            (z - 1.0).abs() < 0.03,
            "range {rg}: residual rms {z:.3} of noise"
        );
        assert!(worst < allowed[rg], "range {rg}: max |d| {worst} nT");
        // The drift is visible: the reference parameters miss the raw data.
        assert!(
            z0 > [1.1, 5.0][rg],
            "range {rg}: reference misfit {z0:.3} of noise"
        );
    }
}

#[test]
fn without_param_drift_the_params_are_constant() {
    let root = support::tmpdir("no-param-drift");
    let mut c = cfg(&root, Phase::P1x, "2016-07-01", 1, &[1], &[Instrument::Afg]);
    c.realism = Realism {
        param_drift: false,
        ..Realism::HARD
    };
    let a = load(&root, &run(&c));
    let m = &a.ev.instrument_model;
    assert!(m.param_drift.is_none() && !a.ev.parameters.realism.param_drift);
    let (low, high) = (drift::nine(&m.cal_low), drift::nine(&m.cal_high));
    let (_, t) = &a.days[0];
    assert!(t.hk_epoch.len() > 8000);
    assert_eq!(t.cal_low.len(), t.hk_epoch.len());
    assert!(t.cal_low.iter().all(|c| *c == low));
    assert!(t.cal_high.iter().all(|c| *c == high));
}
