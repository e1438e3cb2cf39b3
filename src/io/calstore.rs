//! The calibration tables of an output tree: `<out>/<sc>/<inst>/cal/
//! <sc>_<inst>_cal_v<X>.<Y>.<Z>.csv`. Tables are immutable: a changed table gets
//! the next Y; an identical one is found again and reused, so reprocessing the
//! same inputs gives the same versions.

use super::atomic;
use super::calcsv;
use super::IoError;
use crate::table::CalTable;
use crate::types::{Instrument, Spacecraft, Version};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Format generation of the tables fgmcal writes (X of X.Y.Z).
pub const TABLE_FORMAT: u32 = 1;

#[derive(Clone, Debug)]
pub struct StoredTable {
    pub path: PathBuf,
    pub version: Version,
    pub sha256: String,
    pub table: CalTable,
}

impl StoredTable {
    /// `<sc>_<inst>_cal@X.Y.Z`, the id the audit commands take.
    pub fn id(&self) -> String {
        format!(
            "{}_{}_cal@{}",
            self.table.header_value("sc").unwrap_or("?"),
            self.table.header_value("inst").unwrap_or("?"),
            self.version
        )
    }
}

pub fn cal_dir(out: &Path, sc: Spacecraft, inst: Instrument) -> PathBuf {
    out.join(sc.to_string()).join(inst.as_str()).join("cal")
}

fn parse_name(name: &str, sc: Spacecraft, inst: Instrument) -> Option<Version> {
    name.strip_prefix(&format!("{sc}_{inst}_cal_v"))?
        .strip_suffix(".csv")?
        .parse()
        .ok()
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// Every table of (sc, inst) in `dir`, oldest version first.
pub fn list(dir: &Path, sc: Spacecraft, inst: Instrument) -> Result<Vec<StoredTable>, IoError> {
    let mut out = Vec::new();
    let rd = match std::fs::read_dir(dir) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(IoError::io(dir, e)),
    };
    for e in rd {
        let e = e.map_err(|x| IoError::io(dir, x))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(version) = parse_name(&name, sc, inst) else {
            continue;
        };
        let path = e.path();
        let bytes = std::fs::read(&path).map_err(|x| IoError::io(&path, x))?;
        let text = String::from_utf8_lossy(&bytes);
        let table = calcsv::parse(&path, &text).map_err(|x| IoError::Schema(x.to_string()))?;
        out.push(StoredTable {
            sha256: sha256_hex(&bytes),
            path,
            version,
            table,
        });
    }
    out.sort_by_key(|t| t.version);
    Ok(out)
}

/// The text that decides whether two tables are the same: everything but the
/// version line.
fn identity(text: &str) -> String {
    text.lines()
        .filter(|l| !l.starts_with("# version:"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Store `table` (its header without `version`, which is set here) as the next
/// version, unless an identical table exists. Returns the stored table and
/// whether it was written now.
pub fn store(
    dir: &Path,
    sc: Spacecraft,
    inst: Instrument,
    mut table: CalTable,
) -> Result<(StoredTable, bool), IoError> {
    table.header.retain(|(k, _)| k != "version");
    let existing = list(dir, sc, inst)?;
    // The rows' hash goes into the header, so that a changed row is found on reading.
    let mut bare = table.clone();
    bare.header.clear();
    let rows = calcsv::format(&bare).map_err(|e| IoError::Schema(e.to_string()))?;
    table.header.retain(|(k, _)| k != calcsv::DATA_HASH_KEY);
    table
        .header
        .push((calcsv::DATA_HASH_KEY.into(), sha256_hex(rows.as_bytes())));
    let draft = |v: Version, t: &CalTable| -> Result<String, IoError> {
        let mut t = t.clone();
        // `version` sits after sc and inst, as in the contract's example.
        let at = t
            .header
            .iter()
            .position(|(k, _)| k == "inst")
            .map_or(0, |i| i + 1);
        t.header.insert(at, ("version".into(), v.to_string()));
        calcsv::format(&t).map_err(|e| IoError::Schema(e.to_string()))
    };
    let probe = identity(&draft(Version(TABLE_FORMAT, 0, 0), &table)?);
    for s in &existing {
        let text = std::fs::read_to_string(&s.path).map_err(|x| IoError::io(&s.path, x))?;
        if identity(&text) == probe {
            return Ok((s.clone(), false));
        }
    }
    let next_y = existing
        .iter()
        .filter(|s| s.version.0 == TABLE_FORMAT)
        .map(|s| s.version.1)
        .max()
        .unwrap_or(0)
        + 1;
    let version = Version(TABLE_FORMAT, next_y, 0);
    let text = draft(version, &table)?;
    let path = dir.join(format!("{sc}_{inst}_cal_v{version}.csv"));
    if path.exists() {
        return Err(IoError::Schema(format!(
            "{}: exists with other content; tables are never changed once written",
            path.display()
        )));
    }
    atomic::write_bytes(&path, text.as_bytes())?;
    let table = calcsv::parse(&path, &text).map_err(|x| IoError::Schema(x.to_string()))?;
    Ok((
        StoredTable {
            sha256: sha256_hex(text.as_bytes()),
            path,
            version,
            table,
        },
        true,
    ))
}
