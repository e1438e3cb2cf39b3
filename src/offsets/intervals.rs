//! Cutting a stretch of samples into intervals of whole spins.

use super::{check_increasing, median, OffsetError, RejectReason};
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Configuration of [`make_intervals`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntervalConfig {
    /// Target interval duration, s (default 900). Intervals are made of whole spins
    /// and end within half a spin of this.
    pub target_duration_s: f64,
    /// Intervals shorter than this fraction of the target are rejected `TooShort`
    /// (default 0.5; only the last interval of a stretch can be short).
    pub min_duration_fraction: f64,
    /// Minimum number of whole spins (default 3).
    pub min_spins: usize,
    /// A gap is a sample spacing (or edge distance) above this multiple of the
    /// cadence (default 1.5).
    pub gap_tolerance: f64,
    /// Sample cadence, s; `None` = each interval's own (90th percentile of its
    /// sample spacings, so that a mix of 8 and 16 S/s is not a gap; default).
    pub cadence_s: Option<f64>,
    /// Maximum fraction of invalid samples (flag false or non-finite time)
    /// (default 0.01).
    pub max_invalid_fraction: f64,
    /// Required instrument range, if any (default `None`: any single range).
    pub required_range: Option<u8>,
    /// Spins shorter than this are off nominal, s (default 15).
    pub spin_period_min_s: f64,
    /// Spins longer than this are off nominal, s (default 25).
    pub spin_period_max_s: f64,
    /// Spins differing from the interval median by more than this are off nominal,
    /// s (default 0.1).
    pub spin_period_tolerance_s: f64,
}

impl Default for IntervalConfig {
    fn default() -> Self {
        IntervalConfig {
            target_duration_s: 900.0,
            min_duration_fraction: 0.5,
            min_spins: 3,
            gap_tolerance: 1.5,
            cadence_s: None,
            max_invalid_fraction: 0.01,
            required_range: None,
            spin_period_min_s: 15.0,
            spin_period_max_s: 25.0,
            spin_period_tolerance_s: 0.1,
        }
    }
}

impl IntervalConfig {
    fn validate(&self) -> Result<(), OffsetError> {
        let bad = |m: &str| Err(OffsetError::Config(m.to_string()));
        if !(self.target_duration_s > 0.0) {
            return bad("target_duration_s must be > 0");
        }
        if !(0.0..=1.0).contains(&self.min_duration_fraction) {
            return bad("min_duration_fraction must be in [0, 1]");
        }
        if !(self.gap_tolerance > 1.0) {
            return bad("gap_tolerance must be > 1");
        }
        if let Some(c) = self.cadence_s {
            if !(c > 0.0) {
                return bad("cadence_s must be > 0");
            }
        }
        if !(0.0..1.0).contains(&self.max_invalid_fraction) {
            return bad("max_invalid_fraction must be in [0, 1)");
        }
        if !(self.spin_period_min_s > 0.0 && self.spin_period_max_s > self.spin_period_min_s) {
            return bad("need 0 < spin_period_min_s < spin_period_max_s");
        }
        if !(self.spin_period_tolerance_s >= 0.0) {
            return bad("spin_period_tolerance_s must be ≥ 0");
        }
        Ok(())
    }
}

/// One interval of whole spins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Indices of the samples with `start ≤ t < end`.
    pub samples: Range<usize>,
    /// Sun-pulse times delimiting the spins (`n_spins + 1` values).
    pub spin_boundaries: Vec<f64>,
    /// First spin boundary, s.
    pub start_s: f64,
    /// Last spin boundary, s.
    pub end_s: f64,
    /// `(start + end) / 2`, s.
    pub centre_s: f64,
    /// `None` if usable; otherwise the first failed check, in the order range,
    /// gaps, invalid samples, spin period, length.
    pub reason: Option<RejectReason>,
}

impl Interval {
    /// Number of whole spins.
    pub fn n_spins(&self) -> usize {
        self.spin_boundaries.len().saturating_sub(1)
    }
}

/// Split a stretch of samples into intervals of about `cfg.target_duration_s` made
/// of whole spins, recording a rejection reason where needed.
///
/// * `times`: sample times, s (finite, strictly increasing).
/// * `valid`: per-sample validity (false for fill / flagged samples).
/// * `range`: per-sample instrument range code.
/// * `sun_pulses`: sun-pulse times, s (finite, strictly increasing).
///
/// Spins are the intervals between consecutive sun pulses that lie inside the
/// sample stretch. Intervals are grown greedily from the first spin; an interval
/// ends when adding the next spin would exceed the target by more than half the
/// median spin period. A missing sun pulse shows as a double-length spin and
/// rejects the interval containing it (`SpinPeriodOffNominal`).
pub fn make_intervals(
    times: &[f64],
    valid: &[bool],
    range: &[u8],
    sun_pulses: &[f64],
    cfg: &IntervalConfig,
) -> Result<Vec<Interval>, OffsetError> {
    cfg.validate()?;
    for (what, len) in [("valid", valid.len()), ("range", range.len())] {
        if len != times.len() {
            return Err(OffsetError::LengthMismatch {
                what,
                got: len,
                expected: times.len(),
            });
        }
    }
    check_increasing("times", times)?;
    check_increasing("sun_pulses", sun_pulses)?;
    if times.len() < 2 || sun_pulses.len() < 2 {
        return Ok(Vec::new());
    }
    let cadence = match cfg.cadence_s {
        Some(c) => c,
        None => {
            let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
            median(&mut d)
        }
    };
    let t_first = times[0];
    let t_last = times[times.len() - 1];
    // sun pulses inside the stretch (the last sample covers up to t_last + cadence)
    let p: Vec<f64> = sun_pulses
        .iter()
        .copied()
        .filter(|&s| s >= t_first - 0.5 * cadence && s <= t_last + cadence)
        .collect();
    if p.len() < 2 {
        return Ok(Vec::new());
    }
    let periods: Vec<f64> = p.windows(2).map(|w| w[1] - w[0]).collect();
    let mut nominal: Vec<f64> = periods
        .iter()
        .copied()
        .filter(|&x| x >= cfg.spin_period_min_s && x <= cfg.spin_period_max_s)
        .collect();
    let med_all = if nominal.is_empty() {
        let mut all = periods.clone();
        median(&mut all)
    } else {
        median(&mut nominal)
    };
    let limit = cfg.target_duration_s + 0.5 * med_all;

    let mut out = Vec::new();
    let mut j0 = 0usize; // first spin of the current interval
    let n_sp = periods.len();
    while j0 < n_sp {
        let start = p[j0];
        let mut j1 = j0 + 1; // exclusive end spin
        while j1 < n_sp && p[j1 + 1] - start <= limit {
            j1 += 1;
        }
        let bounds = p[j0..=j1].to_vec();
        out.push(check_interval(times, valid, range, bounds, cadence, cfg));
        j0 = j1;
    }
    Ok(out)
}

fn check_interval(
    times: &[f64],
    valid: &[bool],
    range: &[u8],
    bounds: Vec<f64>,
    cadence: f64,
    cfg: &IntervalConfig,
) -> Interval {
    let start = bounds[0];
    let end = bounds[bounds.len() - 1];
    let i0 = times.partition_point(|&t| t < start);
    let i1 = times.partition_point(|&t| t < end);
    let ts = &times[i0..i1];
    let n_spins = bounds.len() - 1;
    let reason = (|| {
        // range
        if let Some(&r0) = range[i0..i1].first() {
            if range[i0..i1].iter().any(|&r| r != r0) {
                return Some(RejectReason::RangeChange);
            }
            if let Some(req) = cfg.required_range {
                if r0 != req {
                    return Some(RejectReason::WrongRange { range: r0 });
                }
            }
        }
        // gaps, including the interval edges
        let max_gap = if ts.is_empty() {
            end - start
        } else {
            ts.windows(2)
                .map(|w| w[1] - w[0])
                .fold(0.0_f64, f64::max)
                .max(ts[0] - start)
                .max(end - ts[ts.len() - 1])
        };
        // The cadence is the interval's own: survey rates change between 8 and
        // 16 S/s, so the whole stretch's median would call every slow spacing a
        // gap. The 90th percentile of the spacings is the slower rate where the
        // interval holds both.
        let local = match cfg.cadence_s {
            Some(c) => c,
            None if ts.len() >= 2 => {
                let mut d: Vec<f64> = ts.windows(2).map(|w| w[1] - w[0]).collect();
                d.sort_by(|a, b| a.total_cmp(b));
                d[(d.len() - 1) * 9 / 10]
            }
            None => cadence,
        };
        if max_gap > cfg.gap_tolerance * local {
            return Some(RejectReason::DataGap { max_gap_s: max_gap });
        }
        // invalid samples
        let n_bad = (i0..i1)
            .filter(|&i| !valid[i] || !times[i].is_finite())
            .count();
        let fraction = n_bad as f64 / ts.len() as f64;
        if fraction > cfg.max_invalid_fraction {
            return Some(RejectReason::TooManyInvalid { fraction });
        }
        // spin periods
        let periods: Vec<f64> = bounds.windows(2).map(|w| w[1] - w[0]).collect();
        let mut sorted = periods.clone();
        let med = median(&mut sorted);
        let worst = periods
            .iter()
            .copied()
            .max_by(|a, b| (a - med).abs().total_cmp(&(b - med).abs()))
            .unwrap_or(med);
        let outside = periods
            .iter()
            .copied()
            .find(|&x| x < cfg.spin_period_min_s || x > cfg.spin_period_max_s);
        if let Some(x) = outside {
            return Some(RejectReason::SpinPeriodOffNominal {
                period_s: x,
                median_s: med,
            });
        }
        if (worst - med).abs() > cfg.spin_period_tolerance_s {
            return Some(RejectReason::SpinPeriodOffNominal {
                period_s: worst,
                median_s: med,
            });
        }
        // length
        if n_spins < cfg.min_spins {
            return Some(RejectReason::TooFewSpins { spins: n_spins });
        }
        if end - start < cfg.min_duration_fraction * cfg.target_duration_s {
            return Some(RejectReason::TooShort {
                duration_s: end - start,
            });
        }
        None
    })();
    Interval {
        samples: i0..i1,
        spin_boundaries: bounds,
        start_s: start,
        end_s: end,
        centre_s: 0.5 * (start + end),
        reason,
    }
}
