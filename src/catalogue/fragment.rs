//! Catalogue fragments: what a task of `fgmcal plan` tells the catalogue, without
//! opening `<out>/catalogue.sqlite` (SQLite's locking is not reliable on the shared
//! filesystems of a cluster). A task writes the catalogue entries of its outputs
//! into its own fragment file; the merge task folds every fragment into the
//! catalogue in one transaction, then reconciles it with the tree (a `stat` per
//! file), which catches what no fragment names (older versions moved to
//! `superseded/`).

use super::layout::{classify, rel_string};
use super::{mtime_ns, read_entry, CatalogueError, Entry, EntryBody, ReconcileReport};
use crate::io::IoError;
use crate::provenance;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The catalogue entry of one output file, as read by the task that made it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FragmentEntry {
    /// Path relative to the output root.
    pub path: String,
    pub sha256: String,
    pub size: u64,
    pub mtime_ns: i64,
    pub body: FragmentBody,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum FragmentBody {
    /// A product or a dynamic-offsets product: its provenance record's text.
    Record(String),
    /// A table: its id, kind, header (JSON) and parents (path, SHA-256).
    Table {
        table_id: String,
        kind: String,
        header: String,
        parents: Vec<(String, String)>,
    },
}

/// The entries of `files` (under `out`), each file read once.
pub fn entries_of(out: &Path, files: &[PathBuf]) -> Result<Vec<FragmentEntry>, CatalogueError> {
    let mut v = Vec::with_capacity(files.len());
    for f in files {
        let rel = f
            .strip_prefix(out)
            .ok()
            .and_then(rel_string)
            .ok_or_else(|| CatalogueError::File {
                path: f.clone(),
                what: format!("not under the output root {}", out.display()),
            })?;
        let file = classify(&rel).ok_or_else(|| CatalogueError::File {
            path: f.clone(),
            what: "not a product, offsets product or table of the output layout".into(),
        })?;
        let e = read_entry(f, file)?;
        let body = match e.body {
            EntryBody::Product { text, .. } => FragmentBody::Record(text),
            EntryBody::Table {
                table_id,
                kind,
                header,
                parents,
            } => FragmentBody::Table {
                table_id,
                kind,
                header,
                parents,
            },
        };
        v.push(FragmentEntry {
            path: rel,
            sha256: e.sha256,
            size: e.size,
            mtime_ns: e.mtime_ns,
            body,
        });
    }
    Ok(v)
}

/// Back to the catalogue's entry; `None` if the file is no longer the one the
/// fragment describes (another size or mtime): it is then read again.
pub(super) fn to_entry(out: &Path, f: &FragmentEntry) -> Result<Option<Entry>, CatalogueError> {
    let abs = out.join(&f.path);
    let meta = std::fs::metadata(&abs).map_err(|e| IoError::io(&abs, e))?;
    if meta.len() != f.size || mtime_ns(&meta) != f.mtime_ns {
        return Ok(None);
    }
    let file = classify(&f.path).ok_or_else(|| CatalogueError::File {
        path: abs.clone(),
        what: "not a file of the output layout".into(),
    })?;
    let body = match &f.body {
        FragmentBody::Record(text) => EntryBody::Product {
            record: Box::new(provenance::parse_record(text).map_err(|e| e.in_file(&abs))?),
            text: text.clone(),
        },
        FragmentBody::Table {
            table_id,
            kind,
            header,
            parents,
        } => EntryBody::Table {
            table_id: table_id.clone(),
            kind: kind.clone(),
            header: header.clone(),
            parents: parents.clone(),
        },
    };
    Ok(Some(Entry {
        file,
        sha256: f.sha256.clone(),
        size: f.size,
        mtime_ns: f.mtime_ns,
        body,
    }))
}

/// What folding the fragments did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FoldReport {
    /// Entries taken from the fragments.
    pub folded: usize,
    /// Entries whose file had changed since its task: read again.
    pub reread: usize,
    /// The reconciliation after the fold (what no fragment named).
    pub reconciled: ReconcileReport,
}

/// Fold `entries` into `<out>/catalogue.sqlite` as one run of `kind`, then
/// reconcile the catalogue with the tree. The caller holds the tree's lock.
pub fn fold(
    out: &Path,
    l1_root: Option<&Path>,
    parameters: Option<&serde_json::Value>,
    kind: &str,
    entries: &[FragmentEntry],
) -> Result<FoldReport, CatalogueError> {
    let cat = super::scan::open_or_rebuild(out, l1_root)?;
    let mut report = FoldReport::default();
    let mut ready = Vec::with_capacity(entries.len());
    for f in entries {
        match to_entry(out, f)? {
            Some(e) => ready.push(e),
            None => {
                report.reread += 1;
                let file = classify(&f.path).ok_or_else(|| CatalogueError::File {
                    path: out.join(&f.path),
                    what: "not a file of the output layout".into(),
                })?;
                ready.push(read_entry(&out.join(&f.path), file)?);
            }
        }
    }
    report.folded = ready.len();
    let run = cat.begin_run(kind, out, l1_root, parameters)?;
    cat.transaction(|tx| {
        for e in &ready {
            cat.put(tx, e, Some(run))?;
        }
        Ok(())
    })?;
    report.reconciled = super::reconcile(&cat, out, Some(run))?;
    cat.transaction(|tx| cat.gc(tx))?;
    cat.finish_run(run, report.folded, Some(&report.reconciled))?;
    Ok(report)
}
