//! Shards: a cluster run's catalogue, made in pieces on many nodes and attached
//! at the end (docs/cluster.md).
//!
//! A shard is a catalogue of the same schema in its own SQLite file under the run's
//! directory, written by one process (a merge or reconcile task) to a temporary name
//! and renamed into place; no lock is taken on it (SQLite's locking is not reliable
//! on the shared filesystems of a cluster, and nobody else opens it until it is
//! renamed). A merge task puts the entries of its tasks' fragments into its shard; a
//! reconcile task lists one directory of the tree and keeps the listing, with the
//! entries of the files that neither the catalogue nor the shards know as they are.
//!
//! The fold ([`attach`]) copies the shards into `<out>/catalogue.sqlite` with SQL
//! over the attached files: no fragment or product is read, no directory listed.

use super::fragment::{to_entry, FragmentEntry};
use super::layout::classify;
use super::{mtime_ns, read_entry, Catalogue, CatalogueError, Entry, ReconcileReport};
use crate::io::atomic::AtomicPath;
use crate::io::IoError;
use rayon::prelude::*;
use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The tables a shard has beyond a catalogue's.
const SHARD_SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS shard_meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS shard_listing(path TEXT PRIMARY KEY, size INTEGER NOT NULL, mtime_ns INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS shard_prefixes(prefix TEXT PRIMARY KEY);
";

/// `path` as an SQLite URI without locking (`nolock=1`): a shard has one writer,
/// then only readers.
fn uri(path: &Path) -> String {
    let mut s = String::from("file:");
    for b in path.to_string_lossy().bytes() {
        match b {
            b'?' | b'#' | b'%' => s.push_str(&format!("%{b:02X}")),
            _ => s.push(b as char),
        }
    }
    s.push_str("?nolock=1");
    s
}

/// What a shard holds.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct ShardCounts {
    /// Entries put: from the fragments, and read again (their file had changed).
    pub entries: usize,
    pub reread: usize,
    /// Files listed (a reconcile task's).
    pub listed: usize,
}

/// A shard being written; renamed into place by [`ShardWriter::commit`].
pub struct ShardWriter {
    cat: Catalogue,
    tmp: AtomicPath,
    counts: ShardCounts,
}

impl ShardWriter {
    /// A new shard for `target` (any older one there stays until the commit).
    pub fn create(target: &Path) -> Result<ShardWriter, CatalogueError> {
        let tmp = AtomicPath::new(target)?;
        let _ = std::fs::remove_file(tmp.path());
        let p = tmp.path().to_path_buf();
        let sql = |e| CatalogueError::Sql {
            path: p.clone(),
            source: e,
        };
        let conn = Connection::open_with_flags(
            uri(&p),
            OpenFlags::SQLITE_OPEN_READ_WRITE
                | OpenFlags::SQLITE_OPEN_CREATE
                | OpenFlags::SQLITE_OPEN_URI,
        )
        .map_err(sql)?;
        // Written once, to a temporary name: no journal (a crash leaves a temporary
        // file the fold sweeps), no sync but the one before the rename.
        conn.execute_batch("PRAGMA journal_mode=OFF; PRAGMA synchronous=OFF;")
            .map_err(sql)?;
        conn.execute_batch(super::SCHEMA).map_err(sql)?;
        conn.execute_batch(SHARD_SCHEMA).map_err(sql)?;
        conn.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES('schema_version', ?1)",
            [super::SCHEMA_VERSION],
        )
        .map_err(sql)?;
        let cat = Catalogue::checked(&p, conn)?;
        Ok(ShardWriter {
            cat,
            tmp,
            counts: ShardCounts::default(),
        })
    }

    /// Put the entries of fragments (files under `out`); an entry whose file has
    /// another size or mtime now is read again from the file. `pause`: a test's
    /// fault injection, slept after each entry.
    pub fn put_fragments(
        &mut self,
        out: &Path,
        entries: &[FragmentEntry],
        pause: Option<Duration>,
    ) -> Result<(), CatalogueError> {
        let mut ready = Vec::with_capacity(entries.len());
        for f in entries {
            match to_entry(out, f)? {
                Some(e) => ready.push(e),
                None => {
                    self.counts.reread += 1;
                    let file = classify(&f.path).ok_or_else(|| CatalogueError::File {
                        path: out.join(&f.path),
                        what: "not a file of the output layout".into(),
                    })?;
                    ready.push(read_entry(&out.join(&f.path), file)?);
                }
            }
        }
        self.put(&ready, pause)
    }

    fn put(&mut self, ready: &[Entry], pause: Option<Duration>) -> Result<(), CatalogueError> {
        self.counts.entries += ready.len();
        self.cat.transaction(|tx| {
            for e in ready {
                self.cat.put(tx, e, None)?;
                if let Some(d) = pause {
                    std::thread::sleep(d);
                }
            }
            Ok(())
        })
    }

    /// Keep the listing of the tree under `prefixes` (`<sc>/<name>/` and the same
    /// under `superseded/`): (path, size, mtime_ns) of every file of the layout.
    pub fn put_listing(
        &mut self,
        prefixes: &[String],
        files: &[(String, i64, i64)],
    ) -> Result<(), CatalogueError> {
        self.counts.listed += files.len();
        let sql = |e| self.cat.sql(e);
        self.cat.transaction(|tx| {
            for p in prefixes {
                tx.execute(
                    "INSERT OR IGNORE INTO shard_prefixes(prefix) VALUES(?1)",
                    [p],
                )
                .map_err(sql)?;
            }
            let mut st = tx
                .prepare(
                    "INSERT OR REPLACE INTO shard_listing(path, size, mtime_ns) VALUES(?1,?2,?3)",
                )
                .map_err(sql)?;
            for (p, s, m) in files {
                st.execute(params![p, s, m]).map_err(sql)?;
            }
            Ok(())
        })
    }

    /// Read the files `rels` (under `out`) and put their entries; those without a
    /// readable record are returned with the reason (left out, as a reconciliation
    /// leaves them).
    pub fn put_files(
        &mut self,
        out: &Path,
        rels: &[String],
    ) -> Result<Vec<String>, CatalogueError> {
        let read: Vec<(String, Result<Entry, CatalogueError>)> = rels
            .par_iter()
            .filter_map(|r| classify(r).map(|f| (r.clone(), read_entry(&out.join(r), f))))
            .collect();
        let mut ready = Vec::new();
        let mut bad = Vec::new();
        for (r, e) in read {
            match e {
                Ok(e) => ready.push(e),
                Err(x) => bad.push(format!("{r}: {x}")),
            }
        }
        self.put(&ready, None)?;
        Ok(bad)
    }

    pub fn set_meta(&self, key: &str, value: &str) -> Result<(), CatalogueError> {
        self.cat
            .lock()
            .execute(
                "INSERT OR REPLACE INTO shard_meta(key, value) VALUES(?1, ?2)",
                [key, value],
            )
            .map(|_| ())
            .map_err(|e| self.cat.sql(e))
    }

    /// Close the shard, flush it and rename it into place.
    pub fn commit(self) -> Result<ShardCounts, CatalogueError> {
        let ShardWriter { cat, tmp, counts } = self;
        drop(cat);
        tmp.commit()?;
        Ok(counts)
    }
}

fn open_ro(path: &Path) -> Result<Connection, CatalogueError> {
    Connection::open_with_flags(
        uri(path),
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_URI,
    )
    .map_err(|e| CatalogueError::Sql {
        path: path.to_path_buf(),
        source: e,
    })
}

/// A value a shard keeps (its task's part of the report).
pub fn meta(path: &Path, key: &str) -> Result<Option<String>, CatalogueError> {
    let c = open_ro(path)?;
    c.query_row("SELECT value FROM shard_meta WHERE key=?1", [key], |r| {
        r.get(0)
    })
    .optional()
    .map_err(|e| CatalogueError::Sql {
        path: path.to_path_buf(),
        source: e,
    })
}

/// (size, mtime_ns) by path of the products and present tables in the shard at
/// `path`, or in the catalogue of `out` (read-only, `None` where there is none), under
/// the path prefix `prefix` only.
pub fn stamps_under(
    path: &Path,
    prefix: &str,
) -> Result<BTreeMap<String, (i64, i64)>, CatalogueError> {
    let c = open_ro(path)?;
    let hi = prefix_end(prefix);
    let mut m = BTreeMap::new();
    let sql = |e| CatalogueError::Sql {
        path: path.to_path_buf(),
        source: e,
    };
    for q in [
        "SELECT path, size, mtime_ns FROM products WHERE path >= ?1 AND path < ?2",
        "SELECT path, size, mtime_ns FROM tables WHERE present=1 AND path >= ?1 AND path < ?2",
    ] {
        let mut st = c.prepare(q).map_err(sql)?;
        let rows = st
            .query_map([prefix, hi.as_str()], |r| {
                Ok((r.get::<_, String>(0)?, (r.get(1)?, r.get(2)?)))
            })
            .map_err(sql)?;
        for r in rows {
            let (k, v) = r.map_err(sql)?;
            m.insert(k, v);
        }
    }
    Ok(m)
}

/// The first string after every string that starts with `prefix` (which ends in `/`).
fn prefix_end(prefix: &str) -> String {
    match prefix.strip_suffix('/') {
        Some(p) => format!("{p}0"),
        None => format!("{prefix}\u{10FFFF}"),
    }
}

/// A listed file: path relative to the output root, size, mtime_ns.
pub type Listed = (String, i64, i64);

/// Every file of the output layout under `out/<prefix>` with its stamp, and the
/// temporary files found there (every writer has finished when this runs).
pub fn list_tree(out: &Path, prefix: &str) -> Result<(Vec<Listed>, Vec<PathBuf>), CatalogueError> {
    let root = out.join(prefix);
    let mut files = Vec::new();
    let mut temps = Vec::new();
    for e in walkdir::WalkDir::new(&root).sort_by_file_name() {
        let e = match e {
            Ok(e) => e,
            Err(e)
                if e.depth() == 0
                    && e.io_error().map(|x| x.kind()) == Some(std::io::ErrorKind::NotFound) =>
            {
                break
            }
            Err(e) => {
                let at = e.path().unwrap_or(&root).to_path_buf();
                return Err(IoError::io(&at, e.into()).into());
            }
        };
        if !e.file_type().is_file() {
            continue;
        }
        let name = e.file_name().to_string_lossy();
        if crate::io::atomic::is_temp_name(&name) {
            temps.push(e.into_path());
            continue;
        }
        let Some(rel) = e
            .path()
            .strip_prefix(out)
            .ok()
            .and_then(super::layout::rel_string)
        else {
            continue;
        };
        if classify(&rel).is_none() {
            continue;
        }
        let m = std::fs::metadata(e.path()).map_err(|x| IoError::io(e.path(), x))?;
        files.push((rel, m.len() as i64, mtime_ns(&m)));
    }
    Ok((files, temps))
}

/// What attaching the shards did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct AttachReport {
    pub shards: usize,
    /// Product and table rows copied from the shards.
    pub products: usize,
    pub tables: usize,
    pub edges: usize,
    /// What the reconcile shards changed beyond the merge shards.
    pub reconciled: ReconcileReport,
}

/// Shards attached per transaction (SQLite attaches at most 10 databases, and
/// ATTACH cannot run inside a transaction).
const PER_BATCH: usize = 8;

/// Copy `shards` into `<out>/catalogue.sqlite` as one run of `kind`, in order (a
/// later shard's row of a path replaces an earlier one's), then remove, under each
/// reconcile shard's prefixes, the rows of files its listing does not hold. The
/// caller holds the tree's lock.
pub fn attach(
    out: &Path,
    l1_root: Option<&Path>,
    parameters: Option<&serde_json::Value>,
    kind: &str,
    shards: &[PathBuf],
) -> Result<AttachReport, CatalogueError> {
    let cat = super::scan::open_or_rebuild(out, l1_root)?;
    let run = cat.begin_run(kind, out, l1_root, parameters)?;
    let mut rep = AttachReport {
        shards: shards.len(),
        ..Default::default()
    };
    for batch in shards.chunks(PER_BATCH) {
        let c = cat.lock();
        let sql = |e| cat.sql(e);
        for (i, s) in batch.iter().enumerate() {
            c.execute(&format!("ATTACH DATABASE ?1 AS s{i}"), [uri(s)])
                .map_err(sql)?;
        }
        let r = (|| -> Result<(), CatalogueError> {
            c.execute_batch("BEGIN IMMEDIATE").map_err(sql)?;
            for i in 0..batch.len() {
                copy_shard(&c, &format!("s{i}"), run, &mut rep).map_err(sql)?;
            }
            c.execute_batch("COMMIT").map_err(sql)
        })();
        if r.is_err() {
            let _ = c.execute_batch("ROLLBACK");
        }
        for i in 0..batch.len() {
            let _ = c.execute(&format!("DETACH DATABASE s{i}"), []);
        }
        r?;
    }
    cat.transaction(|tx| cat.gc(tx))?;
    cat.finish_run(run, rep.products + rep.tables, Some(&rep.reconciled))?;
    Ok(rep)
}

/// One attached shard `s` into the main catalogue, as [`Catalogue::put`] would put
/// its entries one by one, and its listing's removals.
fn copy_shard(c: &Connection, s: &str, run: i64, rep: &mut AttachReport) -> rusqlite::Result<()> {
    // The products of the shard replace those of their paths.
    c.execute_batch(&format!(
        "DELETE FROM main.edges WHERE kind IN ('input','table') AND src IN
           (SELECT p.id FROM main.products p JOIN {s}.products q ON q.path = p.path);
         DELETE FROM main.products WHERE path IN (SELECT path FROM {s}.products);
         UPDATE main.tables SET present=0, size=NULL, mtime_ns=NULL, header=NULL
           WHERE path IN (SELECT path FROM {s}.tables WHERE present=1)
           AND NOT EXISTS (SELECT 1 FROM {s}.tables q WHERE q.present=1 AND q.path=main.tables.path AND q.sha256=main.tables.sha256);
         INSERT INTO main.inputs(root, path, sha256, size, data_version)
           SELECT root, path, sha256, size, data_version FROM {s}.inputs WHERE true
           ON CONFLICT(root, path, sha256) DO UPDATE SET
             size=COALESCE(inputs.size, excluded.size), data_version=COALESCE(inputs.data_version, excluded.data_version);
         INSERT INTO main.tables(table_id, version, kind, path, sha256, present, size, mtime_ns, header)
           SELECT table_id, version, kind, path, sha256, present, size, mtime_ns, header FROM {s}.tables WHERE true
           ON CONFLICT(path, sha256) DO UPDATE SET
             present=MAX(tables.present, excluded.present),
             size=COALESCE(excluded.size, tables.size),
             mtime_ns=COALESCE(excluded.mtime_ns, tables.mtime_ns),
             header=COALESCE(excluded.header, tables.header);"
    ))?;
    rep.products += c.execute(
        &format!(
            "INSERT INTO main.products(path, kind, format, sc, instrument, day, orbit, version, current,
               data_sha256, file_sha256, size, mtime_ns, record, software_version, software_revision,
               parameters_sha256, generation_time, run)
             SELECT path, kind, format, sc, instrument, day, orbit, version, current,
               data_sha256, file_sha256, size, mtime_ns, record, software_version, software_revision,
               parameters_sha256, generation_time, ?1 FROM {s}.products"
        ),
        [run],
    )?;
    rep.tables += c.query_row(
        &format!("SELECT COUNT(*) FROM {s}.tables WHERE present=1"),
        [],
        |r| r.get::<_, i64>(0),
    )? as usize;
    rep.edges += c.execute(
        &format!(
            "INSERT OR IGNORE INTO main.edges(kind, src, dst)
             SELECT 'input', mp.id, mi.id FROM {s}.edges e
               JOIN {s}.products sp ON sp.id = e.src JOIN main.products mp ON mp.path = sp.path
               JOIN {s}.inputs si ON si.id = e.dst
               JOIN main.inputs mi ON mi.root = si.root AND mi.path = si.path AND mi.sha256 = si.sha256
             WHERE e.kind = 'input'
             UNION ALL
             SELECT 'table', mp.id, mt.id FROM {s}.edges e
               JOIN {s}.products sp ON sp.id = e.src JOIN main.products mp ON mp.path = sp.path
               JOIN {s}.tables st ON st.id = e.dst
               JOIN main.tables mt ON mt.path = st.path AND mt.sha256 = st.sha256
             WHERE e.kind = 'table'
             UNION ALL
             SELECT 'parent', mt.id, mi.id FROM {s}.edges e
               JOIN {s}.tables st ON st.id = e.src
               JOIN main.tables mt ON mt.path = st.path AND mt.sha256 = st.sha256
               JOIN {s}.inputs si ON si.id = e.dst
               JOIN main.inputs mi ON mi.root = si.root AND mi.path = si.path AND mi.sha256 = si.sha256
             WHERE e.kind = 'parent'"
        ),
        [],
    )?;
    // A reconcile shard: what its listing does not hold under its prefixes is gone.
    let prefixes: Vec<String> = c
        .prepare(&format!("SELECT prefix FROM {s}.shard_prefixes"))?
        .query_map([], |r| r.get(0))?
        .collect::<Result<_, _>>()?;
    for p in prefixes {
        let hi = prefix_end(&p);
        let gone: Vec<String> = c
            .prepare(&format!(
                "SELECT path FROM main.products WHERE path >= ?1 AND path < ?2 AND path NOT IN (SELECT path FROM {s}.shard_listing)
                 UNION SELECT path FROM main.tables WHERE present=1 AND path >= ?1 AND path < ?2 AND path NOT IN (SELECT path FROM {s}.shard_listing)"
            ))?
            .query_map([p.as_str(), hi.as_str()], |r| r.get(0))?
            .collect::<Result<_, _>>()?;
        if gone.is_empty() {
            continue;
        }
        c.execute(
            &format!(
                "DELETE FROM main.edges WHERE kind IN ('input','table') AND src IN
                   (SELECT id FROM main.products WHERE path >= ?1 AND path < ?2 AND path NOT IN (SELECT path FROM {s}.shard_listing))"
            ),
            [p.as_str(), hi.as_str()],
        )?;
        c.execute(
            &format!("DELETE FROM main.products WHERE path >= ?1 AND path < ?2 AND path NOT IN (SELECT path FROM {s}.shard_listing)"),
            [p.as_str(), hi.as_str()],
        )?;
        c.execute(
            &format!(
                "UPDATE main.tables SET present=0, size=NULL, mtime_ns=NULL, header=NULL
                 WHERE present=1 AND path >= ?1 AND path < ?2 AND path NOT IN (SELECT path FROM {s}.shard_listing)"
            ),
            [p.as_str(), hi.as_str()],
        )?;
        rep.reconciled.removed.extend(gone);
    }
    rep.reconciled.files += c.query_row(
        &format!("SELECT COUNT(*) FROM {s}.shard_listing"),
        [],
        |r| r.get::<_, i64>(0),
    )? as usize;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_escape_what_sqlite_would_read_as_a_query() {
        assert_eq!(uri(Path::new("/a/b.sqlite")), "file:/a/b.sqlite?nolock=1");
        assert_eq!(uri(Path::new("/a?#%/b")), "file:/a%3F%23%25/b?nolock=1");
        assert_eq!(prefix_end("mms1/afg/"), "mms1/afg0");
        assert!("mms1/afg/x" < prefix_end("mms1/afg/").as_str());
        assert!("mms1/afg0" >= prefix_end("mms1/afg/").as_str());
        assert!("mms1/afgx/y" > prefix_end("mms1/afg/").as_str());
    }
}
