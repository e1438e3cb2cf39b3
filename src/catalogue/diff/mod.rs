//! `fgmcal diff OLD NEW`: what changed between two versions of a calibration table
//! or of a daily product, before a reprocessing is published (docs/provenance.md).
//!
//! Tables: the rows added, removed and changed, and o(t) of both evaluated on a
//! grid (and at every row's time), per range and UTC day. Products: samples matched
//! by `Epoch`, per vector variable and component the max and rms difference, the
//! flags, the other variables, the global attributes. The report separates the data
//! from the metadata (global attributes, table headers), which two runs of the same
//! software on the same inputs still change (generation time, provenance).
//!
//! By job: `tables.rs` (two tables), `products.rs` (two daily products); here the
//! report and the loading of either kind of file.

mod products;
mod tables;

pub use products::{
    diff_products, ComponentDiff, FlagDiff, OtherDiff, ProductDiff, SampleMatch, VectorDiff,
};
pub use tables::{
    diff_tables, ColumnChange, DayOffsets, RangeOffsets, RowChange, RowRef, TableDiff,
};

use crate::io::dataset::{self, Product};
use crate::io::{calcsv, inspect};
use crate::table::CalTable;
use crate::time::Tt2000;
use serde::Serialize;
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
