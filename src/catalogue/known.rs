//! What the catalogue already vouches for, so that a run does not read again a
//! file that has not changed since it was read:
//! - the embedded record of each product that a run of fgmcal wrote (a file is
//!   registered from its finished temporary file, so it was whole; rows that a
//!   reconciliation or `catalogue rebuild` read from the tree are not taken);
//! - the screening outcome and SHA-256 of each L1 file;
//! - each instrument's last orbit plan, keyed by its files and settings;
//! - fits that gave a stored table block's rows under other key lines.
//!
//! A row is used only while the file's stamp is the one it was read under, so a
//! rewrite, a replacement or a touch makes the run read the file again. `audit`
//! never uses these rows: it always reads and hashes.

use super::{mtime_ns, Catalogue, CatalogueError};
use crate::io::stamp::FileStamp;
use rusqlite::params;
use std::collections::HashMap;
use std::path::Path;

/// The cache tables; created on open, so an older catalogue gains them without a
/// rebuild (they are caches: empty after a rebuild, refilled by a run).
pub(super) const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS l1_screened(
  path TEXT PRIMARY KEY,
  stamp TEXT NOT NULL,
  software TEXT NOT NULL,
  sha256 TEXT NOT NULL,
  size INTEGER NOT NULL,
  outcome TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS block_fits(
  path TEXT NOT NULL,
  size INTEGER NOT NULL,
  mtime_ns INTEGER NOT NULL,
  key_sha256 TEXT NOT NULL,
  fit_edges TEXT NOT NULL,
  edges TEXT NOT NULL,
  PRIMARY KEY(path, key_sha256));
CREATE TABLE IF NOT EXISTS orbit_plans(
  instrument TEXT PRIMARY KEY,
  key_sha256 TEXT NOT NULL,
  plan TEXT NOT NULL);
";

/// A fit that gave exactly the rows of a stored table block under key lines other
/// than those in the block's header (new software, parameters or offsets versions
/// that did not move the rows): the block stays as it is, and the next run with the
/// same key lines takes it without fitting again.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockMemo {
    /// The block file.
    pub path: std::path::PathBuf,
    /// SHA-256 of the key lines (the caller's canonical text).
    pub key_sha256: String,
    /// The fit's edges and how the block met its neighbours, as the header would say.
    pub fit_edges: String,
    pub edges: String,
}

/// One L1 file as a run screened and hashed it.
#[derive(Clone, Debug, PartialEq)]
pub struct Screened {
    /// Absolute path.
    pub path: String,
    pub stamp: FileStamp,
    /// The software whose rules screened it (`version revision`): other rules
    /// may judge the file otherwise.
    pub software: String,
    pub sha256: String,
    pub size: u64,
    /// What screening found, as its caller serialised it.
    pub outcome: String,
}

/// A snapshot of the rows a run may trust, read once at its start.
#[derive(Debug, Default)]
pub struct Known {
    /// Relative path → (size, mtime_ns, record text).
    products: HashMap<String, (i64, i64, String)>,
    l1: HashMap<String, Screened>,
    /// Instrument → (key SHA-256, orbit plan JSON): the last plan of each.
    orbit_plans: HashMap<String, (String, String)>,
    /// (relative path, key SHA-256) → (size, mtime_ns, fit edges, edges).
    block_fits: HashMap<(String, String), (i64, i64, String, String)>,
}

/// `path` relative to the output root `out`, as the catalogue names files.
fn rel_of(out: &Path, path: &Path) -> Option<String> {
    let (out, path) = (
        std::path::absolute(out).ok()?,
        std::path::absolute(path).ok()?,
    );
    super::layout::rel_string(path.strip_prefix(&out).ok()?)
}

/// Whether the file at `path` still has the size and mtime it was registered with.
fn unchanged(path: &Path, size: i64, mtime: i64) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.len() as i64 == size && mtime_ns(&m) == mtime)
}

fn stamp_text(s: &FileStamp) -> String {
    format!("{}:{}:{}:{}:{}:{}:{}", s.0, s.1, s.2, s.3, s.4, s.5, s.6)
}

fn parse_stamp(t: &str) -> Option<FileStamp> {
    let v: Vec<&str> = t.split(':').collect();
    let [a, b, c, d, e, f, g] = v.as_slice() else {
        return None;
    };
    Some((
        a.parse().ok()?,
        b.parse().ok()?,
        c.parse().ok()?,
        d.parse().ok()?,
        e.parse().ok()?,
        f.parse().ok()?,
        g.parse().ok()?,
    ))
}

impl Known {
    /// The rows of `<out>/catalogue.sqlite`, without changing it; empty where there
    /// is no catalogue or it cannot be read (the run then reads every file).
    pub fn read_only(out: &Path) -> Known {
        let path = out.join(super::FILE_NAME);
        if !path.is_file() {
            return Known::default();
        }
        match Catalogue::open_read_only(&path).and_then(|c| c.known()) {
            Ok(k) => k,
            Err(e) => {
                tracing::warn!("{e}: every file is read again");
                Known::default()
            }
        }
    }

    /// The screenings of `<out>/catalogue.sqlite` alone (what a plan needs), without
    /// changing it; empty where there is none or it cannot be read.
    pub fn screenings(out: &Path) -> Known {
        let path = out.join(super::FILE_NAME);
        if !path.is_file() {
            return Known::default();
        }
        match Catalogue::open_read_only(&path).and_then(|c| c.screened_rows()) {
            Ok(l1) => Known {
                l1,
                ..Known::default()
            },
            Err(e) => {
                tracing::warn!("{e}: every L1 file is screened again");
                Known::default()
            }
        }
    }

    /// Take `rows` as screenings too (a cluster run's screening tasks'), over
    /// older rows of the same paths.
    pub fn add_screened(&mut self, rows: impl IntoIterator<Item = Screened>) {
        for r in rows {
            self.l1.insert(r.path.clone(), r);
        }
    }

    /// The record text of the product at `path` (under the output root `out`),
    /// where fgmcal wrote it and its size and mtime are still those registered.
    pub fn record(&self, out: &Path, path: &Path) -> Option<&str> {
        let (size, mtime, text) = self.products.get(&rel_of(out, path)?)?;
        unchanged(path, *size, *mtime).then_some(text.as_str())
    }

    /// The fit edges and edges of the block file at `path` under key lines with
    /// SHA-256 `key_sha256`, where a fit under them gave its rows and the file has
    /// not changed since.
    pub fn block_fit(&self, out: &Path, path: &Path, key_sha256: &str) -> Option<(&str, &str)> {
        let k = (rel_of(out, path)?, key_sha256.to_string());
        let (size, mtime, fit_edges, edges) = self.block_fits.get(&k)?;
        unchanged(path, *size, *mtime).then_some((fit_edges.as_str(), edges.as_str()))
    }

    /// The screening of the L1 file at `path` (absolute) under `stamp` by `software`.
    pub fn screened(&self, path: &str, stamp: &FileStamp, software: &str) -> Option<&Screened> {
        self.l1
            .get(path)
            .filter(|s| s.stamp == *stamp && s.software == software)
    }

    /// The orbit plan kept for `instrument` under `key_sha256`.
    pub fn orbit_plan(&self, instrument: &str, key_sha256: &str) -> Option<&str> {
        let (k, plan) = self.orbit_plans.get(instrument)?;
        (k == key_sha256).then_some(plan.as_str())
    }
}

impl Catalogue {
    /// Everything [`Known`] holds.
    pub fn known(&self) -> Result<Known, CatalogueError> {
        let c = self.lock();
        let sql = |e| self.sql(e);
        let mut k = Known {
            // Rows a writing run registered from its own finished file; not those a
            // reconciliation or a rebuild read from a file it did not write.
            products: all_rows(
                &c,
                "SELECT path, size, mtime_ns, record FROM products WHERE run IS NOT NULL
                 AND run NOT IN (SELECT id FROM runs WHERE kind = 'rebuild')",
                |r| Ok((r.get(0)?, (r.get(1)?, r.get(2)?, r.get(3)?))),
            )
            .map_err(sql)?,
            ..Known::default()
        };
        // A catalogue opened read-only may predate these tables.
        let has: i64 = c
            .query_row(
                "SELECT COUNT(*) FROM sqlite_master WHERE type='table' AND name IN ('l1_screened', 'block_fits', 'orbit_plans')",
                [],
                |r| r.get(0),
            )
            .map_err(sql)?;
        if has < 3 {
            return Ok(k);
        }
        k.orbit_plans = all_rows(
            &c,
            "SELECT instrument, key_sha256, plan FROM orbit_plans",
            |r| Ok((r.get(0)?, (r.get(1)?, r.get(2)?))),
        )
        .map_err(sql)?;
        k.block_fits = all_rows(
            &c,
            "SELECT path, key_sha256, size, mtime_ns, fit_edges, edges FROM block_fits",
            |r| {
                Ok((
                    (r.get(0)?, r.get(1)?),
                    (r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?),
                ))
            },
        )
        .map_err(sql)?;
        drop(c);
        k.l1 = self.screened_rows()?;
        Ok(k)
    }

    /// Every screening row this build can parse, by path.
    fn screened_rows(&self) -> Result<HashMap<String, Screened>, CatalogueError> {
        let c = self.lock();
        let sql = |e| self.sql(e);
        let has: i64 = c
            .query_row(
                "SELECT COUNT(*) FROM sqlite_master WHERE type='table' AND name='l1_screened'",
                [],
                |r| r.get(0),
            )
            .map_err(sql)?;
        let mut l1 = HashMap::new();
        if has == 0 {
            return Ok(l1);
        }
        let screened: Vec<(String, String, String, String, i64, String)> = all_rows(
            &c,
            "SELECT path, stamp, software, sha256, size, outcome FROM l1_screened",
            |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                ))
            },
        )
        .map_err(sql)?;
        for (path, stamp, software, sha256, size, outcome) in screened {
            // A row this build cannot parse is a miss, not an error.
            if let Some(stamp) = parse_stamp(&stamp) {
                let s = Screened {
                    path: path.clone(),
                    stamp,
                    software,
                    sha256,
                    size: size.max(0) as u64,
                    outcome,
                };
                l1.insert(path, s);
            }
        }
        Ok(l1)
    }

    /// Keep `instrument`'s orbit plan (replacing its last).
    pub fn put_orbit_plan(
        &self,
        instrument: &str,
        key_sha256: &str,
        plan: &str,
    ) -> Result<(), CatalogueError> {
        self.transaction(|tx| {
            tx.execute(
                "INSERT OR REPLACE INTO orbit_plans(instrument, key_sha256, plan) VALUES(?1,?2,?3)",
                params![instrument, key_sha256, plan],
            )
            .map_err(|e| self.sql(e))?;
            Ok(())
        })
    }

    /// Remember fits that confirmed stored blocks (files under the output root `out`).
    pub fn put_block_fits(&self, out: &Path, rows: &[BlockMemo]) -> Result<(), CatalogueError> {
        if rows.is_empty() {
            return Ok(());
        }
        self.transaction(|tx| {
            for b in rows {
                let (Some(rel), Ok(m)) = (rel_of(out, &b.path), std::fs::metadata(&b.path)) else {
                    continue;
                };
                tx.execute(
                    "INSERT OR REPLACE INTO block_fits(path, size, mtime_ns, key_sha256, fit_edges, edges)
                     VALUES(?1,?2,?3,?4,?5,?6)",
                    params![rel, m.len() as i64, mtime_ns(&m), b.key_sha256, b.fit_edges, b.edges],
                )
                .map_err(|e| self.sql(e))?;
            }
            Ok(())
        })
    }

    /// Remember screenings, replacing older rows of the same paths.
    pub fn put_screened(&self, rows: &[Screened]) -> Result<(), CatalogueError> {
        if rows.is_empty() {
            return Ok(());
        }
        self.transaction(|tx| {
            for s in rows {
                tx.execute(
                    "INSERT OR REPLACE INTO l1_screened(path, stamp, software, sha256, size, outcome)
                     VALUES(?1,?2,?3,?4,?5,?6)",
                    params![
                        s.path,
                        stamp_text(&s.stamp),
                        s.software,
                        s.sha256,
                        s.size as i64,
                        s.outcome
                    ],
                )
                .map_err(|e| self.sql(e))?;
            }
            Ok(())
        })
    }
}

/// Every row of `query` (no parameters), mapped by `f`, in any collection.
fn all_rows<T, C: FromIterator<T>>(
    c: &rusqlite::Connection,
    query: &str,
    f: impl FnMut(&rusqlite::Row<'_>) -> rusqlite::Result<T>,
) -> rusqlite::Result<C> {
    c.prepare(query)?.query_map([], f)?.collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_round_trip_and_rows_need_their_stamp_and_software() {
        let s: FileStamp = (1, 2, 3, -4, 5, 6, 7);
        assert_eq!(parse_stamp(&stamp_text(&s)), Some(s));
        assert_eq!(parse_stamp("1:2:3"), None);
        let dir = tempfile::tempdir().unwrap();
        let cat = Catalogue::open(&dir.path().join(super::super::FILE_NAME)).unwrap();
        let row = Screened {
            path: "/a/b.nc".into(),
            stamp: s,
            software: "1.0 r1".into(),
            sha256: "ab".into(),
            size: 3,
            outcome: "{}".into(),
        };
        cat.put_screened(std::slice::from_ref(&row)).unwrap();
        let k = cat.known().unwrap();
        assert_eq!(k.screened("/a/b.nc", &s, "1.0 r1"), Some(&row));
        assert_eq!(k.screened("/a/b.nc", &s, "1.0 r2"), None);
        assert_eq!(
            k.screened("/a/b.nc", &(1, 2, 3, -4, 5, 6, 8), "1.0 r1"),
            None
        );
        assert_eq!(k.screened("/a/c.nc", &s, "1.0 r1"), None);
    }
}
