//! Flags: fill samples, saturation per component, the range-change window, and the
//! coverage bits (calibration, spin phase, attitude). Samples are never dropped.

use fgmcal::calibrate::{calibrate, flag, CalibrateConfig, CalibrateInput, B123_FILL};
use fgmcal::sensor::CalParams;
use fgmcal::table::{CalRow, CalTable, TableEval};
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;

const S: i64 = 1_000_000_000;

struct Day {
    epoch: Vec<i64>,
    b_123: Vec<[f32; 3]>,
    range: Vec<u8>,
    sun: Vec<i64>,
    state_epoch: Vec<i64>,
    axis: Vec<[f64; 3]>,
}

impl Day {
    fn input(&self) -> CalibrateInput<'_> {
        CalibrateInput {
            epoch: &self.epoch,
            b_123: &self.b_123,
            range: &self.range,
            sun_epoch: &self.sun,
            state_epoch: &self.state_epoch,
            spin_axis_gse: &self.axis,
            sensor1_azimuth_deg: 10.0,
        }
    }
}

fn t0() -> i64 {
    Tt2000::parse_utc("2017-03-04T10:00:00Z").unwrap().0
}

/// 20 min at 8 S/s, low range; pulses and state cover [t0 − 60 s, t0 + 30 min].
fn day() -> Day {
    let start = t0();
    let n = 20 * 60 * 8;
    Day {
        epoch: (0..n).map(|i| start + i as i64 * S / 8).collect(),
        b_123: (0..n)
            .map(|i| [30.0 + (i % 7) as f32, -20.0, 10.0])
            .collect(),
        range: vec![0; n],
        sun: (-3..90).map(|k| start + k * 20 * S).collect(),
        state_epoch: (-2..60).map(|k| start + k * 30 * S).collect(),
        axis: vec![[0.05, -0.1, 0.99373]; 62],
    }
}

fn table(valid_from: i64) -> TableEval {
    let rows = [FieldRange::Low, FieldRange::High]
        .into_iter()
        .map(|range| CalRow {
            valid_from: Tt2000(valid_from),
            range,
            params: CalParams::IDENTITY,
            sigma: None,
        })
        .collect();
    TableEval::new(&CalTable {
        header: vec![],
        rows,
    })
    .unwrap()
}

fn all_nan(v: &[f32; 4]) -> bool {
    v.iter().all(|x| x.is_nan())
}

fn finite(v: &[f32; 4]) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[test]
fn fill_samples_are_flagged_nan_and_counted() {
    let mut d = day();
    let fills = [0usize, 17, 18, 5000, 9599];
    for &i in &fills {
        d.b_123[i][i % 3] = B123_FILL;
    }
    d.b_123[100][1] = f32::NAN;
    let fr = calibrate(&d.input(), &table(t0() - S), &CalibrateConfig::default()).unwrap();
    assert_eq!(fr.flags.len(), d.epoch.len());
    assert_eq!(fr.counts.fill, fills.len() + 1);
    assert_eq!(fr.counts.samples, d.epoch.len());
    assert_eq!(fr.counts.good, d.epoch.len() - fills.len() - 1);
    for i in 0..d.epoch.len() {
        let is_fill = fills.contains(&i) || i == 100;
        assert_eq!(fr.flags[i], if is_fill { flag::FILL } else { 0 }, "{i}");
        for v in [&fr.bcs[i], &fr.dmpa[i], &fr.gse[i], &fr.gsm[i]] {
            assert_eq!(all_nan(v), is_fill, "{i}");
            assert_eq!(finite(v), !is_fill, "{i}");
        }
    }
}

#[test]
fn saturation_bits_per_component() {
    let mut d = day();
    // Low range limit 650 nT × 0.99 = 643.5 nT (≥ flags); high range 10 395 nT.
    d.b_123[10] = [700.0, 0.0, 0.0];
    d.b_123[11] = [0.0, -650.0, 0.0];
    d.b_123[12] = [0.0, 0.0, 643.5];
    d.b_123[13] = [0.0, 0.0, 643.4];
    d.b_123[14] = [-800.0, 800.0, -800.0];
    // A high-range stretch far from the range changes' windows.
    for i in 4000..4400 {
        d.range[i] = 1;
    }
    d.b_123[4200] = [700.0, 10_395.0, -10_394.0];
    let fr = calibrate(&d.input(), &table(t0() - S), &CalibrateConfig::default()).unwrap();
    assert_eq!(fr.flags[10], flag::SAT_B1);
    assert_eq!(fr.flags[11], flag::SAT_B2);
    assert_eq!(fr.flags[12], flag::SAT_B3);
    assert_eq!(fr.flags[13], 0);
    assert_eq!(fr.flags[14], flag::SAT_B1 | flag::SAT_B2 | flag::SAT_B3);
    assert_eq!(fr.flags[4200], flag::SAT_B2);
    assert_eq!(fr.counts.saturated, [2, 3, 2]);
    // Saturated samples keep their values; flags tell the reader.
    assert!(finite(&fr.gsm[14]));
    // A configurable fraction.
    let cfg = CalibrateConfig {
        saturation_fraction: 1.0,
        ..Default::default()
    };
    let fr = calibrate(&d.input(), &table(t0() - S), &cfg).unwrap();
    assert_eq!(fr.flags[12], 0);
    assert_eq!(fr.flags[11], flag::SAT_B2);
}

#[test]
fn range_change_window_is_exact() {
    let mut d = day();
    // Low → high at sample 3000, high → low at 3100 (windows overlap), and a
    // change across a 10-minute data gap.
    for i in 3000..3100 {
        d.range[i] = 1;
    }
    let gap_at = 7000;
    for i in gap_at..d.epoch.len() {
        d.epoch[i] += 600 * S;
        d.range[i] = 1;
    }
    d.state_epoch = (-2..80).map(|k| t0() + k * 30 * S).collect();
    d.axis = vec![[0.0, 0.0, 1.0]; d.state_epoch.len()];
    d.sun = (-3..120).map(|k| t0() + k * 20 * S).collect();
    for w_s in [2.0, 0.5, 0.0] {
        let cfg = CalibrateConfig {
            range_change_window_s: w_s,
            ..Default::default()
        };
        let fr = calibrate(&d.input(), &table(t0() - S), &cfg).unwrap();
        let w = (w_s * 1e9) as i64;
        let changes = [3000usize, 3100, gap_at];
        for (i, &t) in d.epoch.iter().enumerate() {
            let inside = changes
                .iter()
                .any(|&c| t >= d.epoch[c - 1] - w && t <= d.epoch[c] + w);
            assert_eq!(
                fr.flags[i] & flag::RANGE_CHANGE != 0,
                inside,
                "w={w_s} i={i}"
            );
            assert_eq!(fr.flags[i] & !flag::RANGE_CHANGE, 0);
        }
        // 8 S/s: w = 2 s → 16 samples each side beyond the two at the change.
        if w_s == 2.0 {
            assert_eq!(fr.counts.range_change, 3 * 34);
            assert!(fr.flags[3000 - 1 - 16] & flag::RANGE_CHANGE != 0);
            assert!(fr.flags[3000 - 1 - 17] & flag::RANGE_CHANGE == 0);
        }
        if w_s == 0.0 {
            assert_eq!(fr.counts.range_change, 6);
        }
    }
}

#[test]
fn coverage_flags() {
    let mut d = day();
    let n = d.epoch.len();
    // Table starts 5 min in: the first 2400 samples have no calibration.
    let eval = table(t0() + 300 * S);
    // Sun pulses: one missing at 400–440 s, and none after 15 min.
    d.sun
        .retain(|&p| p != t0() + 420 * S && p <= t0() + 900 * S);
    // State: ends at 18 min.
    let keep = d
        .state_epoch
        .iter()
        .filter(|&&t| t <= t0() + 1080 * S)
        .count();
    d.state_epoch.truncate(keep);
    d.axis.truncate(keep);
    let fr = calibrate(&d.input(), &eval, &CalibrateConfig::default()).unwrap();
    assert_eq!(fr.flags.len(), n);
    for (i, &t) in d.epoch.iter().enumerate() {
        let s = (t - t0()) as f64 * 1e-9;
        let mut want = 0;
        if s < 300.0 {
            want = flag::NO_CALIBRATION;
        } else {
            if (400.0..440.0).contains(&s) || s >= 900.0 {
                want |= flag::NO_SPIN_PHASE;
            }
            if s > 1080.0 {
                want |= flag::NO_ATTITUDE;
            }
        }
        assert_eq!(fr.flags[i], want, "t = {s} s");
        assert_eq!(all_nan(&fr.bcs[i]), want & flag::NO_CALIBRATION != 0);
        assert_eq!(
            all_nan(&fr.dmpa[i]),
            want & (flag::NO_CALIBRATION | flag::NO_SPIN_PHASE) != 0
        );
        assert_eq!(finite(&fr.gse[i]), want == 0);
        assert_eq!(finite(&fr.gsm[i]), want == 0);
    }
    assert_eq!(fr.counts.no_calibration, 2400);
    assert_eq!(fr.counts.no_spin_phase, 40 * 8 + 300 * 8);
    assert_eq!(fr.counts.no_attitude, (1200 - 1080 - 1) * 8 + 7);
}
