//! Calibration tables: rows of the 12 parameters per range, valid from a time on.
//! The CSV form is in `io::calcsv`; lookup and compression live here.

pub mod compress;
pub mod coverage;
pub mod refine;
pub mod sigma;

use crate::sensor::CalParams;
use crate::time::Tt2000;
use crate::types::FieldRange;

/// One table row: the parameters of one range from `valid_from` until the next row
/// of the same range.
#[derive(Clone, Debug, PartialEq)]
pub struct CalRow {
    pub valid_from: Tt2000,
    pub range: FieldRange,
    pub params: CalParams,
    /// 1σ of O1, O2 at the row, nT (a final table's `O1_sigma`, `O2_sigma`; None in the
    /// prior and the preliminary table).
    pub sigma: Option<[f64; 2]>,
}

impl CalRow {
    /// A row without σ columns.
    pub fn new(valid_from: Tt2000, range: FieldRange, params: CalParams) -> CalRow {
        CalRow {
            valid_from,
            range,
            params,
            sigma: None,
        }
    }
}

/// A calibration table: `key: value` header lines and rows (sorted per range).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct CalTable {
    pub header: Vec<(String, String)>,
    pub rows: Vec<CalRow>,
}

impl CalTable {
    pub fn header_value(&self, key: &str) -> Option<&str> {
        self.header
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// The rows of one range, in time order.
    pub fn rows_of(&self, range: FieldRange) -> impl Iterator<Item = &CalRow> {
        self.rows.iter().filter(move |r| r.range == range)
    }

    /// The rows of `range` that decide [start, end) under step semantics, as a block
    /// holds them: the row in force at `start`, moved to `start`, then the rows
    /// starting inside.
    pub fn block_rows(&self, range: FieldRange, start: Tt2000, end: Tt2000) -> Vec<CalRow> {
        let all: Vec<&CalRow> = self.rows_of(range).collect();
        let first = all.partition_point(|r| r.valid_from <= start);
        let mut out = Vec::new();
        if first > 0 {
            let mut r = all[first - 1].clone();
            r.valid_from = start;
            out.push(r);
        }
        out.extend(
            all[first..]
                .iter()
                .take_while(|r| r.valid_from < end)
                .map(|r| (*r).clone()),
        );
        out
    }

    /// The row in force at `t` for `range` (the last at or before t), step semantics.
    pub fn row_at(&self, range: FieldRange, t: Tt2000) -> Option<&CalRow> {
        self.rows_of(range).take_while(|r| r.valid_from <= t).last()
    }

    /// [`CalTable::row_at`], or the range's first row before any is in force (a
    /// prior read as holding from its first row back); None without rows of `range`.
    pub fn row_at_or_first(&self, range: FieldRange, t: Tt2000) -> Option<&CalRow> {
        self.row_at(range, t).or_else(|| self.rows_of(range).next())
    }
}

impl CalTable {
    /// The rows that decide the calibration of every time in [t0, t1), as a table
    /// with the one header line that changes their meaning (`offset_interpolation`):
    /// per range the row in force at t0 (the first row where none is), the rows
    /// starting inside, and for linear tables the first row at or after t1, which
    /// the values before t1 interpolate towards.
    pub fn covering(&self, t0: Tt2000, t1: Tt2000) -> CalTable {
        let linear = self.header_value("offset_interpolation") == Some("linear");
        let mut rows = Vec::new();
        for range in [FieldRange::Low, FieldRange::High] {
            let all: Vec<&CalRow> = self.rows_of(range).collect();
            let first = all
                .partition_point(|r| r.valid_from <= t0)
                .saturating_sub(1);
            let end = all.partition_point(|r| r.valid_from < t1);
            let last = if linear { end + 1 } else { end }.min(all.len());
            rows.extend(all[first.min(last)..last].iter().map(|r| (*r).clone()));
        }
        CalTable {
            header: self
                .header
                .iter()
                .filter(|(k, _)| k == "offset_interpolation")
                .cloned()
                .collect(),
            rows,
        }
    }
}

/// How O1 and O2 vary between the rows of a range (the `offset_interpolation` header).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OffsetInterpolation {
    /// Each row holds until the next (preliminary tables, the prior).
    Step,
    /// O1, O2 linear in time between consecutive rows (final tables).
    Linear,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TableError {
    #[error("table {table}: the {range} row valid from {valid_from} has a singular sensor matrix")]
    Singular {
        table: String,
        range: &'static str,
        valid_from: Tt2000,
    },
    #[error("table {table}: offset_interpolation '{value}' is neither 'step' nor 'linear'")]
    Interpolation { table: String, value: String },
}

impl CalTable {
    pub fn offset_interpolation(&self) -> Result<OffsetInterpolation, TableError> {
        match self.header_value("offset_interpolation") {
            None | Some("step") => Ok(OffsetInterpolation::Step),
            Some("linear") => Ok(OffsetInterpolation::Linear),
            Some(v) => Err(TableError::Interpolation {
                table: self.label(),
                value: v.to_string(),
            }),
        }
    }

    /// `sc_inst vVERSION` for messages.
    pub fn label(&self) -> String {
        format!(
            "{}_{} v{}",
            self.header_value("sc").unwrap_or("?"),
            self.header_value("inst").unwrap_or("?"),
            self.header_value("version").unwrap_or("?")
        )
    }
}

struct RangeRows {
    /// σ of O1, O2 per row (NaN where the table has none).
    sigma: Vec<[f64; 2]>,
    times: Vec<i64>,
    params: Vec<CalParams>,
    minv: Vec<crate::sensor::Mat3>,
}

/// Evaluates a table at any time without allocating: per range, the row in force
/// (last `valid_from` ≤ t) and, for linear tables, O1/O2 between it and the next row.
pub struct TableEval {
    ranges: [RangeRows; 2],
    interp: OffsetInterpolation,
}

/// What calibrating one sample needs: M⁻¹ and O.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleCal {
    pub minv: crate::sensor::Mat3,
    pub o: [f64; 3],
    /// 1σ of O1, O2 at the sample, nT, interpolated like them (NaN: the table has none).
    pub sigma: [f64; 2],
}

impl TableEval {
    pub fn new(table: &CalTable) -> Result<Self, TableError> {
        let interp = table.offset_interpolation()?;
        let build = |range: FieldRange| -> Result<RangeRows, TableError> {
            let mut r = RangeRows {
                times: vec![],
                params: vec![],
                minv: vec![],
                sigma: vec![],
            };
            for row in table.rows_of(range) {
                let minv = row
                    .params
                    .inverse_matrix()
                    .ok_or_else(|| TableError::Singular {
                        table: table.label(),
                        range: range.as_str(),
                        valid_from: row.valid_from,
                    })?;
                r.times.push(row.valid_from.0);
                r.params.push(row.params);
                r.minv.push(minv);
                r.sigma.push(row.sigma.unwrap_or([f64::NAN; 2]));
            }
            Ok(r)
        };
        Ok(TableEval {
            ranges: [build(FieldRange::Low)?, build(FieldRange::High)?],
            interp,
        })
    }

    /// The calibration of a sample of `range` at `t`; None before the first row.
    pub fn at(&self, range: FieldRange, t: Tt2000) -> Option<SampleCal> {
        let t = t.0;
        let r = &self.ranges[range.code() as usize];
        let k = r.times.partition_point(|&x| x <= t).checked_sub(1)?;
        let p = &r.params[k];
        let mut o = p.o;
        let mut sigma = r.sigma[k];
        if self.interp == OffsetInterpolation::Linear && k + 1 < r.times.len() {
            let (ta, tb) = (r.times[k], r.times[k + 1]);
            let w = (t - ta) as f64 / (tb - ta) as f64;
            let q = &r.params[k + 1];
            o[0] = p.o[0] + w * (q.o[0] - p.o[0]);
            o[1] = p.o[1] + w * (q.o[1] - p.o[1]);
            let (sa, sb) = (r.sigma[k], r.sigma[k + 1]);
            sigma = [sa[0] + w * (sb[0] - sa[0]), sa[1] + w * (sb[1] - sa[1])];
        }
        Some(SampleCal {
            minv: r.minv[k],
            o,
            sigma,
        })
    }

    /// The parameters of the row in force (step semantics for every parameter).
    pub fn row_params(&self, range: FieldRange, t: Tt2000) -> Option<&CalParams> {
        let t = t.0;
        let r = &self.ranges[range.code() as usize];
        let k = r.times.partition_point(|&x| x <= t).checked_sub(1)?;
        Some(&r.params[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: i64, range: FieldRange, o1: f64, o2: f64) -> CalRow {
        let mut params = CalParams::IDENTITY;
        params.o = [o1, o2, 0.5];
        params.g[0] = 1.0 + t as f64 * 1e-3;
        CalRow {
            valid_from: Tt2000(t),
            range,
            params,
            sigma: None,
        }
    }

    #[test]
    fn step_and_linear_lookup() {
        let mut t = CalTable {
            header: vec![("offset_interpolation".into(), "linear".into())],
            rows: vec![
                row(0, FieldRange::Low, 0.0, 1.0),
                row(100, FieldRange::Low, 1.0, -1.0),
                row(0, FieldRange::High, 5.0, 5.0),
            ],
        };
        let e = TableEval::new(&t).unwrap();
        assert!(e.at(FieldRange::Low, Tt2000(-1)).is_none());
        let c = e.at(FieldRange::Low, Tt2000(25)).unwrap();
        assert_eq!(c.o, [0.25, 0.5, 0.5]);
        // Gains step: the row of t=0 holds until t=100.
        assert_eq!(e.row_params(FieldRange::Low, Tt2000(99)).unwrap().g[0], 1.0);
        assert_eq!(
            e.at(FieldRange::Low, Tt2000(150)).unwrap().o,
            [1.0, -1.0, 0.5]
        );
        assert_eq!(
            e.at(FieldRange::High, Tt2000(50)).unwrap().o,
            [5.0, 5.0, 0.5]
        );
        t.header[0].1 = "step".into();
        let e = TableEval::new(&t).unwrap();
        assert_eq!(
            e.at(FieldRange::Low, Tt2000(99)).unwrap().o,
            [0.0, 1.0, 0.5]
        );
        // What covers [50, 100): the row of 0 and, linear, the row of 100 it
        // interpolates towards; the high range's only row.
        t.header[0].1 = "linear".into();
        let c = t.covering(Tt2000(50), Tt2000(100));
        let times: Vec<i64> = c.rows.iter().map(|r| r.valid_from.0).collect();
        assert_eq!(times, [0, 100, 0]);
        t.header[0].1 = "step".into();
        let c = t.covering(Tt2000(50), Tt2000(100));
        let times: Vec<i64> = c.rows.iter().map(|r| r.valid_from.0).collect();
        assert_eq!(times, [0, 0]);
        let c = t.covering(Tt2000(100), Tt2000(200));
        assert_eq!(c.rows[0].valid_from.0, 100);
        t.header[0].1 = "cubic".into();
        assert!(TableEval::new(&t).is_err());
    }
}
