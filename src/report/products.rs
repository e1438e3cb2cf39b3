//! The report's products: every current day product with its version, tables and
//! hash, and what the run changed (written, superseded), from the catalogue.

use super::{ReportError, RunRecord};
use crate::catalogue::{Catalogue, ProductRow};
use crate::types::{Instrument, Spacecraft};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// A table a product was made with.
#[derive(Clone, Debug)]
pub struct TableUse {
    pub table_id: String,
    pub version: String,
    pub kind: String,
    pub path: String,
}

#[derive(Clone, Debug)]
pub struct ProductLine {
    pub row: ProductRow,
    pub tables: Vec<TableUse>,
    /// Registered by a process of the recorded run.
    pub written_now: bool,
}

#[derive(Clone, Debug, Default)]
pub struct Products {
    pub rows: Vec<ProductLine>,
    /// Older versions moved to `superseded/` by the recorded run: (old, new) paths.
    pub superseded: Vec<(String, String)>,
    pub problems: Vec<String>,
    /// The run the "written" marks refer to: its start (UTC).
    pub run_started: Option<String>,
}

/// What identifies a product's slot across its versions.
fn slot(p: &ProductRow) -> (String, String, String, String, Option<String>, Option<i64>) {
    (
        p.sc.clone(),
        p.instrument.clone(),
        p.kind.clone(),
        p.format.clone(),
        p.day.clone(),
        p.orbit,
    )
}

fn selected(p: &ProductRow, select: &dyn Fn(Spacecraft, Instrument) -> bool) -> bool {
    let sc = p.sc.parse::<Spacecraft>().ok();
    // L2 is filed under `fgm`: it belongs to the spacecraft.
    match (sc, p.instrument.parse::<Instrument>().ok()) {
        (Some(s), Some(i)) => select(s, i),
        (Some(s), None) => select(s, Instrument::Afg) || select(s, Instrument::Dfg),
        _ => true,
    }
}

pub fn collect(
    out: &Path,
    record: Option<&RunRecord>,
    select: &dyn Fn(Spacecraft, Instrument) -> bool,
) -> Result<Products, ReportError> {
    let mut v = Products::default();
    let Some(cat) = Catalogue::open_existing(out)? else {
        v.problems
            .push("no catalogue: products and changes not listed".into());
        return Ok(v);
    };
    let all: Vec<ProductRow> = cat.products()?.into_iter().map(|(p, _)| p).collect();
    let runs_of: BTreeMap<String, Option<i64>> = cat.product_runs()?.into_iter().collect();
    // The runs of the recorded reprocess (it and its workers each open one), or the
    // newest run.
    let started = match record {
        Some(r) if !r.started_utc.is_empty() => Some(r.started_utc.clone()),
        _ => cat.last_run()?.map(|x| x.1),
    };
    let runs: BTreeSet<i64> = match &started {
        Some(s) => cat.runs_since(s)?.into_iter().collect(),
        None => BTreeSet::new(),
    };
    v.run_started = started;
    let mut tables: BTreeMap<String, Vec<TableUse>> = BTreeMap::new();
    for (p, t) in cat.product_tables()? {
        tables.entry(p).or_default().push(TableUse {
            table_id: t.table_id,
            version: t.version,
            kind: t.kind,
            path: t.path,
        });
    }
    let now = |p: &ProductRow| {
        runs_of
            .get(&p.path)
            .copied()
            .flatten()
            .is_some_and(|r| runs.contains(&r))
    };
    let live: BTreeMap<_, &ProductRow> = all
        .iter()
        .filter(|p| p.current && matches!(p.kind.as_str(), "l2pre" | "l2" | "offsets"))
        .map(|p| (slot(p), p))
        .collect();
    for p in all.iter().filter(|p| !p.current && selected(p, select)) {
        if let Some(n) = live.get(&slot(p)).filter(|n| now(n)) {
            v.superseded.push((p.path.clone(), n.path.clone()));
        }
    }
    for p in all
        .iter()
        .filter(|p| p.current && matches!(p.kind.as_str(), "l2pre" | "l2") && selected(p, select))
    {
        v.rows.push(ProductLine {
            tables: tables.remove(&p.path).unwrap_or_default(),
            written_now: now(p),
            row: p.clone(),
        });
    }
    Ok(v)
}
