//! `reprocess --dry-run` and `fgmcal stale`: a run that computes what a run
//! computes (the offsets of the orbits that changed, the tables, the product
//! plan of every day) and writes nothing. Each writer hands its file here instead,
//! with the reasons, so the list is the run's own decision, not a prediction.

use super::{InstrumentJob, PipelineError};
use crate::catalogue::stale::json_diff;
use crate::io::calstore::{self, StoredTable};
use crate::provenance::{InputRef, Record};
use crate::table::CalTable;
use chrono::NaiveDate;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// One file a run would write.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Planned {
    /// Relative to the output root.
    pub path: String,
    /// `offsets`, `table`, `l2pre` or `l2`.
    pub kind: String,
    /// Why: what differs from the newest live version, or that there is none.
    pub reasons: Vec<String>,
}

/// The files a dry run would write, collected from the writer threads.
#[derive(Default)]
pub struct DryRun {
    files: Mutex<Vec<Planned>>,
    /// Dynamic-offsets products planned, by (sc_inst, orbit): their path.
    offsets: Mutex<BTreeMap<(String, i64), PathBuf>>,
    /// New tables planned per table directory: each takes the next version.
    tables: Mutex<BTreeMap<PathBuf, u32>>,
}

impl DryRun {
    pub fn add(&self, out: &Path, path: &Path, kind: &str, reasons: Vec<String>) {
        let rel = path.strip_prefix(out).unwrap_or(path);
        let p = Planned {
            path: rel.to_string_lossy().into_owned(),
            kind: kind.to_string(),
            reasons,
        };
        if let Ok(mut f) = self.files.lock() {
            f.push(p);
        }
    }

    /// A dynamic-offsets product of `orbit` that the run would write at `path`.
    pub fn add_offsets(
        &self,
        out: &Path,
        key: &str,
        orbit: i64,
        path: &Path,
        reasons: Vec<String>,
    ) {
        self.add(out, path, "offsets", reasons);
        if let Ok(mut m) = self.offsets.lock() {
            m.insert((key.to_string(), orbit), path.to_path_buf());
        }
    }

    /// How many new tables were planned in `slot` (a block's) before this one (a run
    /// stores them one after another, each at the next version).
    pub fn reserve_table(&self, slot: &Path) -> u32 {
        let Ok(mut m) = self.tables.lock() else {
            return 0;
        };
        let n = m.entry(slot.to_path_buf()).or_default();
        *n += 1;
        *n - 1
    }

    /// The planned product of `orbit`, if the run would write one.
    pub fn offsets_of(&self, key: &str, orbit: i64) -> Option<PathBuf> {
        self.offsets
            .lock()
            .ok()?
            .get(&(key.to_string(), orbit))
            .cloned()
    }

    /// Every planned file, sorted by path.
    pub fn take(&self) -> Vec<Planned> {
        let mut v = self
            .files
            .lock()
            .map(|mut f| std::mem::take(&mut *f))
            .unwrap_or_default();
        v.sort();
        v
    }
}

/// Store a table of the job's instrument; in a dry run, find the version it would
/// get and hand it to the plan instead.
pub fn store_table(
    job: &InstrumentJob,
    first_day: NaiveDate,
    table: CalTable,
) -> Result<(StoredTable, bool), PipelineError> {
    let (sc, inst, out) = (job.sc, job.inst, job.out);
    let dir = calstore::cal_dir(out, sc, inst);
    let Some(dry) = job.dry_run else {
        return Ok(calstore::store(&dir, sc, inst, first_day, table)?);
    };
    let kind = table.header_value("kind").unwrap_or("").to_string();
    let (mut stored, new) = calstore::probe(&dir, sc, inst, first_day, table)?;
    if new {
        // Tables of the block planned before this one in the same run take the
        // versions before.
        stored.version.1 += dry.reserve_table(&stored.path_slot());
        stored.path = dir.join(calstore::block_name(sc, inst, first_day, stored.version));
        dry.add(
            out,
            &stored.path,
            "table",
            vec![format!(
                "a new {kind} block from {first_day}: its rows differ from every stored version"
            )],
        );
    }
    Ok((stored, new))
}

/// The reference a table records for a parent that the run has not written yet:
/// its planned path, and no hash (a table with it is never the stored one).
pub fn pending_ref(out: &Path, path: &Path, data_version: &str) -> InputRef {
    InputRef {
        path: path
            .strip_prefix(out)
            .unwrap_or(path)
            .to_string_lossy()
            .into_owned(),
        size: 0,
        sha256: "pending".into(),
        data_version: data_version.to_string(),
    }
}

/// What differs between the inputs a file recorded and those of this run (every
/// difference named; the lists equal exactly when this is empty).
pub fn input_reasons(old: &[InputRef], new: &[InputRef]) -> Vec<String> {
    let mut r = Vec::new();
    for n in new {
        match old.iter().find(|o| o.path == n.path) {
            None => r.push(format!("input {} is new", n.path)),
            Some(o) if o != n => r.push(format!("input {} changed", n.path)),
            Some(_) => {}
        }
    }
    for o in old {
        if !new.iter().any(|n| n.path == o.path) {
            r.push(format!("input {} is no longer read", o.path));
        }
    }
    if r.is_empty() && old != new {
        r.push("the inputs are recorded in another order".into());
    }
    r
}

/// What a product of this run records, as far as its being up to date goes.
pub struct ProductKey<'a> {
    pub inputs: &'a [InputRef],
    pub parameters: &'a serde_json::Value,
    pub software: &'a crate::provenance::Software,
    pub orbits: &'a [i64],
    pub rows_sha256: &'a str,
    /// The table's version, for the message.
    pub table_version: String,
}

impl ProductKey<'_> {
    /// How a product that recorded `old` differs from one of this run; empty: it is
    /// up to date (the one test `reprocess` and its dry run both use).
    pub fn differences(&self, old: &Record) -> Vec<String> {
        let mut r = input_reasons(&old.inputs, self.inputs);
        match old.tables.first() {
            Some(t) if t.rows_sha256.as_deref() == Some(self.rows_sha256) => {}
            Some(t) => r.push(format!(
                "the table rows for the day changed ({} v{} to v{})",
                t.kind, t.version, self.table_version
            )),
            None => r.push("no table recorded".into()),
        }
        if old.parameters != *self.parameters {
            r.push(format!(
                "parameters differ at {}",
                json_diff(&old.parameters, self.parameters, 6).join(", ")
            ));
        }
        let sw = self.software;
        if old.software.version != sw.version || old.software.revision != sw.revision {
            r.push(format!(
                "software {} ({}) to {} ({})",
                old.software.version, old.software.revision, sw.version, sw.revision
            ));
        }
        if old.orbits != self.orbits {
            r.push(format!("orbits {:?} to {:?}", old.orbits, self.orbits));
        }
        r
    }

    /// Why a product whose newest live version recorded `old` is made again.
    pub fn reasons(&self, old: Option<&Record>) -> Vec<String> {
        let Some(old) = old else {
            return vec!["no product of this day yet".into()];
        };
        let r = self.differences(old);
        if r.is_empty() {
            return vec!["the newest version's files are damaged or disagree".into()];
        }
        r
    }
}

/// How a dynamic-offsets product's record `old` differs from this run's `new`:
/// inputs, the prior's rows over the orbit (not the prior file), parameters,
/// orbits, software version and revision. Empty: up to date.
pub fn offsets_differences(old: &serde_json::Value, new: &serde_json::Value) -> Vec<String> {
    let mut r: Vec<String> = ["inputs", "prior_rows_sha256", "parameters", "orbits"]
        .iter()
        .filter(|k| old[**k] != new[**k])
        .map(|k| format!("{k} differs"))
        .collect();
    for k in ["version", "revision"] {
        if old["software"][k] != new["software"][k] {
            r.push(format!("software.{k} differs"));
        }
    }
    r
}
