//! Calibration tables: rows of the 12 parameters per range, valid from a time on.
//! The CSV form is in `io::calcsv`; lookup and compression live here.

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

    /// The row in force at `t` for `range` (the last at or before t), step semantics.
    pub fn row_at(&self, range: FieldRange, t: Tt2000) -> Option<&CalRow> {
        self.rows_of(range).take_while(|r| r.valid_from <= t).last()
    }
}
