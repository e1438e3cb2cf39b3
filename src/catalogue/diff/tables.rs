//! Two versions of a calibration table: rows added, removed and changed, and o(t)
//! of both per range and UTC day.

use super::{DiffError, DiffOptions, Span, SpanAcc, Stat};
use crate::table::{CalRow, CalTable, TableEval};
use crate::time::Tt2000;
use crate::types::FieldRange;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

#[derive(Clone, Debug, Serialize)]
pub struct TableDiff {
    pub old: String,
    pub new: String,
    pub old_version: Option<String>,
    pub new_version: Option<String>,
    /// Header keys whose value differs or that only one table has.
    pub header_changed: Vec<String>,
    pub rows_added: Vec<RowRef>,
    pub rows_removed: Vec<RowRef>,
    pub rows_changed: Vec<RowChange>,
    /// o(t) compared, one entry per range either table has rows of.
    pub offsets: Vec<RangeOffsets>,
    pub data_differs: bool,
    pub metadata_differs: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct RowRef {
    pub range: String,
    pub valid_from: String,
    pub valid_from_tt2000: i64,
}

#[derive(Clone, Debug, Serialize)]
pub struct RowChange {
    pub range: String,
    pub valid_from: String,
    pub valid_from_tt2000: i64,
    pub columns: Vec<ColumnChange>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ColumnChange {
    pub column: String,
    pub old: f64,
    pub new: f64,
    /// new − old.
    pub delta: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct RangeOffsets {
    pub range: String,
    /// Grid step, s.
    pub step_s: f64,
    /// Where NEW − OLD of O1, O2 or O3 exceeds the epsilon, or one table has no row.
    pub affected: Option<Span>,
    pub days: Vec<DayOffsets>,
}

#[derive(Clone, Debug, Serialize)]
pub struct DayOffsets {
    /// UTC day, YYYY-MM-DD.
    pub day: String,
    /// Times where both tables have a row in force.
    pub points: u64,
    /// Times where only one of them has (before the other's first row).
    pub one_table_only: u64,
    /// Times where O1, O2 or O3 differ by more than the epsilon.
    pub differing: u64,
    /// max |NEW − OLD| of O1, O2, O3, nT.
    pub max_abs_nt: [f64; 3],
    /// rms of NEW − OLD of O1, O2, O3 over the points, nT.
    pub rms_nt: [f64; 3],
}

/// The 12 parameter columns of a row, in the contract's order.
fn columns(r: &CalRow) -> [f64; 12] {
    r.params.columns()
}

fn row_ref(r: &CalRow) -> RowRef {
    RowRef {
        range: r.range.as_str().into(),
        valid_from: r.valid_from.to_string(),
        valid_from_tt2000: r.valid_from.0,
    }
}

fn header_changed(old: &CalTable, new: &CalTable) -> Vec<String> {
    let keys: BTreeSet<&str> = old
        .header
        .iter()
        .chain(&new.header)
        .map(|(k, _)| k.as_str())
        .collect();
    keys.into_iter()
        .filter(|k| old.header_value(k) != new.header_value(k))
        .map(str::to_string)
        .collect()
}

/// Compare two tables; `old_path`, `new_path` are for the report and messages.
pub fn diff_tables(
    old_path: &Path,
    old: &CalTable,
    new_path: &Path,
    new: &CalTable,
    opts: &DiffOptions,
) -> Result<TableDiff, DiffError> {
    if opts.step_ns <= 0 {
        return Err(DiffError::Step {
            path: old_path.to_path_buf(),
            step_ns: opts.step_ns,
        });
    }
    let names: Vec<String> = crate::schema::cal_table()
        .columns
        .iter()
        .skip(2)
        .map(|c| c.name.clone())
        .collect();
    let key = |r: &CalRow| (r.range.code(), r.valid_from.0);
    let a: BTreeMap<_, &CalRow> = old.rows.iter().map(|r| (key(r), r)).collect();
    let b: BTreeMap<_, &CalRow> = new.rows.iter().map(|r| (key(r), r)).collect();
    let mut d = TableDiff {
        old: old_path.display().to_string(),
        new: new_path.display().to_string(),
        old_version: old.header_value("version").map(str::to_string),
        new_version: new.header_value("version").map(str::to_string),
        header_changed: header_changed(old, new),
        rows_added: vec![],
        rows_removed: vec![],
        rows_changed: vec![],
        offsets: vec![],
        data_differs: false,
        metadata_differs: false,
    };
    for (k, ra) in &a {
        match b.get(k) {
            None => d.rows_removed.push(row_ref(ra)),
            Some(rb) => {
                let (ca, cb) = (columns(ra), columns(rb));
                let cols: Vec<ColumnChange> = (0..12)
                    .filter(|&i| ca[i] != cb[i])
                    .map(|i| ColumnChange {
                        column: names.get(i).cloned().unwrap_or_default(),
                        old: ca[i],
                        new: cb[i],
                        delta: cb[i] - ca[i],
                    })
                    .collect();
                if !cols.is_empty() {
                    let r = row_ref(ra);
                    d.rows_changed.push(RowChange {
                        range: r.range,
                        valid_from: r.valid_from,
                        valid_from_tt2000: r.valid_from_tt2000,
                        columns: cols,
                    });
                }
            }
        }
    }
    d.rows_added = b
        .iter()
        .filter(|(k, _)| !a.contains_key(k))
        .map(|(_, r)| row_ref(r))
        .collect();
    let input = |role: &'static str, path: &Path, detail: String| DiffError::Input {
        role,
        path: path.to_path_buf(),
        detail: format!("{}: {detail}", path.display()),
    };
    let ea = TableEval::new(old).map_err(|e| input("OLD", old_path, e.to_string()))?;
    let eb = TableEval::new(new).map_err(|e| input("NEW", new_path, e.to_string()))?;
    for range in [FieldRange::Low, FieldRange::High] {
        if let Some(r) = offsets_of(range, old, &ea, new, &eb, opts)
            .map_err(|e| input("OLD and NEW", old_path, e.to_string()))?
        {
            d.offsets.push(r);
        }
    }
    d.data_differs = !d.rows_added.is_empty()
        || !d.rows_removed.is_empty()
        || !d.rows_changed.is_empty()
        || d.offsets.iter().any(|o| o.affected.is_some());
    d.metadata_differs = !d.header_changed.is_empty();
    Ok(d)
}

/// o(t) of both tables for one range: on the grid (`step_ns` from each UTC
/// midnight) and at every row time of either table, from the first row of either
/// to the end of the UTC day of the last (the last row holds on; its day is
/// covered whole). None when neither table has rows of the range.
fn offsets_of(
    range: FieldRange,
    old: &CalTable,
    ea: &TableEval,
    new: &CalTable,
    eb: &TableEval,
    opts: &DiffOptions,
) -> Result<Option<RangeOffsets>, crate::time::TimeError> {
    let knots: BTreeSet<i64> = old
        .rows_of(range)
        .chain(new.rows_of(range))
        .map(|r| r.valid_from.0)
        .collect();
    let (Some(&first), Some(&last)) = (knots.first(), knots.last()) else {
        return Ok(None);
    };
    let mut day = Tt2000(first).utc_date()?;
    let last_day = Tt2000(last).utc_date()?;
    let mut span = SpanAcc::default();
    let mut days = Vec::new();
    while day <= last_day {
        let Some(next) = day.succ_opt() else { break };
        let (d0, d1) = (Tt2000::from_date(day)?.0, Tt2000::from_date(next)?.0);
        let lo = first.max(d0);
        // Grid points of the day at or after the first row, then the rows' times.
        let k0 = (lo - d0 + opts.step_ns - 1) / opts.step_ns;
        let mut times: Vec<i64> = (k0..)
            .map(|k| d0 + k * opts.step_ns)
            .take_while(|&t| t < d1)
            .collect();
        times.extend(knots.range(lo..d1));
        times.sort_unstable();
        times.dedup();
        let mut st = [Stat::default(); 3];
        let (mut one, mut differing) = (0u64, 0u64);
        for &t in &times {
            match (ea.at(range, Tt2000(t)), eb.at(range, Tt2000(t))) {
                (Some(x), Some(y)) => {
                    let mut differs = false;
                    for ((s, a), b) in st.iter_mut().zip(x.o).zip(y.o) {
                        s.add(b - a, t);
                        differs |= (b - a).abs() > opts.epsilon_nt;
                    }
                    if differs {
                        differing += 1;
                        span.add(t);
                    }
                }
                (None, None) => {}
                _ => {
                    one += 1;
                    span.add(t);
                }
            }
        }
        if st[0].n > 0 || one > 0 {
            days.push(DayOffsets {
                day: day.to_string(),
                points: st[0].n,
                one_table_only: one,
                differing,
                max_abs_nt: [st[0].max, st[1].max, st[2].max],
                rms_nt: [st[0].rms(), st[1].rms(), st[2].rms()],
            });
        }
        day = next;
    }
    Ok(Some(RangeOffsets {
        range: range.as_str().into(),
        step_s: opts.step_ns as f64 * 1e-9,
        affected: span.span(),
        days,
    }))
}
