//! Provenance: what made a product. The record names the software, every
//! parameter that can change a number, every input with its SHA-256, every
//! calibration table with its parents, the orbits covered, and a hash of the data.
//! It records what the pipeline did; it never recomputes science.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};
use zerocopy::IntoBytes;

mod check;
pub use check::{parse_record, read_record, table_parents, RecordForm};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Software {
    pub name: String,
    pub version: String,
    /// `git describe` of the source at build time.
    pub revision: String,
    #[serde(default)]
    pub profile: String,
    #[serde(default)]
    pub command_line: Vec<String>,
}

impl Software {
    pub fn this() -> Software {
        Software {
            name: env!("CARGO_PKG_NAME").into(),
            version: env!("CARGO_PKG_VERSION").into(),
            revision: env!("FGMCAL_SOURCE_REVISION").into(),
            profile: if cfg!(debug_assertions) {
                "debug"
            } else {
                "release"
            }
            .into(),
            command_line: std::env::args().collect(),
        }
    }

    /// This software as a run records it: with the run's command line.
    pub fn of_run(run: &RunContext) -> Software {
        Software {
            command_line: run.command_line.clone(),
            ..Software::this()
        }
    }
}

/// What every product of a run records of the run itself, decided once by the command
/// that starts it and passed down as a value: the command line that makes the
/// products, however the work is cut into processes (a `reprocess` worker, a task of
/// `fgmcal plan` on a cluster node; docs/cluster.md), and the generation time.
#[derive(Clone, Debug, PartialEq)]
pub struct RunContext {
    pub command_line: Vec<String>,
    /// A fixed generation time (SOURCE_DATE_EPOCH, or a cluster plan's); None: the
    /// time each product is made.
    pub fixed_time: Option<chrono::DateTime<chrono::Utc>>,
}

impl RunContext {
    /// This process: its own command line, and SOURCE_DATE_EPOCH where set.
    pub fn of_process() -> RunContext {
        RunContext {
            command_line: std::env::args().collect(),
            fixed_time: std::env::var("SOURCE_DATE_EPOCH")
                .ok()
                .and_then(|s| parse_epoch(&s)),
        }
    }

    /// This process's context, read once ([`RunContext::of_process`]): for callers
    /// that are handed none, such as a library call outside a run.
    pub fn process() -> &'static RunContext {
        static P: std::sync::OnceLock<RunContext> = std::sync::OnceLock::new();
        P.get_or_init(RunContext::of_process)
    }

    pub fn new(
        command_line: Vec<String>,
        fixed_time: Option<chrono::DateTime<chrono::Utc>>,
    ) -> RunContext {
        RunContext {
            command_line,
            fixed_time,
        }
    }

    /// The same run recording another command line.
    pub fn with_command(self, command_line: Vec<String>) -> RunContext {
        RunContext {
            command_line,
            ..self
        }
    }

    /// A product's generation time: the fixed one, else now.
    pub fn generation_time(&self) -> chrono::DateTime<chrono::Utc> {
        self.fixed_time.unwrap_or_else(chrono::Utc::now)
    }
}

/// SOURCE_DATE_EPOCH's form: seconds since 1970, UTC.
pub fn parse_epoch(s: &str) -> Option<chrono::DateTime<chrono::Utc>> {
    s.trim()
        .parse::<i64>()
        .ok()
        .and_then(|s| chrono::DateTime::from_timestamp(s, 0))
}

/// An input file, its path relative to its archive root.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
pub struct InputRef {
    pub path: String,
    pub size: u64,
    pub sha256: String,
    pub data_version: String,
}

/// A calibration table and what it was made from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableRef {
    pub id: String,
    pub version: String,
    pub kind: String,
    pub path: String,
    pub sha256: String,
    pub parents: Vec<InputRef>,
    /// SHA-256 of the rows that cover the product's day (`io::calcsv::rows_sha256`);
    /// None in records written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rows_sha256: Option<String>,
}

/// The record of a product (`schemas/provenance.json`). L2pre/L2 products fill
/// `tables`, `generation_time` and `data_sha256`; dynamic-offset products fill
/// `prior` instead (the "offsets" form).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub schema: String,
    pub software: Software,
    pub parameters: serde_json::Value,
    pub inputs: Vec<InputRef>,
    #[serde(default)]
    pub tables: Vec<TableRef>,
    /// Offsets form only: the prior the offsets were computed with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<InputRef>,
    pub orbits: Vec<i64>,
    /// UTC: the run's fixed time where it has one ([`RunContext`]).
    #[serde(default)]
    pub generation_time: String,
    /// SHA-256 over the data variables (names, types and values), format-independent.
    #[serde(default)]
    pub data_sha256: String,
}

impl Record {
    pub fn form(&self) -> RecordForm {
        if self.prior.is_some() && self.tables.is_empty() {
            RecordForm::Offsets
        } else {
            RecordForm::Product
        }
    }

    /// SHA-256 of the parameters' JSON (keys sorted: serde_json's map is ordered).
    pub fn parameters_sha256(&self) -> String {
        parameters_sha256(&self.parameters)
    }
}

/// SHA-256 of a parameter set as JSON, the catalogue's and `stale`'s comparison key.
pub fn parameters_sha256(p: &serde_json::Value) -> String {
    crate::io::hash::sha256_hex(p.to_string().as_bytes())
}

#[derive(Debug, thiserror::Error)]
pub enum ProvenanceError {
    #[error("provenance record is not JSON: {msg} (line {line}, column {column}); fix: the attribute fgmcal_provenance must hold the record fgmcal wrote (schemas/provenance.json)")]
    Json {
        line: usize,
        column: usize,
        msg: String,
    },
    #[error("provenance record ({form} form): field `{field}` is missing; fix: write the record with every field schemas/provenance.json requires")]
    Missing { field: String, form: &'static str },
    #[error("provenance record: field `{field}` is {found}, expected {expected} (schemas/provenance.json)")]
    Type {
        field: String,
        expected: String,
        found: &'static str,
    },
    #[error("provenance record: field `{field}`: {rule}")]
    Rule { field: String, rule: String },
    #[error("{}: no provenance record: the global attribute fgmcal_provenance is missing or unreadable; fix: only files written by fgmcal carry one", path.display())]
    NoRecord { path: PathBuf },
    #[error("{}: {source}", path.display())]
    File {
        path: PathBuf,
        #[source]
        source: Box<ProvenanceError>,
    },
}

impl ProvenanceError {
    /// The same error, naming the file it came from.
    pub fn in_file(self, path: &Path) -> ProvenanceError {
        match self {
            e @ (ProvenanceError::File { .. } | ProvenanceError::NoRecord { .. }) => e,
            e => ProvenanceError::File {
                path: path.to_path_buf(),
                source: Box::new(e),
            },
        }
    }
}

pub const RECORD_SCHEMA: &str = "fgmcal/provenance/1";

/// SHA-256 and size of a file, streamed.
pub fn hash_file(path: &Path) -> std::io::Result<(String, u64)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut size = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        size += n as u64;
        h.update(&buf[..n]);
    }
    Ok((hex::encode(h.finalize()), size))
}

type HashCache = std::sync::Mutex<
    std::collections::HashMap<std::path::PathBuf, (crate::io::stamp::FileStamp, String, u64)>,
>;

fn hash_cache() -> &'static HashCache {
    static CACHE: std::sync::OnceLock<HashCache> = std::sync::OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// Tell the process the SHA-256 and size of `path` under `stamp`, as hashed by an
/// earlier run and kept in the catalogue (or just now while screening).
pub fn remember_input_hash(
    path: &Path,
    stamp: crate::io::stamp::FileStamp,
    sha256: &str,
    size: u64,
) {
    if let Ok(mut c) = hash_cache().lock() {
        c.insert(path.to_path_buf(), (stamp, sha256.to_string(), size));
    }
}

/// [`hash_file`], remembered for the process while the file's stamp holds: each
/// L1 file is an input of its orbits' offsets, of three days' products per level
/// (its own and, for the aux margins, its neighbours'), and of the tables stage.
/// `audit` always hashes again.
pub fn hash_input(path: &Path) -> std::io::Result<(String, u64)> {
    use crate::io::stamp::{read_stable, stamp};
    let cache = hash_cache();
    if let (Some(st), Ok(c)) = (stamp(path), cache.lock()) {
        if let Some((s, h, n)) = c.get(path) {
            if *s == st {
                return Ok((h.clone(), *n));
            }
        }
    }
    let ((h, n), st) = read_stable(path, || hash_file(path))?;
    if let Some(st) = st {
        remember_input_hash(path, st, &h, n);
    }
    Ok((h, n))
}

/// An input reference for `path` under `root`.
pub fn input_ref(root: &Path, path: &Path, data_version: &str) -> std::io::Result<InputRef> {
    let (sha256, size) = hash_input(path)?;
    Ok(InputRef {
        path: path
            .strip_prefix(root)
            .unwrap_or(path)
            .to_string_lossy()
            .into_owned(),
        size,
        sha256,
        data_version: data_version.to_string(),
    })
}

/// Hash of a product's data variables, independent of the file format.
pub fn data_hash(p: &crate::io::dataset::Product) -> String {
    use crate::io::dataset::PData;
    let mut h = Sha256::new();
    for v in &p.vars {
        h.update(v.name.as_bytes());
        h.update([0]);
        h.update(v.data.type_name().as_bytes());
        h.update((v.data.len() as u64).to_le_bytes());
        // Little-endian bytes: the values' own memory on a little-endian machine,
        // else converted in blocks (one update per value is slow).
        fn feed<T: Copy + zerocopy::IntoBytes + zerocopy::Immutable, const N: usize>(
            h: &mut Sha256,
            x: &[T],
            le: fn(T) -> [u8; N],
        ) {
            if cfg!(target_endian = "little") {
                h.update(x.as_bytes());
                return;
            }
            let mut buf = Vec::with_capacity(8192 * N);
            for c in x.chunks(8192) {
                buf.clear();
                c.iter().for_each(|&y| buf.extend_from_slice(&le(y)));
                h.update(&buf);
            }
        }
        match &v.data {
            PData::Tt2000(x) | PData::I64(x) => feed(&mut h, x, i64::to_le_bytes),
            PData::F32(x) => feed(&mut h, x, f32::to_le_bytes),
            PData::F64(x) => feed(&mut h, x, f64::to_le_bytes),
            PData::U32(x) => feed(&mut h, x, u32::to_le_bytes),
            PData::U8(x) => h.update(x),
            PData::Str(x) => x.iter().for_each(|y| {
                h.update(y.as_bytes());
                h.update([0]);
            }),
        }
    }
    hex::encode(h.finalize())
}

/// The flat global attributes of OUTPUT contract §3 (the whole record goes in
/// `fgmcal_provenance` as JSON as well).
pub fn global_attributes(r: &Record) -> Vec<(String, String)> {
    let inputs: Vec<String> = r
        .inputs
        .iter()
        .map(|i| format!("{} sha256:{}", i.path, i.sha256))
        .collect();
    let tables: Vec<String> = r
        .tables
        .iter()
        .map(|t| format!("{} v{} sha256:{}", t.id, t.version, t.sha256))
        .collect();
    vec![
        (
            "fgmcal_software".into(),
            format!("{} {}", r.software.name, r.software.version),
        ),
        ("fgmcal_source_revision".into(), r.software.revision.clone()),
        ("fgmcal_inputs".into(), inputs.join("\n")),
        ("fgmcal_tables".into(), tables.join("\n")),
        ("fgmcal_parameters".into(), r.parameters.to_string()),
        (
            "fgmcal_orbits".into(),
            r.orbits
                .iter()
                .map(|o| o.to_string())
                .collect::<Vec<_>>()
                .join(","),
        ),
        ("fgmcal_data_sha256".into(), r.data_sha256.clone()),
        (
            "fgmcal_provenance".into(),
            serde_json::to_string(r).unwrap_or_default(),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The remembered hash follows the file: rewriting it with other bytes of the
    /// same size, at once, gives the new hash.
    #[test]
    fn remembered_hash_follows_a_rewrite() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("l1.nc");
        std::fs::write(&p, b"first content").unwrap();
        let a = input_ref(dir.path(), &p, "1.0.0").unwrap();
        assert_eq!(a.sha256, hash_file(&p).unwrap().0);
        assert_eq!(input_ref(dir.path(), &p, "1.0.0").unwrap(), a);
        std::fs::write(&p, b"other content").unwrap();
        let b = input_ref(dir.path(), &p, "1.0.0").unwrap();
        assert_eq!((b.size, b.sha256.clone()), (13, hash_file(&p).unwrap().0));
        assert_ne!(b.sha256, a.sha256);
        // Replaced by a rename (as the atomic writers do).
        let q = dir.path().join("new");
        std::fs::write(&q, b"third content").unwrap();
        std::fs::rename(&q, &p).unwrap();
        assert_eq!(
            input_ref(dir.path(), &p, "1.0.0").unwrap().sha256,
            hash_file(&p).unwrap().0
        );
    }
}
