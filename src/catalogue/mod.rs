//! The catalogue: `<out>/catalogue.sqlite`, an index of every product, dynamic-
//! offset product and table of an output tree, their inputs and the edges between
//! them (docs/provenance.md). It is derived data: every row can be rebuilt from
//! the records embedded in the files (`rebuild`), and a run starts by reconciling
//! the catalogue with the tree (`reconcile`).

pub mod audit;
pub mod diff;
mod dump;
pub mod fragment;
mod known;
pub mod layout;
mod runs;
mod scan;
mod session;
pub mod shard;
pub mod stale;

pub use known::{BlockMemo, Known, Screened};
pub use scan::{rebuild, reconcile, refresh, ReconcileReport};
pub use session::Session;

use crate::io::IoError;
use crate::provenance::{self, ProvenanceError, Record};
use layout::{FileKind, OutFile, Root};
use rusqlite::{params, Connection, OptionalExtension};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// File name of the catalogue in the output root.
pub const FILE_NAME: &str = "catalogue.sqlite";
/// Bumped when the tables change; an older catalogue is rebuilt, not migrated.
pub const SCHEMA_VERSION: &str = "1";

#[derive(Debug, thiserror::Error)]
pub enum CatalogueError {
    #[error("{}: SQLite: {source}; fix: `fgmcal catalogue rebuild --out <out>` recreates the catalogue from the products", path.display())]
    Sql {
        path: PathBuf,
        #[source]
        source: rusqlite::Error,
    },
    #[error("{}: catalogue schema version {found}, this fgmcal writes {SCHEMA_VERSION}; fix: `fgmcal catalogue rebuild --out <out>`", path.display())]
    Version { path: PathBuf, found: String },
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Provenance(#[from] ProvenanceError),
    #[error("{}: {what}", path.display())]
    File { path: PathBuf, what: String },
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs(
  id INTEGER PRIMARY KEY,
  kind TEXT NOT NULL,
  started TEXT NOT NULL,
  finished TEXT,
  l1_root TEXT,
  out_root TEXT NOT NULL,
  software_version TEXT NOT NULL,
  software_revision TEXT NOT NULL,
  command_line TEXT NOT NULL,
  parameters_sha256 TEXT,
  registered INTEGER NOT NULL DEFAULT 0,
  reconciled TEXT);
CREATE TABLE IF NOT EXISTS products(
  id INTEGER PRIMARY KEY,
  path TEXT NOT NULL UNIQUE,
  kind TEXT NOT NULL,
  format TEXT NOT NULL,
  sc TEXT NOT NULL,
  instrument TEXT NOT NULL,
  day TEXT,
  orbit INTEGER,
  version TEXT NOT NULL,
  current INTEGER NOT NULL,
  data_sha256 TEXT,
  file_sha256 TEXT NOT NULL,
  size INTEGER NOT NULL,
  mtime_ns INTEGER NOT NULL,
  record TEXT NOT NULL,
  software_version TEXT NOT NULL,
  software_revision TEXT NOT NULL,
  parameters_sha256 TEXT NOT NULL,
  generation_time TEXT,
  run INTEGER);
CREATE TABLE IF NOT EXISTS inputs(
  id INTEGER PRIMARY KEY,
  root TEXT NOT NULL,
  path TEXT NOT NULL,
  sha256 TEXT NOT NULL,
  size INTEGER,
  data_version TEXT,
  UNIQUE(root, path, sha256));
CREATE TABLE IF NOT EXISTS tables(
  id INTEGER PRIMARY KEY,
  table_id TEXT NOT NULL,
  version TEXT NOT NULL,
  kind TEXT NOT NULL,
  path TEXT NOT NULL,
  sha256 TEXT NOT NULL,
  present INTEGER NOT NULL,
  size INTEGER,
  mtime_ns INTEGER,
  header TEXT,
  UNIQUE(path, sha256));
CREATE TABLE IF NOT EXISTS edges(
  kind TEXT NOT NULL CHECK(kind IN ('input', 'table', 'parent')),
  src INTEGER NOT NULL,
  dst INTEGER NOT NULL,
  PRIMARY KEY(kind, src, dst));
CREATE INDEX IF NOT EXISTS edges_dst ON edges(kind, dst);
CREATE INDEX IF NOT EXISTS tables_id ON tables(table_id, version);
";

/// An open catalogue. The connection is shared by the writer threads.
pub struct Catalogue {
    path: PathBuf,
    conn: Mutex<Connection>,
}

/// A product row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProductRow {
    #[serde(skip)]
    pub id: i64,
    pub path: String,
    pub kind: String,
    pub format: String,
    pub sc: String,
    pub instrument: String,
    pub day: Option<String>,
    pub orbit: Option<i64>,
    pub version: String,
    pub current: bool,
    pub data_sha256: Option<String>,
    pub file_sha256: String,
    pub size: i64,
    pub software_version: String,
    pub software_revision: String,
    pub parameters_sha256: String,
    pub generation_time: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct InputRow {
    pub root: String,
    pub path: String,
    pub sha256: String,
    pub size: Option<i64>,
    pub data_version: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct TableRow {
    #[serde(skip)]
    pub id: i64,
    pub table_id: String,
    pub version: String,
    pub kind: String,
    pub path: String,
    pub sha256: String,
    pub present: bool,
}

impl TableRow {
    /// The row from the columns `id, table_id, version, kind, path, sha256, present`
    /// of a query, starting at column `at`.
    pub(crate) fn from_row(r: &rusqlite::Row, at: usize) -> rusqlite::Result<TableRow> {
        Ok(TableRow {
            id: r.get(at)?,
            table_id: r.get(at + 1)?,
            version: r.get(at + 2)?,
            kind: r.get(at + 3)?,
            path: r.get(at + 4)?,
            sha256: r.get(at + 5)?,
            present: r.get(at + 6)?,
        })
    }
}

/// Everything a catalogue says, by natural keys (no row ids, no runs): two
/// catalogues of one tree compare equal.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Dump {
    pub products: Vec<(ProductRow, String)>,
    pub inputs: Vec<InputRow>,
    pub tables: Vec<TableRow>,
    /// (kind, source key, destination key).
    pub edges: Vec<(String, String, String)>,
}

/// What a file says about itself, read before the transaction.
pub(crate) struct Entry {
    pub file: OutFile,
    pub sha256: String,
    pub size: u64,
    pub mtime_ns: i64,
    pub body: EntryBody,
}

pub(crate) enum EntryBody {
    Product {
        record: Box<Record>,
        text: String,
    },
    Table {
        table_id: String,
        kind: String,
        header: String,
        parents: Vec<(String, String)>,
    },
}

/// Now, UTC, as the runs table writes its times (millisecond ISO 8601, so that
/// two times compare as strings: [`Catalogue::runs_since`]).
pub fn utc_now() -> String {
    chrono::Utc::now()
        .format("%Y-%m-%dT%H:%M:%S%.3fZ")
        .to_string()
}

/// The file name of a relative path.
fn content_name(rel: &str) -> Option<&str> {
    rel.rsplit('/').next()
}

pub(crate) fn mtime_ns(m: &std::fs::Metadata) -> i64 {
    m.modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos() as i64)
}

/// Read what the catalogue needs from `content` (the file itself, or the
/// temporary file about to become it).
pub(crate) fn read_entry(content: &Path, file: OutFile) -> Result<Entry, CatalogueError> {
    let meta = std::fs::metadata(content).map_err(|e| IoError::io(content, e))?;
    let (sha256, size) = provenance::hash_file(content).map_err(|e| IoError::io(content, e))?;
    let body = match &file.kind {
        FileKind::Table => {
            let bytes = std::fs::read(content).map_err(|e| IoError::io(content, e))?;
            let text = String::from_utf8_lossy(&bytes);
            let header = crate::io::calcsv::header(&text);
            let get = |k: &str| header.iter().find(|(a, _)| a == k).map(|(_, v)| v.clone());
            let parents = provenance::table_parents(&get("parents").unwrap_or_default())
                .map_err(|e| e.in_file(content))?;
            EntryBody::Table {
                table_id: content_name(&file.rel)
                    .and_then(crate::io::calstore::table_id_of)
                    .map_or_else(
                        || format!("{}_{}_cal", file.sc, file.instrument),
                        String::from,
                    ),
                kind: get("kind").unwrap_or_default(),
                header: serde_json::to_string(&header).unwrap_or_default(),
                parents,
            }
        }
        _ => {
            let text = crate::io::dataset::read_global_text(content, "fgmcal_provenance")
                .ok_or_else(|| ProvenanceError::NoRecord {
                    path: content.to_path_buf(),
                })?;
            let record = provenance::parse_record(&text).map_err(|e| e.in_file(content))?;
            EntryBody::Product {
                record: Box::new(record),
                text,
            }
        }
    };
    Ok(Entry {
        file,
        sha256,
        size,
        mtime_ns: mtime_ns(&meta),
        body,
    })
}

impl Catalogue {
    /// Open (creating it if need be) the catalogue at `path`.
    pub fn open(path: &Path) -> Result<Catalogue, CatalogueError> {
        let sql = |e| CatalogueError::Sql {
            path: path.to_path_buf(),
            source: e,
        };
        let conn = Connection::open(path).map_err(sql)?;
        conn.busy_timeout(std::time::Duration::from_secs(30))
            .map_err(sql)?;
        // FULL: a committed row survives a power cut, as the renamed file does.
        conn.execute_batch("PRAGMA journal_mode=DELETE; PRAGMA synchronous=FULL;")
            .map_err(sql)?;
        conn.execute_batch(SCHEMA).map_err(sql)?;
        conn.execute_batch(known::SCHEMA).map_err(sql)?;
        // Insert-or-keep, then read: two processes creating one catalogue at once
        // (the workers of `reprocess --jobs N` on a fresh tree) must not race a
        // check and an insert.
        conn.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES('schema_version', ?1)",
            [SCHEMA_VERSION],
        )
        .map_err(sql)?;
        Catalogue::checked(path, conn)
    }

    /// The catalogue on `conn`, if its schema version is this build's.
    fn checked(path: &Path, conn: Connection) -> Result<Catalogue, CatalogueError> {
        let v: String = conn
            .query_row(
                "SELECT value FROM meta WHERE key='schema_version'",
                [],
                |r| r.get(0),
            )
            .map_err(|e| CatalogueError::Sql {
                path: path.to_path_buf(),
                source: e,
            })?;
        if v != SCHEMA_VERSION {
            return Err(CatalogueError::Version {
                path: path.to_path_buf(),
                found: v,
            });
        }
        Ok(Catalogue {
            path: path.to_path_buf(),
            conn: Mutex::new(conn),
        })
    }

    /// Open an existing catalogue for reading only (a dry run changes nothing).
    pub fn open_read_only(path: &Path) -> Result<Catalogue, CatalogueError> {
        let sql = |e| CatalogueError::Sql {
            path: path.to_path_buf(),
            source: e,
        };
        let conn = Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .map_err(sql)?;
        conn.busy_timeout(std::time::Duration::from_secs(30))
            .map_err(sql)?;
        Catalogue::checked(path, conn)
    }

    /// Open the catalogue of an output tree if it exists (never creates one).
    pub fn open_existing(out: &Path) -> Result<Option<Catalogue>, CatalogueError> {
        let p = out.join(FILE_NAME);
        if p.exists() {
            Catalogue::open(&p).map(Some)
        } else {
            Ok(None)
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub(crate) fn sql(&self, e: rusqlite::Error) -> CatalogueError {
        CatalogueError::Sql {
            path: self.path.clone(),
            source: e,
        }
    }

    pub(crate) fn lock(&self) -> std::sync::MutexGuard<'_, Connection> {
        // A writer thread that panicked leaves SQLite consistent (its transaction
        // rolls back on drop), so a poisoned lock is still usable.
        self.conn.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Run `f` inside one transaction: committed if it returns Ok, rolled back
    /// otherwise.
    pub(crate) fn transaction<T>(
        &self,
        f: impl FnOnce(&rusqlite::Transaction) -> Result<T, CatalogueError>,
    ) -> Result<T, CatalogueError> {
        let mut c = self.lock();
        // IMMEDIATE takes the write lock at BEGIN, waiting under the busy timeout: a
        // deferred transaction that reads first fails at once with "database is
        // locked" when another process (a worker of the same run) writes meanwhile.
        let tx = c
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
            .map_err(|e| self.sql(e))?;
        let v = f(&tx)?;
        tx.commit().map_err(|e| self.sql(e))?;
        Ok(v)
    }

    /// Insert or replace the rows of one file (inside the caller's transaction).
    pub(crate) fn put(
        &self,
        tx: &rusqlite::Transaction,
        e: &Entry,
        run: Option<i64>,
    ) -> Result<(), CatalogueError> {
        let sql = |x| self.sql(x);
        match &e.body {
            EntryBody::Product { record, text } => {
                let (format, day, orbit) = match &e.file.kind {
                    FileKind::Product { format, day, .. } => {
                        (format.clone(), Some(day.clone()), None)
                    }
                    FileKind::Offsets { orbit } => ("nc".to_string(), None, Some(*orbit)),
                    FileKind::Table => {
                        return Err(CatalogueError::File {
                            path: PathBuf::from(&e.file.rel),
                            what: "a table file cannot carry a product record".into(),
                        })
                    }
                };
                self.delete_product(tx, &e.file.rel)?;
                tx.execute(
                    "INSERT INTO products(path, kind, format, sc, instrument, day, orbit, version, current,
                       data_sha256, file_sha256, size, mtime_ns, record, software_version, software_revision,
                       parameters_sha256, generation_time, run)
                     VALUES(?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11,?12,?13,?14,?15,?16,?17,?18,?19)",
                    params![
                        e.file.rel,
                        e.file.kind_name(),
                        format,
                        e.file.sc,
                        e.file.instrument,
                        day,
                        orbit,
                        e.file.version,
                        e.file.current,
                        (!record.data_sha256.is_empty()).then_some(&record.data_sha256),
                        e.sha256,
                        e.size as i64,
                        e.mtime_ns,
                        text,
                        record.software.version,
                        record.software.revision,
                        record.parameters_sha256(),
                        (!record.generation_time.is_empty()).then_some(&record.generation_time),
                        run,
                    ],
                )
                .map_err(sql)?;
                let pid = tx.last_insert_rowid();
                for i in record.inputs.iter().chain(record.prior.iter()) {
                    let iid =
                        put_input(tx, &i.path, &i.sha256, Some(i.size), Some(&i.data_version))
                            .map_err(sql)?;
                    edge(tx, "input", pid, iid).map_err(sql)?;
                }
                for t in &record.tables {
                    let (tid, _) = t.id.split_once('@').unwrap_or((&t.id, ""));
                    let trow = put_table(tx, tid, &t.version, &t.kind, &t.path, &t.sha256, None)
                        .map_err(sql)?;
                    edge(tx, "table", pid, trow).map_err(sql)?;
                    for p in &t.parents {
                        let iid =
                            put_input(tx, &p.path, &p.sha256, Some(p.size), Some(&p.data_version))
                                .map_err(sql)?;
                        edge(tx, "parent", trow, iid).map_err(sql)?;
                    }
                }
            }
            EntryBody::Table {
                table_id,
                kind,
                header,
                parents,
            } => {
                // A file rewritten in place (tables never are, but a damaged one
                // may be): the old content is no longer present.
                tx.execute(
                    "UPDATE tables SET present=0, size=NULL, mtime_ns=NULL, header=NULL WHERE path=?1 AND sha256<>?2",
                    params![e.file.rel, e.sha256],
                )
                .map_err(sql)?;
                let trow = put_table(
                    tx,
                    table_id,
                    &e.file.version,
                    kind,
                    &e.file.rel,
                    &e.sha256,
                    Some((e.size as i64, e.mtime_ns, header.as_str())),
                )
                .map_err(sql)?;
                for (p, sha) in parents {
                    let iid = put_input(tx, p, sha, None, None).map_err(sql)?;
                    edge(tx, "parent", trow, iid).map_err(sql)?;
                }
            }
        }
        Ok(())
    }

    /// Delete the product row at `rel` with the edges it is the source of, if
    /// there is one (inside the caller's transaction).
    fn delete_product(&self, tx: &rusqlite::Transaction, rel: &str) -> Result<(), CatalogueError> {
        let sql = |x| self.sql(x);
        if let Some(id) = tx
            .query_row("SELECT id FROM products WHERE path=?1", [rel], |r| {
                r.get::<_, i64>(0)
            })
            .optional()
            .map_err(sql)?
        {
            tx.execute(
                "DELETE FROM edges WHERE kind IN ('input','table') AND src=?1",
                [id],
            )
            .map_err(sql)?;
            tx.execute("DELETE FROM products WHERE id=?1", [id])
                .map_err(sql)?;
        }
        Ok(())
    }

    /// Remove every row of a file that is gone (inside the caller's transaction).
    pub(crate) fn forget(
        &self,
        tx: &rusqlite::Transaction,
        rel: &str,
    ) -> Result<(), CatalogueError> {
        let sql = |x| self.sql(x);
        self.delete_product(tx, rel)?;
        tx.execute(
            "UPDATE tables SET present=0, size=NULL, mtime_ns=NULL, header=NULL WHERE path=?1",
            [rel],
        )
        .map_err(sql)?;
        Ok(())
    }

    /// Drop inputs and absent tables no edge reaches any more.
    pub(crate) fn gc(&self, tx: &rusqlite::Transaction) -> Result<(), CatalogueError> {
        tx.execute_batch(
            "DELETE FROM tables WHERE present=0 AND id NOT IN (SELECT dst FROM edges WHERE kind='table');
             DELETE FROM edges WHERE kind='parent' AND src NOT IN (SELECT id FROM tables);
             DELETE FROM inputs WHERE id NOT IN (SELECT dst FROM edges WHERE kind IN ('input','parent'));",
        )
        .map_err(|e| self.sql(e))
    }

    /// Size and mtime of every product and present table row, by path.
    pub(crate) fn stamps(
        &self,
    ) -> Result<std::collections::BTreeMap<String, (i64, i64)>, CatalogueError> {
        let c = self.lock();
        let mut m = std::collections::BTreeMap::new();
        for q in [
            "SELECT path, size, mtime_ns FROM products",
            "SELECT path, size, mtime_ns FROM tables WHERE present=1",
        ] {
            let mut st = c.prepare(q).map_err(|e| self.sql(e))?;
            let rows = st
                .query_map([], |r| Ok((r.get::<_, String>(0)?, (r.get(1)?, r.get(2)?))))
                .map_err(|e| self.sql(e))?;
            for r in rows {
                let (k, v) = r.map_err(|e| self.sql(e))?;
                m.insert(k, v);
            }
        }
        Ok(m)
    }

    /// A run row; returns its id.
    pub fn begin_run(
        &self,
        kind: &str,
        out: &Path,
        l1_root: Option<&Path>,
        parameters: Option<&serde_json::Value>,
    ) -> Result<i64, CatalogueError> {
        let sw = provenance::Software::this();
        let abs = |p: &Path| {
            std::path::absolute(p)
                .unwrap_or_else(|_| p.to_path_buf())
                .to_string_lossy()
                .into_owned()
        };
        let c = self.lock();
        c.execute(
            "INSERT INTO runs(kind, started, l1_root, out_root, software_version, software_revision, command_line, parameters_sha256)
             VALUES(?1,?2,?3,?4,?5,?6,?7,?8)",
            params![
                kind,
                utc_now(),
                l1_root.map(abs),
                abs(out),
                sw.version,
                sw.revision,
                // The process's own command line (products may record another).
                serde_json::to_string(&std::env::args().collect::<Vec<_>>()).unwrap_or_default(),
                parameters.map(provenance::parameters_sha256),
            ],
        )
        .map_err(|e| self.sql(e))?;
        Ok(c.last_insert_rowid())
    }

    pub fn finish_run(
        &self,
        run: i64,
        registered: usize,
        reconciled: Option<&ReconcileReport>,
    ) -> Result<(), CatalogueError> {
        let c = self.lock();
        c.execute(
            "UPDATE runs SET finished=?2, registered=?3, reconciled=?4 WHERE id=?1",
            params![
                run,
                utc_now(),
                registered as i64,
                reconciled.map(|r| serde_json::to_string(r).unwrap_or_default()),
            ],
        )
        .map_err(|e| self.sql(e))?;
        Ok(())
    }

    /// Seconds per file registered by the newest finished run that registered any:
    /// the rate `stale --cost` scales the plan by.
    pub fn seconds_per_file(&self) -> Result<Option<f64>, CatalogueError> {
        let c = self.lock();
        let row: Option<(String, String, i64)> = c
            .query_row(
                "SELECT started, finished, registered FROM runs
                 WHERE finished IS NOT NULL AND registered > 0 ORDER BY id DESC LIMIT 1",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()
            .map_err(|e| self.sql(e))?;
        let t = |s: &str| chrono::DateTime::parse_from_rfc3339(s).ok();
        Ok(row.and_then(|(a, b, n)| {
            let (a, b) = (t(&a)?, t(&b)?);
            Some((b - a).num_milliseconds() as f64 / 1e3 / n as f64)
        }))
    }

    /// The L1 root the newest run that knew one read from.
    pub fn last_l1_root(&self) -> Result<Option<PathBuf>, CatalogueError> {
        let c = self.lock();
        c.query_row(
            "SELECT l1_root FROM runs WHERE l1_root IS NOT NULL ORDER BY id DESC LIMIT 1",
            [],
            |r| r.get::<_, String>(0),
        )
        .optional()
        .map(|o| o.map(PathBuf::from))
        .map_err(|e| self.sql(e))
    }

    fn product_rows(
        &self,
        where_sql: &str,
        p: &[&dyn rusqlite::ToSql],
    ) -> Result<Vec<(ProductRow, String)>, CatalogueError> {
        let c = self.lock();
        let q = format!(
            "SELECT p.id, p.path, p.kind, p.format, p.sc, p.instrument, p.day, p.orbit, p.version, p.current,
                    p.data_sha256, p.file_sha256, p.size, p.software_version, p.software_revision,
                    p.parameters_sha256, p.generation_time, p.record
             FROM products p {where_sql} ORDER BY p.path"
        );
        let mut st = c.prepare(&q).map_err(|e| self.sql(e))?;
        let rows = st
            .query_map(p, |r| {
                Ok((
                    ProductRow {
                        id: r.get(0)?,
                        path: r.get(1)?,
                        kind: r.get(2)?,
                        format: r.get(3)?,
                        sc: r.get(4)?,
                        instrument: r.get(5)?,
                        day: r.get(6)?,
                        orbit: r.get(7)?,
                        version: r.get(8)?,
                        current: r.get(9)?,
                        data_sha256: r.get(10)?,
                        file_sha256: r.get(11)?,
                        size: r.get(12)?,
                        software_version: r.get(13)?,
                        software_revision: r.get(14)?,
                        parameters_sha256: r.get(15)?,
                        generation_time: r.get(16)?,
                    },
                    r.get::<_, String>(17)?,
                ))
            })
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }

    /// Every product row with its record text, by path.
    pub fn products(&self) -> Result<Vec<(ProductRow, String)>, CatalogueError> {
        self.product_rows("", &[])
    }

    /// The row of one product, by path relative to the output root.
    pub fn product(&self, rel: &str) -> Result<Option<(ProductRow, String)>, CatalogueError> {
        Ok(self
            .product_rows("WHERE p.path=?1", &[&rel])?
            .into_iter()
            .next())
    }

    /// Products made with table `table_id` (`<sc>_<inst>_cal`) at `version`.
    pub fn products_with_table(
        &self,
        table_id: &str,
        version: &str,
    ) -> Result<Vec<ProductRow>, CatalogueError> {
        Ok(self
            .product_rows(
                "JOIN edges e ON e.kind='table' AND e.src=p.id JOIN tables t ON t.id=e.dst
                 WHERE t.table_id=?1 AND t.version=?2",
                &[&table_id, &version],
            )?
            .into_iter()
            .map(|(p, _)| p)
            .collect())
    }

    /// Inputs of a product (L1 files, and the prior of an offsets product).
    pub fn inputs_of(&self, product: i64) -> Result<Vec<InputRow>, CatalogueError> {
        self.inputs_where(
            "JOIN edges e ON e.kind='input' AND e.dst=i.id WHERE e.src=?1",
            product,
        )
    }

    /// Parents of a table row.
    pub fn parents_of(&self, table: i64) -> Result<Vec<InputRow>, CatalogueError> {
        self.inputs_where(
            "JOIN edges e ON e.kind='parent' AND e.dst=i.id WHERE e.src=?1",
            table,
        )
    }

    fn inputs_where(&self, w: &str, id: i64) -> Result<Vec<InputRow>, CatalogueError> {
        let c = self.lock();
        let mut st = c
            .prepare(&format!(
                "SELECT i.root, i.path, i.sha256, i.size, i.data_version FROM inputs i {w} ORDER BY i.root, i.path, i.sha256"
            ))
            .map_err(|e| self.sql(e))?;
        let rows = st.query_map([id], input_row).map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }

    /// Tables a product was made with.
    pub fn tables_of(&self, product: i64) -> Result<Vec<TableRow>, CatalogueError> {
        self.tables_where(
            "JOIN edges e ON e.kind='table' AND e.dst=t.id WHERE e.src=?1",
            Some(product),
        )
    }

    /// Every table row.
    pub fn tables(&self) -> Result<Vec<TableRow>, CatalogueError> {
        self.tables_where("", None)
    }

    fn tables_where(&self, w: &str, id: Option<i64>) -> Result<Vec<TableRow>, CatalogueError> {
        let c = self.lock();
        let mut st = c
            .prepare(&format!(
                "SELECT t.id, t.table_id, t.version, t.kind, t.path, t.sha256, t.present FROM tables t {w}
                 ORDER BY t.table_id, t.path, t.sha256"
            ))
            .map_err(|e| self.sql(e))?;
        let map = |r: &rusqlite::Row| TableRow::from_row(r, 0);
        let rows: Result<Vec<_>, _> = match id {
            Some(i) => st.query_map([i], map).map_err(|e| self.sql(e))?.collect(),
            None => st.query_map([], map).map_err(|e| self.sql(e))?.collect(),
        };
        rows.map_err(|e| self.sql(e))
    }
}

fn put_input(
    tx: &rusqlite::Transaction,
    path: &str,
    sha: &str,
    size: Option<u64>,
    dv: Option<&str>,
) -> rusqlite::Result<i64> {
    // Table headers give no size or data version; a record that does fills them in,
    // whatever the order of registration.
    tx.execute(
        "INSERT INTO inputs(root, path, sha256, size, data_version) VALUES(?1,?2,?3,?4,?5)
         ON CONFLICT(root, path, sha256) DO UPDATE SET
           size=COALESCE(inputs.size, excluded.size), data_version=COALESCE(inputs.data_version, excluded.data_version)",
        params![Root::of(path).as_str(), path, sha, size.map(|s| s as i64), dv],
    )?;
    tx.query_row(
        "SELECT id FROM inputs WHERE root=?1 AND path=?2 AND sha256=?3",
        params![Root::of(path).as_str(), path, sha],
        |r| r.get(0),
    )
}

fn put_table(
    tx: &rusqlite::Transaction,
    table_id: &str,
    version: &str,
    kind: &str,
    path: &str,
    sha: &str,
    file: Option<(i64, i64, &str)>,
) -> rusqlite::Result<i64> {
    // A table named in a record is absent until its file is registered.
    tx.execute(
        "INSERT INTO tables(table_id, version, kind, path, sha256, present, size, mtime_ns, header)
         VALUES(?1,?2,?3,?4,?5,?6,?7,?8,?9)
         ON CONFLICT(path, sha256) DO UPDATE SET
           present=MAX(tables.present, excluded.present),
           size=COALESCE(excluded.size, tables.size),
           mtime_ns=COALESCE(excluded.mtime_ns, tables.mtime_ns),
           header=COALESCE(excluded.header, tables.header)",
        params![
            table_id,
            version,
            kind,
            path,
            sha,
            file.is_some(),
            file.map(|f| f.0),
            file.map(|f| f.1),
            file.map(|f| f.2),
        ],
    )?;
    tx.query_row(
        "SELECT id FROM tables WHERE path=?1 AND sha256=?2",
        params![path, sha],
        |r| r.get(0),
    )
}

fn edge(tx: &rusqlite::Transaction, kind: &str, src: i64, dst: i64) -> rusqlite::Result<()> {
    tx.execute(
        "INSERT OR IGNORE INTO edges(kind, src, dst) VALUES(?1,?2,?3)",
        params![kind, src, dst],
    )
    .map(|_| ())
}

/// An [`InputRow`] from `SELECT root, path, sha256, size, data_version`.
fn input_row(r: &rusqlite::Row) -> rusqlite::Result<InputRow> {
    Ok(InputRow {
        root: r.get(0)?,
        path: r.get(1)?,
        sha256: r.get(2)?,
        size: r.get(3)?,
        data_version: r.get(4)?,
    })
}
