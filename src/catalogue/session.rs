//! A run's catalogue: reconciled at the start, then every file the run commits
//! under the output root is registered in the transaction of its rename.

use super::layout::{classify, rel_string};
use super::{read_entry, reconcile, Catalogue, CatalogueError, ReconcileReport, FILE_NAME};
use crate::io::atomic::{self, CommitHook, HookGuard};
use crate::io::IoError;
use rusqlite::params;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

struct Hook {
    cat: Catalogue,
    out: PathBuf,
    /// The run's row, made at the first change so that a run that writes nothing
    /// leaves the catalogue file untouched too.
    run: Mutex<Option<i64>>,
    kind: String,
    l1_root: Option<PathBuf>,
    parameters: Option<serde_json::Value>,
    registered: AtomicUsize,
}

fn to_io(e: CatalogueError) -> IoError {
    match e {
        CatalogueError::Io(e) => e,
        e => IoError::Hook(Box::new(e)),
    }
}

impl Hook {
    fn run_id(&self) -> Result<i64, CatalogueError> {
        let mut r = self.run.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(id) = *r {
            return Ok(id);
        }
        let id = self.cat.begin_run(
            &self.kind,
            &self.out,
            self.l1_root.as_deref(),
            self.parameters.as_ref(),
        )?;
        *r = Some(id);
        Ok(id)
    }

    fn rel(&self, p: &Path) -> Option<String> {
        let abs = std::path::absolute(p).ok()?;
        rel_string(abs.strip_prefix(&self.out).ok()?)
    }
}

impl CommitHook for Hook {
    fn commit(
        &self,
        tmp: &Path,
        target: &Path,
        rename: &mut dyn FnMut() -> Result<(), IoError>,
    ) -> Result<(), IoError> {
        let Some(file) = self.rel(target).and_then(|r| classify(&r)) else {
            return rename();
        };
        // Hash and record are read from the finished temporary file, outside the
        // transaction; the row and the rename then commit together.
        let entry = read_entry(tmp, file).map_err(to_io)?;
        let run = self.run_id().map_err(to_io)?;
        self.cat
            .transaction(|tx| {
                self.cat.put(tx, &entry, Some(run))?;
                rename().map_err(CatalogueError::Io)
            })
            .map_err(to_io)?;
        self.registered.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn moved(
        &self,
        from: &Path,
        to: &Path,
        rename: &mut dyn FnMut() -> Result<(), IoError>,
    ) -> Result<(), IoError> {
        let (Some(a), Some(b)) = (self.rel(from), self.rel(to).and_then(|r| classify(&r))) else {
            return rename();
        };
        // A product the catalogue missed is registered under its new path.
        let missing = {
            let c = self.cat.lock();
            let n: i64 = c
                .query_row("SELECT COUNT(*) FROM products WHERE path=?1", [&a], |r| {
                    r.get(0)
                })
                .map_err(|e| to_io(self.cat.sql(e)))?;
            n == 0
        };
        let entry = if missing {
            match read_entry(from, b.clone()) {
                Ok(e) => Some(e),
                // A damaged file (cut short, no record) was never a product of the
                // catalogue: it moves to superseded/ unregistered, as reconcile left it.
                Err(_) => return rename(),
            }
        } else {
            None
        };
        let run = self.run_id().map_err(to_io)?;
        self.cat
            .transaction(|tx| {
                match &entry {
                    Some(e) => self.cat.put(tx, e, Some(run))?,
                    None => {
                        tx.execute("DELETE FROM products WHERE path=?1", [&b.rel])
                            .map_err(|e| self.cat.sql(e))?;
                        tx.execute(
                            "UPDATE products SET path=?2, current=?3 WHERE path=?1",
                            params![a, b.rel, b.current],
                        )
                        .map_err(|e| self.cat.sql(e))?;
                    }
                }
                rename().map_err(CatalogueError::Io)
            })
            .map_err(to_io)
    }
}

/// The catalogue of one run. Dropping it (or `finish`) closes the run's row.
pub struct Session {
    hook: Arc<Hook>,
    guard: Option<HookGuard>,
    /// What the reconciliation at the start changed.
    pub reconciled: ReconcileReport,
}

impl Session {
    /// Open `<out>/catalogue.sqlite` (an older schema is rebuilt), reconcile it
    /// with the tree, and register every later commit under `out`. The caller
    /// holds the output tree's lock.
    pub fn start(
        out: &Path,
        l1_root: Option<&Path>,
        parameters: Option<&serde_json::Value>,
        kind: &str,
    ) -> Result<Session, CatalogueError> {
        Self::open_session(out, l1_root, parameters, kind, true)
    }

    /// As [`Session::start`] without the reconciliation: for a worker process of a
    /// run whose parent reconciled and holds the lock (other workers write at the
    /// same time; SQLite's locking orders their transactions).
    pub fn join(
        out: &Path,
        l1_root: Option<&Path>,
        parameters: Option<&serde_json::Value>,
        kind: &str,
    ) -> Result<Session, CatalogueError> {
        Self::open_session(out, l1_root, parameters, kind, false)
    }

    fn open_session(
        out: &Path,
        l1_root: Option<&Path>,
        parameters: Option<&serde_json::Value>,
        kind: &str,
        reconcile_first: bool,
    ) -> Result<Session, CatalogueError> {
        let path = out.join(FILE_NAME);
        let cat = super::scan::open_or_rebuild(out, l1_root)?;
        // Rows the reconciliation adds were not written by this run: no run id.
        let reconciled = if reconcile_first {
            reconcile(&cat, out, None)?
        } else {
            ReconcileReport::default()
        };
        if reconciled.changed() {
            tracing::warn!(
                "{}: reconciled with the tree: {} added, {} updated, {} removed",
                path.display(),
                reconciled.added.len(),
                reconciled.updated.len(),
                reconciled.removed.len()
            );
        }
        let out_abs = std::path::absolute(out).map_err(|e| IoError::io(out, e))?;
        let hook = Arc::new(Hook {
            cat,
            out: out_abs,
            run: Mutex::new(None),
            kind: kind.to_string(),
            l1_root: l1_root.map(|p| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())),
            parameters: parameters.cloned(),
            registered: AtomicUsize::new(0),
        });
        if reconciled.changed() {
            // Recorded with the run, so a reconciliation is never silent.
            hook.run_id()?;
        }
        let guard = atomic::register_hook(out, hook.clone());
        Ok(Session {
            hook,
            guard: Some(guard),
            reconciled,
        })
    }

    /// Stop registering, drop orphan rows and close the run's row.
    pub fn finish(mut self) -> Result<(), CatalogueError> {
        self.close()
    }

    fn close(&mut self) -> Result<(), CatalogueError> {
        if self.guard.take().is_none() {
            return Ok(());
        }
        let h = &self.hook;
        let run = *h.run.lock().unwrap_or_else(|p| p.into_inner());
        let Some(run) = run else {
            return Ok(());
        };
        h.cat.transaction(|tx| h.cat.gc(tx))?;
        h.cat.finish_run(
            run,
            h.registered.load(Ordering::Relaxed),
            Some(&self.reconciled),
        )
    }

    pub fn catalogue(&self) -> &Catalogue {
        &self.hook.cat
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        if let Err(e) = self.close() {
            tracing::warn!("catalogue: closing the run: {e}");
        }
    }
}
