//! The calibration tables of an output tree: `<out>/<sc>/<inst>/cal/
//! <sc>_<inst>_cal_v<X>.<Y>.<Z>.csv`. Tables are immutable: a changed table gets
//! the next Y; an identical one is found again and reused, so reprocessing the
//! same inputs gives the same versions.

use super::atomic;
use super::calcsv;
use super::hash::sha256_hex;
use super::IoError;
use crate::table::CalTable;
use crate::types::{Instrument, Spacecraft, Version};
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
/// version line and the data hash (so that a table written before the hash line
/// existed is found again, not written anew).
fn identity(text: &str) -> String {
    let hash = format!("# {}:", calcsv::DATA_HASH_KEY);
    text.lines()
        .filter(|l| !l.starts_with("# version:") && !l.starts_with(&hash))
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
    table: CalTable,
) -> Result<(StoredTable, bool), IoError> {
    store_or_probe(dir, sc, inst, table, true)
}

/// What [`store`] would give, writing nothing: the stored table identical to
/// `table`, or the new one with the version and path it would be written under.
pub fn probe(
    dir: &Path,
    sc: Spacecraft,
    inst: Instrument,
    table: CalTable,
) -> Result<(StoredTable, bool), IoError> {
    store_or_probe(dir, sc, inst, table, false)
}

fn store_or_probe(
    dir: &Path,
    sc: Spacecraft,
    inst: Instrument,
    mut table: CalTable,
    write: bool,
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
    if write {
        atomic::write_bytes(&path, text.as_bytes())?;
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> CalTable {
        let text = "# sc: mms1\n# inst: afg\n# version: 1.0.0\n# kind: final\n\
valid_from_utc,range,G1,G2,G3,dTheta1,dTheta2,dPhi1,dPhi2,U3a,U3b,O1,O2,O3\n\
2016-01-01T00:00:00Z,low,1.0012,0.9987,1.0003,0.012,-0.008,0.021,-0.015,0.0011,-0.0007,0.10,-0.20,-1.25\n\
2016-01-01T00:00:00Z,high,1.0020,0.9979,1.0010,0.015,-0.006,0.020,-0.013,0.0012,-0.0006,2.10,-1.40,-3.00\n";
        calcsv::parse(Path::new("t.csv"), text).unwrap()
    }

    #[test]
    fn rows_are_hashed_and_a_changed_row_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
        let (s, new) = store(dir.path(), sc, inst, table()).unwrap();
        assert!(new && s.table.header_value(calcsv::DATA_HASH_KEY).is_some());
        let text = std::fs::read_to_string(&s.path).unwrap();
        // A table of before the hash line, with the same rows, is found again.
        let old: String = text
            .lines()
            .filter(|l| !l.starts_with("# data_sha256"))
            .map(|l| format!("{l}\n"))
            .collect();
        std::fs::write(&s.path, &old).unwrap();
        let (again, new) = store(dir.path(), sc, inst, table()).unwrap();
        assert_eq!((again.version, new), (s.version, false));
        // A changed row under the hash line is refused on reading.
        std::fs::write(&s.path, text.replace("-1.25", "-1.26")).unwrap();
        let e = list(dir.path(), sc, inst).unwrap_err().to_string();
        assert!(e.contains("data_sha256"), "{e}");
    }
}
