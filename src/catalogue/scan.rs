//! Reconciling the catalogue with the tree, and rebuilding it from the tree alone.

use super::layout::{classify, rel_string};
use super::{mtime_ns, read_entry, Catalogue, CatalogueError, Entry, FILE_NAME};
use crate::io::IoError;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// What a reconciliation changed, by path relative to the output root.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ReconcileReport {
    /// Files of the tree the catalogue knows (products, offsets, tables).
    pub files: usize,
    /// On disk, not in the catalogue: registered from their embedded records.
    pub added: Vec<String>,
    /// In the catalogue with another size or mtime: registered again.
    pub updated: Vec<String>,
    /// In the catalogue, gone from disk: rows removed.
    pub removed: Vec<String>,
    /// On disk but without a readable record: left out, with the reason.
    pub unreadable: Vec<String>,
}

impl ReconcileReport {
    pub fn changed(&self) -> bool {
        !(self.added.is_empty() && self.updated.is_empty() && self.removed.is_empty())
    }
}

/// Every file under `out` with its path relative to it, sorted as strings. A missing tree
/// is empty; an entry that cannot be read is an error, not a file left out.
fn walk(out: &Path) -> Result<Vec<(String, PathBuf)>, IoError> {
    let mut files = Vec::new();
    for e in walkdir::WalkDir::new(out) {
        let e = match e {
            Ok(e) => e,
            Err(e)
                if e.depth() == 0
                    && e.io_error().map(|x| x.kind()) == Some(std::io::ErrorKind::NotFound) =>
            {
                return Ok(files)
            }
            Err(e) => {
                let at = e.path().unwrap_or(out).to_path_buf();
                return Err(IoError::io(&at, e.into()));
            }
        };
        if e.file_type().is_file() {
            if let Some(rel) = e.path().strip_prefix(out).ok().and_then(rel_string) {
                files.push((rel, e.into_path()));
            }
        }
    }
    // By relative path as a string: the order the rows are registered in.
    files.sort();
    Ok(files)
}

/// Make the catalogue agree with the files under `out`: files missing from it are
/// registered from their embedded records, rows whose file is gone are removed,
/// files whose size or mtime changed are registered again. Only changed files are
/// read, so a consistent catalogue costs one `stat` per file.
pub fn reconcile(
    cat: &Catalogue,
    out: &Path,
    run: Option<i64>,
) -> Result<ReconcileReport, CatalogueError> {
    let known = cat.stamps()?;
    let files = walk(out)?;
    let mut report = ReconcileReport::default();
    let mut seen = BTreeSet::new();
    let mut todo = Vec::new();
    for (rel, abs) in files {
        let Some(f) = classify(&rel) else {
            continue;
        };
        report.files += 1;
        seen.insert(rel.clone());
        let m = std::fs::metadata(&abs).map_err(|e| IoError::io(&abs, e))?;
        let stamp = (m.len() as i64, mtime_ns(&m));
        match known.get(&rel) {
            Some(s) if *s == stamp => {}
            Some(_) => {
                report.updated.push(rel.clone());
                todo.push((abs, f));
            }
            None => {
                report.added.push(rel.clone());
                todo.push((abs, f));
            }
        }
    }
    let entries: Vec<(String, Result<Entry, CatalogueError>)> = todo
        .into_par_iter()
        .map(|(abs, f)| (f.rel.clone(), read_entry(&abs, f)))
        .collect();
    report.removed = known
        .keys()
        .filter(|k| !seen.contains(*k))
        .cloned()
        .collect();
    if entries.is_empty() && report.removed.is_empty() {
        // Nothing to change: the catalogue file is not written at all.
        return Ok(report);
    }
    cat.transaction(|tx| {
        for (rel, e) in &entries {
            match e {
                Ok(e) => cat.put(tx, e, run)?,
                Err(x) => {
                    // Not a file fgmcal can vouch for; audit names it.
                    cat.forget(tx, rel)?;
                    report.unreadable.push(format!("{rel}: {x}"));
                }
            }
        }
        for rel in &report.removed {
            cat.forget(tx, rel)?;
        }
        cat.gc(tx)
    })?;
    report.added.retain(|r| {
        !report
            .unreadable
            .iter()
            .any(|u| u.starts_with(&format!("{r}: ")))
    });
    report.updated.retain(|r| {
        !report
            .unreadable
            .iter()
            .any(|u| u.starts_with(&format!("{r}: ")))
    });
    Ok(report)
}

/// Rebuild `<out>/catalogue.sqlite` from the embedded records alone: a new
/// catalogue is filled under a temporary name and renamed over the old one.
/// The caller holds the output tree's lock.
pub fn rebuild(out: &Path, l1_root: Option<&Path>) -> Result<ReconcileReport, CatalogueError> {
    let target = out.join(FILE_NAME);
    let tmp = out.join(crate::io::atomic::temp_name(FILE_NAME));
    let _ = std::fs::remove_file(&tmp);
    let report = (|| {
        let cat = Catalogue::open(&tmp)?;
        // The run history is not in the files: kept from the old catalogue where
        // it can be read (it tells `audit` the L1 root).
        if target.is_file() {
            if let Err(e) = copy_runs(&cat, &target) {
                tracing::warn!("{}: run history not kept: {e}", target.display());
            }
        }
        let run = cat.begin_run("rebuild", out, l1_root, None)?;
        let r = reconcile(&cat, out, Some(run))?;
        cat.finish_run(run, r.added.len(), Some(&r))?;
        Ok::<_, CatalogueError>(r)
    })();
    let report = match report {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    // A journal left beside the old catalogue by a crash would be played back
    // into the new one.
    let journal = out.join(format!("{FILE_NAME}-journal"));
    match std::fs::remove_file(&journal) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(IoError::io(&journal, e).into()),
    }
    std::fs::rename(&tmp, &target).map_err(|e| IoError::io(&target, e))?;
    Ok(report)
}

/// Open the catalogue of `out` (creating or rebuilding it if need be) and
/// reconcile it with the tree, outside any run. The caller holds the tree's lock.
pub fn refresh(out: &Path) -> Result<(Catalogue, ReconcileReport), CatalogueError> {
    let cat = open_or_rebuild(out, None)?;
    let r = reconcile(&cat, out, None)?;
    Ok((cat, r))
}

fn copy_runs(cat: &Catalogue, old: &Path) -> Result<(), CatalogueError> {
    let c = cat.lock();
    c.execute("ATTACH DATABASE ?1 AS old", [old.to_string_lossy()])
        .map_err(|e| cat.sql(e))?;
    let r = c.execute_batch(
        "INSERT INTO runs SELECT * FROM old.runs WHERE (SELECT value FROM old.meta WHERE key='schema_version')='1'",
    );
    let d = c.execute_batch("DETACH DATABASE old");
    r.and(d).map_err(|e| cat.sql(e))
}

/// `<out>/catalogue.sqlite`, rebuilt from the tree first (the L1 under `l1_root`)
/// where it has an older schema.
pub(crate) fn open_or_rebuild(
    out: &Path,
    l1_root: Option<&Path>,
) -> Result<Catalogue, CatalogueError> {
    let path = out.join(FILE_NAME);
    match Catalogue::open(&path) {
        Err(CatalogueError::Version { .. }) => {
            tracing::warn!("{}: older catalogue schema, rebuilding", path.display());
            rebuild(out, l1_root)?;
            Catalogue::open(&path)
        }
        r => r,
    }
}
