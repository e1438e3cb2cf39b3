//! The in-flight spin-harmonic calibration of one orbit (docs/spin-harmonics.md §6).
//! The harmonics of its intervals, measured with the prior, give per range the
//! values in force over the orbit. The prior's rows with those values are the
//! calibration that the orbit's offsets are estimated with, and the final table's
//! rows of the orbit carry them.

use crate::offsets::IntervalRow;
use crate::spincal::{estimate_range, RangeEstimate, SpinCalConfig};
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
            let base = prior
                .row_at(range, mid)
                .or_else(|| prior.rows_of(range).next())?
                .params;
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
/// the prior's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitSpan {
    pub start: i64,
    pub end: i64,
    pub low: Option<crate::spincal::Observed>,
    /// The 1σ of the estimate's four values (NaN: none).
    pub sigma: [f64; 4],
}
