//! `fgmcal diff OLD NEW`: what changed between two versions of a calibration table
//! or of a daily product, before a reprocessing is published (docs/provenance.md).
//!
//! Tables: the rows added, removed and changed, and o(t) of both evaluated on a
//! grid (and at every row's time), per range and UTC day. Products: samples matched
//! by `Epoch`, per vector variable and component the max and rms difference, the
//! flags, the other variables, the global attributes. The report separates the data
//! from the metadata (global attributes, table headers), which two runs of the same
//! software on the same inputs still change (generation time, provenance).

use crate::io::dataset::{self, PData, PVar, Product};
use crate::io::{calcsv, inspect};
use crate::table::{CalRow, CalTable, TableEval};
use crate::time::Tt2000;
use crate::types::FieldRange;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// How o(t) of two tables is compared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffOptions {
    /// Grid step of the o(t) comparison, ns (the rows' own times are added).
    pub step_ns: i64,
    /// A table difference at or below this (nT) is no difference (rounding of the CSV).
    pub epsilon_nt: f64,
}

impl Default for DiffOptions {
    fn default() -> Self {
        DiffOptions {
            step_ns: 10_000_000_000,
            epsilon_nt: 1e-9,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DiffError {
    /// A file that cannot be read or is not what it claims; `detail` names the file.
    #[error("{role}: {detail}")]
    Input {
        role: &'static str,
        path: PathBuf,
        detail: String,
    },
    #[error("OLD ({}) is a {old_kind} and NEW ({}) is a {new_kind}: compare like with like", old.display(), new.display())]
    Unlike {
        old: PathBuf,
        new: PathBuf,
        old_kind: &'static str,
        new_kind: &'static str,
    },
    #[error("{}: the step of the o(t) grid must be positive, not {step_ns} ns", path.display())]
    Step { path: PathBuf, step_ns: i64 },
}

/// The report: of two tables or of two products.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Diff {
    Table(Box<TableDiff>),
    Product(Box<ProductDiff>),
}

impl Diff {
    /// Rows, o(t), samples, values or flags differ.
    pub fn data_differs(&self) -> bool {
        match self {
            Diff::Table(t) => t.data_differs,
            Diff::Product(p) => p.data_differs,
        }
    }
    /// Table headers or global attributes differ.
    pub fn metadata_differs(&self) -> bool {
        match self {
            Diff::Table(t) => t.metadata_differs,
            Diff::Product(p) => p.metadata_differs,
        }
    }
}

/// First and last time of a difference (inclusive).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Span {
    pub first: String,
    pub last: String,
    pub first_tt2000: i64,
    pub last_tt2000: i64,
}

/// Grows a [`Span`] one time at a time.
#[derive(Default, Clone, Copy)]
struct SpanAcc(Option<(i64, i64)>);

impl SpanAcc {
    fn add(&mut self, t: i64) {
        self.0 = Some(match self.0 {
            None => (t, t),
            Some((a, b)) => (a.min(t), b.max(t)),
        });
    }
    fn span(self) -> Option<Span> {
        self.0.map(|(a, b)| Span {
            first: Tt2000(a).to_string(),
            last: Tt2000(b).to_string(),
            first_tt2000: a,
            last_tt2000: b,
        })
    }
}

/// Max |d| (and where), sum of squares, count.
#[derive(Default, Clone, Copy)]
struct Stat {
    max: f64,
    max_at: Option<i64>,
    sumsq: f64,
    n: u64,
}

impl Stat {
    fn add(&mut self, d: f64, t: i64) {
        let a = d.abs();
        // No place of the maximum while every difference is zero.
        if a > self.max {
            self.max = a;
            self.max_at = Some(t);
        }
        self.sumsq += d * d;
        self.n += 1;
    }
    fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sumsq / self.n as f64).sqrt()
        }
    }
}

// ---- tables ----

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

// ---- products ----

#[derive(Clone, Debug, Serialize)]
pub struct ProductDiff {
    pub old: String,
    pub new: String,
    pub old_data_version: Option<String>,
    pub new_data_version: Option<String>,
    /// Global attributes in both files with different values.
    pub globals_changed: Vec<String>,
    pub globals_only_old: Vec<String>,
    pub globals_only_new: Vec<String>,
    pub samples: SampleMatch,
    pub vectors: Vec<VectorDiff>,
    pub flag: Option<FlagDiff>,
    /// The other variables whose values differ.
    pub others_changed: Vec<OtherDiff>,
    pub variables_only_old: Vec<String>,
    pub variables_only_new: Vec<String>,
    pub data_differs: bool,
    pub metadata_differs: bool,
}

/// How the `Epoch` records of the two files pair up.
#[derive(Clone, Debug, Serialize)]
pub struct SampleMatch {
    pub old: u64,
    pub new: u64,
    /// Epochs in both files.
    pub matched: u64,
    pub only_old: u64,
    pub only_new: u64,
    /// First and last epoch only one file has.
    pub unmatched: Option<Span>,
}

#[derive(Clone, Debug, Serialize)]
pub struct VectorDiff {
    pub old_name: String,
    pub new_name: String,
    /// Samples compared (matched epochs).
    pub compared: u64,
    pub only_old: u64,
    pub only_new: u64,
    /// Samples fill (or NaN) in one file and not in the other.
    pub fill_changed: u64,
    /// Samples with any component different (fill changes included).
    pub differing: u64,
    /// x, y, z, total.
    pub components: Vec<ComponentDiff>,
    pub affected: Option<Span>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ComponentDiff {
    pub component: String,
    /// Samples where both values are valid.
    pub n: u64,
    /// max |NEW − OLD|, nT.
    pub max_abs_nt: f64,
    /// Epoch of the largest difference (None if nothing was compared).
    pub max_at: Option<String>,
    pub rms_nt: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct FlagDiff {
    pub old_name: String,
    pub new_name: String,
    pub compared: u64,
    pub changed: u64,
    pub affected: Option<Span>,
}

#[derive(Clone, Debug, Serialize)]
pub struct OtherDiff {
    pub old_name: String,
    pub new_name: String,
    /// Matched records that differ, for variables on `Epoch`; None for the others
    /// (compared whole).
    pub changed_records: Option<u64>,
}

const FRAMES: [&str; 4] = ["gse", "gsm", "dmpa", "bcs"];
const COMPONENTS: [&str; 4] = ["x", "y", "z", "total"];

/// What a variable is whatever the file's prefix and level: `mms1_afg_b_gse_srvy_l2pre`
/// and `mms1_fgm_b_gse_srvy_l2` are both `b_gse`; names without `_srvy_` are their own.
fn quantity(name: &str) -> &str {
    match name.split_once("_srvy_") {
        Some((head, _)) => head.splitn(3, '_').nth(2).unwrap_or(head),
        None => name,
    }
}

fn is_vector(name: &str) -> bool {
    quantity(name)
        .strip_prefix("b_")
        .is_some_and(|f| FRAMES.contains(&f) && name.contains("_srvy_"))
}

/// Pairs the variables of two products: by name, else by quantity (once each).
fn pair_vars<'a>(old: &'a Product, new: &'a Product) -> Vec<(&'a PVar, &'a PVar)> {
    let mut used = vec![false; new.vars.len()];
    let mut pairs = Vec::new();
    let mut pending = Vec::new();
    for a in &old.vars {
        match new.vars.iter().position(|b| b.name == a.name) {
            Some(j) if !used[j] => {
                used[j] = true;
                pairs.push((a, &new.vars[j]));
            }
            _ => pending.push(a),
        }
    }
    for a in pending {
        let q = quantity(&a.name);
        if let Some(j) = (0..new.vars.len()).find(|&j| !used[j] && quantity(&new.vars[j].name) == q)
        {
            used[j] = true;
            pairs.push((a, &new.vars[j]));
        }
    }
    pairs
}

fn fill_f32(v: &PVar) -> Option<f32> {
    use crate::io::cdf::CdfValues as C;
    match v.attr("FILLVAL")? {
        C::Real4(x) | C::Float(x) => x.first().copied(),
        C::Real8(x) | C::Double(x) => x.first().map(|&y| y as f32),
        _ => None,
    }
}

/// A global attribute's entries, as text where they are text.
fn global_value(p: &Product, name: &str) -> Option<Vec<String>> {
    p.global(name).map(|e| {
        e.iter()
            .map(|v| v.as_text().unwrap_or_else(|| v.format_all(usize::MAX)))
            .collect()
    })
}

/// Epoch indices (old, new) of the matched samples, in time order, and the times
/// only one file has.
fn match_epochs(a: &[i64], b: &[i64]) -> (Vec<(usize, usize)>, Vec<i64>, Vec<i64>) {
    let order = |x: &[i64]| {
        let mut ix: Vec<usize> = (0..x.len()).collect();
        ix.sort_by_key(|&i| x[i]);
        ix
    };
    let (ia, ib) = (order(a), order(b));
    let (mut i, mut j) = (0, 0);
    let (mut pairs, mut only_a, mut only_b) = (Vec::new(), Vec::new(), Vec::new());
    while i < ia.len() && j < ib.len() {
        let (ta, tb) = (a[ia[i]], b[ib[j]]);
        if ta == tb {
            pairs.push((ia[i], ib[j]));
            i += 1;
            j += 1;
        } else if ta < tb {
            only_a.push(ta);
            i += 1;
        } else {
            only_b.push(tb);
            j += 1;
        }
    }
    only_a.extend(ia[i..].iter().map(|&k| a[k]));
    only_b.extend(ib[j..].iter().map(|&k| b[k]));
    (pairs, only_a, only_b)
}

/// Record `i` of `a` and record `j` of `b` (each `inner` values) are equal; NaN
/// equals NaN, values of different types never do. (Strings are only in the
/// small label variables, so copying them here costs nothing.)
fn record_eq(a: &PData, i: usize, b: &PData, j: usize, inner: usize) -> bool {
    fn eq<T: PartialEq>(
        x: &[T],
        i: usize,
        y: &[T],
        j: usize,
        n: usize,
        nan: fn(&T) -> bool,
    ) -> bool {
        match (x.get(i * n..(i + 1) * n), y.get(j * n..(j + 1) * n)) {
            (Some(p), Some(q)) => p.iter().zip(q).all(|(u, v)| u == v || (nan(u) && nan(v))),
            _ => false,
        }
    }
    fn no<T>(_: &T) -> bool {
        false
    }
    match (a, b) {
        (PData::Tt2000(x), PData::Tt2000(y))
        | (PData::I64(x), PData::I64(y))
        | (PData::Tt2000(x), PData::I64(y))
        | (PData::I64(x), PData::Tt2000(y)) => eq(x, i, y, j, inner, no),
        (PData::F32(x), PData::F32(y)) => eq(x, i, y, j, inner, |v| v.is_nan()),
        (PData::F64(x), PData::F64(y)) => eq(x, i, y, j, inner, |v| v.is_nan()),
        (PData::U32(x), PData::U32(y)) => eq(x, i, y, j, inner, no),
        (PData::U8(x), PData::U8(y)) => eq(x, i, y, j, inner, no),
        // CDF stores strings at a fixed width, padded with blanks.
        (PData::Str(x), PData::Str(y)) => {
            let pad = |s: &String| s.trim_end_matches([' ', '\0']).to_string();
            let (x, y): (Vec<String>, Vec<String>) =
                (x.iter().map(pad).collect(), y.iter().map(pad).collect());
            eq(&x, i, &y, j, inner, no)
        }
        _ => false,
    }
}

fn epoch_of<'a>(p: &'a Product, role: &'static str, path: &Path) -> Result<&'a [i64], DiffError> {
    match p.var("Epoch").map(|v| &v.data) {
        Some(PData::Tt2000(x)) | Some(PData::I64(x)) => Ok(x),
        _ => Err(DiffError::Input {
            role,
            path: path.to_path_buf(),
            detail: format!(
                "{}: no Epoch variable of TT2000 times: not an L2pre or L2 product",
                path.display()
            ),
        }),
    }
}

/// Record-varying on `Epoch`: the values per record, when the data divide evenly.
fn per_epoch(v: &PVar, n_epoch: usize) -> Option<usize> {
    let on_epoch = v.record_varying
        && (v.dims.first().is_some_and(|d| d == "Epoch")
            || v.attr("DEPEND_0").and_then(|x| x.as_text()).as_deref() == Some("Epoch"));
    (on_epoch && n_epoch > 0 && v.data.len().is_multiple_of(n_epoch))
        .then(|| v.data.len() / n_epoch)
}

/// Compare two products; `old_path`, `new_path` are for the report and messages.
pub fn diff_products(
    old_path: &Path,
    old: &Product,
    new_path: &Path,
    new: &Product,
) -> Result<ProductDiff, DiffError> {
    let (ta, tb) = (
        epoch_of(old, "OLD", old_path)?,
        epoch_of(new, "NEW", new_path)?,
    );
    let (pairs, only_a, only_b) = match_epochs(ta, tb);
    let mut unmatched = SpanAcc::default();
    only_a.iter().chain(&only_b).for_each(|&t| unmatched.add(t));
    let samples = SampleMatch {
        old: ta.len() as u64,
        new: tb.len() as u64,
        matched: pairs.len() as u64,
        only_old: only_a.len() as u64,
        only_new: only_b.len() as u64,
        unmatched: unmatched.span(),
    };

    let names =
        |p: &Product| -> BTreeSet<String> { p.globals.iter().map(|(k, _)| k.clone()).collect() };
    let (ga, gb) = (names(old), names(new));
    let globals_changed: Vec<String> = ga
        .intersection(&gb)
        .filter(|k| global_value(old, k) != global_value(new, k))
        .cloned()
        .collect();

    let var_pairs = pair_vars(old, new);
    let bad = |role: &'static str, path: &Path, v: &PVar, what: String| DiffError::Input {
        role,
        path: path.to_path_buf(),
        detail: format!("{}: variable {}: {what}", path.display(), v.name),
    };
    let mut vectors = Vec::new();
    let mut flag = None;
    let mut others_changed = Vec::new();
    for &(va, vb) in &var_pairs {
        if va.name == "Epoch" {
            continue;
        }
        if is_vector(&va.name) {
            let mut vals: [&[f32]; 2] = [&[], &[]];
            for (k, (role, path, v, t)) in [("OLD", old_path, va, ta), ("NEW", new_path, vb, tb)]
                .into_iter()
                .enumerate()
            {
                let PData::F32(x) = &v.data else {
                    let what = format!("{}: a field vector is float32", v.data.type_name());
                    return Err(bad(role, path, v, what));
                };
                if x.len() != 4 * t.len() {
                    let what = format!(
                        "{} values for {} epochs; a field vector has 4 per epoch (x, y, z, total)",
                        x.len(),
                        t.len()
                    );
                    return Err(bad(role, path, v, what));
                }
                vals[k] = x;
            }
            let [xa, xb] = vals;
            vectors.push(vector_diff(va, xa, vb, xb, ta, &pairs, &samples));
            continue;
        }
        let (ia, ib) = (per_epoch(va, ta.len()), per_epoch(vb, tb.len()));
        if quantity(&va.name) == "flag" {
            if let (PData::U32(fa), PData::U32(fb), Some(1), Some(1)) = (&va.data, &vb.data, ia, ib)
            {
                let mut span = SpanAcc::default();
                let mut changed = 0;
                for &(i, j) in &pairs {
                    if fa[i] != fb[j] {
                        changed += 1;
                        span.add(ta[i]);
                    }
                }
                flag = Some(FlagDiff {
                    old_name: va.name.clone(),
                    new_name: vb.name.clone(),
                    compared: pairs.len() as u64,
                    changed,
                    affected: span.span(),
                });
                continue;
            }
        }
        // Some(c): the variable differs, in c records (None: compared whole).
        let changed_records = match (ia, ib) {
            (Some(na), Some(nb)) if na == nb => {
                let c = pairs
                    .iter()
                    .filter(|&&(i, j)| !record_eq(&va.data, i, &vb.data, j, na))
                    .count() as u64;
                (c > 0).then_some(Some(c))
            }
            _ => {
                let same = va.data.len() == vb.data.len()
                    && record_eq(&va.data, 0, &vb.data, 0, va.data.len());
                (!same).then_some(None)
            }
        };
        if let Some(c) = changed_records {
            others_changed.push(OtherDiff {
                old_name: va.name.clone(),
                new_name: vb.name.clone(),
                changed_records: c,
            });
        }
    }
    let paired_a: BTreeSet<&str> = var_pairs.iter().map(|(a, _)| a.name.as_str()).collect();
    let paired_b: BTreeSet<&str> = var_pairs.iter().map(|(_, b)| b.name.as_str()).collect();
    let variables_only_old: Vec<String> = old
        .vars
        .iter()
        .filter(|v| !paired_a.contains(v.name.as_str()))
        .map(|v| v.name.clone())
        .collect();
    let variables_only_new: Vec<String> = new
        .vars
        .iter()
        .filter(|v| !paired_b.contains(v.name.as_str()))
        .map(|v| v.name.clone())
        .collect();

    let mut d = ProductDiff {
        old: old_path.display().to_string(),
        new: new_path.display().to_string(),
        old_data_version: old.global_text("Data_version"),
        new_data_version: new.global_text("Data_version"),
        globals_changed,
        globals_only_old: ga.difference(&gb).cloned().collect(),
        globals_only_new: gb.difference(&ga).cloned().collect(),
        samples,
        vectors,
        flag,
        others_changed,
        variables_only_old,
        variables_only_new,
        data_differs: false,
        metadata_differs: false,
    };
    d.data_differs = d.samples.only_old > 0
        || d.samples.only_new > 0
        || d.vectors.iter().any(|v| v.differing > 0)
        || d.flag.as_ref().is_some_and(|f| f.changed > 0)
        || !d.others_changed.is_empty()
        || !d.variables_only_old.is_empty()
        || !d.variables_only_new.is_empty();
    d.metadata_differs = !d.globals_changed.is_empty()
        || !d.globals_only_old.is_empty()
        || !d.globals_only_new.is_empty();
    Ok(d)
}

fn vector_diff(
    va: &PVar,
    xa: &[f32],
    vb: &PVar,
    xb: &[f32],
    ta: &[i64],
    pairs: &[(usize, usize)],
    samples: &SampleMatch,
) -> VectorDiff {
    let (fa, fb) = (fill_f32(va), fill_f32(vb));
    let invalid = |x: f32, fill: Option<f32>| x.is_nan() || Some(x) == fill;
    let mut st = [Stat::default(); 4];
    let mut span = SpanAcc::default();
    let (mut fill_changed, mut differing) = (0u64, 0u64);
    for &(i, j) in pairs {
        let (ra, rb) = (&xa[4 * i..4 * i + 4], &xb[4 * j..4 * j + 4]);
        let mut fill = false;
        let mut differs = false;
        for c in 0..4 {
            match (invalid(ra[c], fa), invalid(rb[c], fb)) {
                (false, false) => {
                    let d = f64::from(rb[c]) - f64::from(ra[c]);
                    st[c].add(d, ta[i]);
                    differs |= d != 0.0;
                }
                (true, true) => {}
                _ => fill = true,
            }
        }
        if fill {
            fill_changed += 1;
        }
        if fill || differs {
            differing += 1;
            span.add(ta[i]);
        }
    }
    VectorDiff {
        old_name: va.name.clone(),
        new_name: vb.name.clone(),
        compared: pairs.len() as u64,
        only_old: samples.only_old,
        only_new: samples.only_new,
        fill_changed,
        differing,
        components: COMPONENTS
            .iter()
            .zip(&st)
            .map(|(c, s)| ComponentDiff {
                component: (*c).into(),
                n: s.n,
                max_abs_nt: s.max,
                max_at: s.max_at.map(|t| Tt2000(t).to_string()),
                rms_nt: s.rms(),
            })
            .collect(),
        affected: span.span(),
    }
}

// ---- files ----

enum Input {
    Table(CalTable),
    Product(Product),
}

impl Input {
    fn kind(&self) -> &'static str {
        match self {
            Input::Table(_) => "table",
            Input::Product(_) => "product",
        }
    }
}

/// Whether a file is a product: by extension, else by its first bytes (CDF, HDF5).
fn is_product(path: &Path) -> bool {
    match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => false,
        Some("nc" | "cdf" | "h5") => true,
        _ => matches!(
            inspect::kind(path),
            Ok(inspect::Kind::Cdf | inspect::Kind::Hdf5)
        ),
    }
}

fn load(role: &'static str, path: &Path) -> Result<Input, DiffError> {
    let fail = |detail: String| DiffError::Input {
        role,
        path: path.to_path_buf(),
        detail,
    };
    if !path.is_file() {
        return Err(fail(format!("{}: no such file", path.display())));
    }
    if is_product(path) {
        return dataset::read(path)
            .map(Input::Product)
            .map_err(|e| fail(e.to_string()));
    }
    calcsv::read(path)
        .map(Input::Table)
        .map_err(|e| fail(e.to_string()))
}

/// Compare two tables or two products (of any formats).
pub fn diff(old: &Path, new: &Path, opts: &DiffOptions) -> Result<Diff, DiffError> {
    let a = load("OLD", old)?;
    let b = load("NEW", new)?;
    match (a, b) {
        (Input::Table(x), Input::Table(y)) => {
            diff_tables(old, &x, new, &y, opts).map(|d| Diff::Table(Box::new(d)))
        }
        (Input::Product(x), Input::Product(y)) => {
            diff_products(old, &x, new, &y).map(|d| Diff::Product(Box::new(d)))
        }
        (a, b) => Err(DiffError::Unlike {
            old: old.to_path_buf(),
            new: new.to_path_buf(),
            old_kind: a.kind(),
            new_kind: b.kind(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantities_ignore_prefix_and_level() {
        assert_eq!(quantity("mms1_afg_b_gse_srvy_l2pre"), "b_gse");
        assert_eq!(quantity("mms1_fgm_b_gse_srvy_l2"), "b_gse");
        assert_eq!(quantity("mms1_fgm_flag_srvy_l2"), "flag");
        assert_eq!(quantity("Epoch"), "Epoch");
        assert!(is_vector("mms2_dfg_b_dmpa_srvy_l2pre"));
        assert!(!is_vector("mms1_fgm_r_gse_srvy_l2"));
        assert!(!is_vector("label_b_gse"));
    }

    #[test]
    fn epochs_pair_whatever_the_order() {
        let (p, a, b) = match_epochs(&[3, 1, 2, 5], &[2, 3, 4]);
        assert_eq!(p, vec![(2, 0), (0, 1)]);
        assert_eq!(a, vec![1, 5]);
        assert_eq!(b, vec![4]);
    }
}
