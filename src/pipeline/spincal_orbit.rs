//! The in-flight spin-harmonic calibration of one orbit (docs/spin-harmonics.md §6).
//! The harmonics of its intervals, measured with the prior, give per range the
//! values in force over the orbit. The prior's rows with those values are the
//! calibration that the orbit's offsets are estimated with, and the final table's
//! rows of the orbit carry them.

use crate::offsets::IntervalRow;
use crate::spincal::{
    estimate_range, estimate_range_in_t, InT, Observed, RangeEstimate, SpinCalConfig,
};
use crate::table::CalTable;
use crate::time::Tt2000;
use crate::types::FieldRange;

/// One orbit's estimates, low and high range.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OrbitInFlight {
    pub ranges: [Option<RangeEstimate>; 2],
}

impl OrbitInFlight {
    /// The estimate of each range from `rows`' harmonics, against the prior row in
    /// force at `mid` (the first row where none is).
    pub fn from_rows(
        rows: &[IntervalRow],
        prior: &CalTable,
        mid: Tt2000,
        cfg: &SpinCalConfig,
    ) -> OrbitInFlight {
        let one = |range: FieldRange| {
            let base = prior.row_at_or_first(range, mid)?.params;
            let hs: Vec<_> = rows
                .iter()
                .filter(|r| r.range == range.code())
                .filter_map(|r| r.harmonics)
                .collect();
            estimate_range(&base, &hs, cfg)
        };
        OrbitInFlight {
            ranges: [one(FieldRange::Low), one(FieldRange::High)],
        }
    }

    /// Whether any value of any range replaces the prior's.
    pub fn changes_anything(&self) -> bool {
        self.ranges
            .iter()
            .flatten()
            .any(|e| e.applied.iter().any(|&a| a))
    }

    /// `p` (a row of `range`) with the values in force; `p` itself where the range
    /// has no estimate.
    pub fn apply(
        &self,
        range: FieldRange,
        p: &crate::sensor::CalParams,
    ) -> crate::sensor::CalParams {
        match &self.ranges[range.code() as usize] {
            Some(e) if e.applied.iter().any(|&a| a) => e.used.apply(p),
            _ => *p,
        }
    }

    /// The values in force of `range` where any replaces the prior's.
    pub fn used(&self, range: FieldRange) -> Option<crate::spincal::Observed> {
        self.ranges[range.code() as usize]
            .as_ref()
            .filter(|e| e.applied.iter().any(|&a| a))
            .map(|e| e.used)
    }

    /// The prior with the values in force on every row; None where nothing changes.
    pub fn calibration(&self, prior: &CalTable) -> Option<CalTable> {
        if !self.changes_anything() {
            return None;
        }
        let mut t = prior.clone();
        for row in &mut t.rows {
            row.params = self.apply(row.range, &row.params);
        }
        Some(t)
    }
}

/// One orbit's span and its in-flight values of the low range, where any replaces
/// the prior's: at `t_ref` °C, and along T_S with `slope`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitSpan {
    pub start: i64,
    pub end: i64,
    pub low: Option<Observed>,
    /// The 1σ of the estimate's four values (NaN: none).
    pub sigma: [f64; 4],
    /// °C: the temperature `low` holds at (NaN: at every temperature).
    pub t_ref: f64,
    /// d(value)/dT_S per °C of the four values (0: constant).
    pub slope: [f64; 4],
    /// The 1σ of the four slopes as estimated, used or not (NaN: none).
    pub slope_sigma: [f64; 4],
    /// The prior's four values the estimate started from (NaN: none).
    pub prior: [f64; 4],
}

impl OrbitSpan {
    /// The four values in force at sensor temperature `temp` °C (at `t_ref` where
    /// `temp` is not finite); None where the prior's hold.
    pub fn values_at(&self, temp: f64) -> Option<[f64; 4]> {
        let mut v = self.low?.values();
        if temp.is_finite() && self.t_ref.is_finite() {
            for (x, s) in v.iter_mut().zip(self.slope) {
                *x += s * (temp - self.t_ref);
            }
        }
        Some(v)
    }

    /// The orbit [start, end)'s low-range values from the harmonics of `rows` (the
    /// orbit and its neighbours, `spincal.window_orbits`), as a line in each
    /// interval's T_S whose slope comes from `slope_rows` (`spincal.slope_window_orbits`),
    /// against the prior row in force at the orbit's middle.
    pub fn of_rows(
        rows: &[IntervalRow],
        slope_rows: &[IntervalRow],
        prior: &CalTable,
        (start, end): (i64, i64),
        cfg: &SpinCalConfig,
    ) -> OrbitSpan {
        let mid = Tt2000(start / 2 + end / 2);
        let low = FieldRange::Low;
        let est = prior.row_at_or_first(low, mid).and_then(|base| {
            let of = |rows: &[IntervalRow]| -> (Vec<_>, Vec<f64>) {
                rows.iter()
                    .filter(|r| r.range == low.code())
                    .filter_map(|r| r.harmonics.map(|h| (h, r.temp_sensor)))
                    .unzip()
            };
            let ((hs, ts), (hl, tl)) = (of(rows), of(slope_rows));
            let (short, long) = (
                InT {
                    harmonics: &hs,
                    temps: &ts,
                },
                InT {
                    harmonics: &hl,
                    temps: &tl,
                },
            );
            estimate_range_in_t(&base.params, short, long, cfg)
        });
        let applied = est.filter(|e| e.applied.iter().any(|&a| a));
        OrbitSpan {
            start,
            end,
            low: applied.map(|e| e.used),
            sigma: est.map_or([f64::NAN; 4], |e| e.sigma),
            t_ref: applied.map_or(f64::NAN, |e| e.t_ref),
            slope: applied.map_or([0.0; 4], |e| e.used_slope()),
            slope_sigma: est.map_or([f64::NAN; 4], |e| e.slope_sigma),
            prior: est.map_or([f64::NAN; 4], |e| e.base.values()),
        }
    }
}
