//! The calibration tables of an output tree, in blocks of time:
//! `<out>/<sc>/<inst>/cal/<sc>_<inst>_cal_<YYYYMMDD>_v<X>.<Y>.<Z>.csv`, the date the
//! first day the block covers (OUTPUT contract §1). Each block has its own versions:
//! a block whose rows changed gets the next Y of its date, one whose rows are the
//! same is found again and kept. Whole-span tables of older trees
//! (`<sc>_<inst>_cal_v<X>.<Y>.<Z>.csv`) are still read.

use super::atomic;
use super::calcsv;
use super::hash::sha256_hex;
use super::IoError;
use crate::table::CalTable;
use crate::time::Tt2000;
use crate::types::{Instrument, Spacecraft, TableKind, Version};
use chrono::NaiveDate;
use std::path::{Path, PathBuf};

/// Format generation of the tables fgmcal writes (X of X.Y.Z).
pub const TABLE_FORMAT: u32 = 1;

/// Header key of a block's time range, `<start>/<end>` (ISO 8601, end excluded):
/// the times whose calibration the block decides.
pub const RANGE_KEY: &str = "valid_from_utc_range";

#[derive(Clone, Debug)]
pub struct StoredTable {
    pub path: PathBuf,
    pub version: Version,
    pub sha256: String,
    pub table: CalTable,
    /// The block's first day (from the name); None for a whole-span table.
    pub block: Option<NaiveDate>,
}

impl StoredTable {
    /// `<sc>_<inst>_cal_<YYYYMMDD>@X.Y.Z` (`<sc>_<inst>_cal@X.Y.Z` for a whole-span
    /// table), the id the audit commands take.
    pub fn id(&self) -> String {
        let sc = self.table.header_value("sc").unwrap_or("?");
        let inst = self.table.header_value("inst").unwrap_or("?");
        match self.block {
            Some(d) => format!("{sc}_{inst}_cal_{}@{}", d.format("%Y%m%d"), self.version),
            None => format!("{sc}_{inst}_cal@{}", self.version),
        }
    }

    /// [start, end) of the times the table decides: its header's range; all time
    /// for a whole-span table.
    pub fn range(&self) -> (i64, i64) {
        self.table
            .header_value(RANGE_KEY)
            .and_then(parse_range)
            .unwrap_or((i64::MIN, i64::MAX))
    }

    /// The file's path without its version: what its versions share.
    pub fn path_slot(&self) -> PathBuf {
        let name = self
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let stem = name.rsplit_once("_v").map_or(name.as_str(), |x| x.0);
        self.path.with_file_name(stem)
    }

    /// Whether the table decides every time of [t0, t1).
    pub fn covers(&self, t0: Tt2000, t1: Tt2000) -> bool {
        let (a, b) = self.range();
        a <= t0.0 && t1.0 <= b
    }
}

/// `<sc>_<inst>_cal_<YYYYMMDD>` of a table file name (`<sc>_<inst>_cal` for a
/// whole-span table): what the catalogue and audit call the table, without version.
pub fn table_id_of(name: &str) -> Option<&str> {
    name.strip_suffix(".csv")?.rsplit_once("_v").map(|x| x.0)
}

/// `<start>/<end>` as the header states it.
pub fn format_range(start: i64, end: i64) -> Result<String, crate::time::TimeError> {
    Ok(format!(
        "{}/{}",
        Tt2000(start).format_utc()?,
        Tt2000(end).format_utc()?
    ))
}

fn parse_range(v: &str) -> Option<(i64, i64)> {
    let (a, b) = v.split_once('/')?;
    Some((Tt2000::parse_utc(a).ok()?.0, Tt2000::parse_utc(b).ok()?.0))
}

pub fn cal_dir(out: &Path, sc: Spacecraft, inst: Instrument) -> PathBuf {
    out.join(sc.to_string()).join(inst.as_str()).join("cal")
}

/// The file name of block `first_day` at `version`.
pub fn block_name(sc: Spacecraft, inst: Instrument, first_day: NaiveDate, v: Version) -> String {
    format!("{sc}_{inst}_cal_{}_v{v}.csv", first_day.format("%Y%m%d"))
}

/// (block's first day, version) of a table file name; the day None for a
/// whole-span table.
pub fn parse_name(
    name: &str,
    sc: impl std::fmt::Display,
    inst: impl std::fmt::Display,
) -> Option<(Option<NaiveDate>, Version)> {
    let rest = name
        .strip_prefix(&format!("{sc}_{inst}_cal_"))?
        .strip_suffix(".csv")?;
    if let Some(v) = rest.strip_prefix('v') {
        return Some((None, v.parse().ok()?));
    }
    let (text, v) = rest.split_once("_v")?;
    let day = NaiveDate::parse_from_str(text, "%Y%m%d").ok()?;
    (day_text(day) == text).then_some(())?;
    Some((Some(day), v.parse().ok()?))
}

fn day_text(d: NaiveDate) -> String {
    d.format("%Y%m%d").to_string()
}

/// Every table of (sc, inst) in `dir`, oldest version first (blocks by day within
/// a version).
pub fn list(dir: &Path, sc: Spacecraft, inst: Instrument) -> Result<Vec<StoredTable>, IoError> {
    list_where(dir, sc, inst, |_| true)
}

/// [`list`], of the blocks `keep` takes (by first day; None: a whole-span table)
/// only: the others are not read.
pub fn list_where(
    dir: &Path,
    sc: Spacecraft,
    inst: Instrument,
    keep: impl Fn(Option<NaiveDate>) -> bool,
) -> Result<Vec<StoredTable>, IoError> {
    let mut out = Vec::new();
    let rd = match std::fs::read_dir(dir) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(IoError::io(dir, e)),
    };
    for e in rd {
        let e = e.map_err(|x| IoError::io(dir, x))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((block, version)) = parse_name(&name, sc, inst) else {
            continue;
        };
        if !keep(block) {
            continue;
        }
        let path = e.path();
        let bytes = std::fs::read(&path).map_err(|x| IoError::io(&path, x))?;
        let text = String::from_utf8_lossy(&bytes);
        let table = calcsv::parse(&path, &text).map_err(|x| IoError::Schema(x.to_string()))?;
        out.push(StoredTable {
            sha256: sha256_hex(&bytes),
            path,
            version,
            table,
            block,
        });
    }
    out.sort_by_key(|t| (t.version, t.block));
    Ok(out)
}

/// The tables of one kind that calibrate an instrument's days: per block, its
/// newest version of that kind, in time order.
#[derive(Clone, Debug, Default)]
pub struct TableSet {
    pub tables: Vec<StoredTable>,
}

impl TableSet {
    /// The newest table of `kind` of each block in `dir`; a tree of whole-span
    /// tables gives its newest one.
    pub fn newest(
        dir: &Path,
        sc: Spacecraft,
        inst: Instrument,
        kind: TableKind,
    ) -> Result<TableSet, IoError> {
        let all: Vec<StoredTable> = list(dir, sc, inst)?
            .into_iter()
            .filter(|t| t.table.header_value("kind") == Some(kind.as_str()))
            .collect();
        let mut by_day: std::collections::BTreeMap<NaiveDate, StoredTable> = Default::default();
        let mut whole: Option<StoredTable> = None;
        for t in all {
            match t.block {
                Some(d) => {
                    by_day.insert(d, t);
                }
                None => whole = Some(t),
            }
        }
        let tables = if by_day.is_empty() {
            whole.into_iter().collect()
        } else {
            by_day.into_values().collect()
        };
        Ok(TableSet { tables })
    }

    pub fn is_empty(&self) -> bool {
        self.tables.is_empty()
    }

    /// `<first path> … <last name> (N blocks)`, for messages.
    pub fn describe(&self) -> String {
        match (self.tables.first(), self.tables.last()) {
            (Some(a), Some(b)) if self.tables.len() > 1 => format!(
                "{} … {} ({} blocks)",
                a.path.display(),
                b.path.file_name().unwrap_or_default().to_string_lossy(),
                self.tables.len()
            ),
            (Some(a), _) => a.path.display().to_string(),
            _ => "none".into(),
        }
    }

    /// The table that decides every time of [t0, t1) (a product's day): the block
    /// holding it, the latest-starting where blocks of several sizes overlap.
    pub fn covering(&self, t0: Tt2000, t1: Tt2000) -> Option<&StoredTable> {
        self.tables
            .iter()
            .filter(|t| t.covers(t0, t1))
            .max_by_key(|t| (t.range().0, t.version))
    }

    /// The tables' rows as one table, for figures and checks: each block's rows in
    /// its own range (the shared row at an edge from the block it starts); header
    /// of the first.
    pub fn assembled(&self) -> CalTable {
        let mut rows = Vec::new();
        for t in &self.tables {
            let (a, b) = t.range();
            let last = self.tables.last().is_some_and(|x| std::ptr::eq(x, t));
            rows.extend(
                t.table
                    .rows
                    .iter()
                    .filter(|r| r.valid_from.0 >= a && (r.valid_from.0 < b || last))
                    .cloned(),
            );
        }
        rows.sort_by_key(|r| (r.range.as_str() != "low", r.valid_from));
        CalTable {
            header: self
                .tables
                .first()
                .map(|t| t.table.header.clone())
                .unwrap_or_default(),
            rows,
        }
    }
}

/// The text that decides whether two tables of one block are the same: the rows
/// and the header lines that give them their meaning (kind, interpolation, range).
/// Parents, parameters and software are not in it: a block's version moves only
/// when its rows change (OUTPUT contract §1).
fn identity(text: &str) -> String {
    let keys = ["kind", "offset_interpolation", RANGE_KEY];
    let header: Vec<String> = calcsv::header(text)
        .into_iter()
        .filter(|(k, _)| keys.contains(&k.as_str()))
        .map(|(k, v)| format!("{k}: {v}"))
        .collect();
    format!("{}\n{}", header.join("\n"), calcsv::rows_section(text))
}

/// Store `table` (its header without `version`, which is set here) as block
/// `first_day`'s next version, unless the block has one with the same rows.
/// Returns the stored table and whether it was written now.
pub fn store(
    dir: &Path,
    sc: Spacecraft,
    inst: Instrument,
    first_day: NaiveDate,
    table: CalTable,
) -> Result<(StoredTable, bool), IoError> {
    store_or_probe(dir, sc, inst, first_day, table, true)
}

/// What [`store`] would give, writing nothing: the stored table identical to
/// `table`, or the new one with the version and path it would be written under.
pub fn probe(
    dir: &Path,
    sc: Spacecraft,
    inst: Instrument,
    first_day: NaiveDate,
    table: CalTable,
) -> Result<(StoredTable, bool), IoError> {
    store_or_probe(dir, sc, inst, first_day, table, false)
}

fn store_or_probe(
    dir: &Path,
    sc: Spacecraft,
    inst: Instrument,
    first_day: NaiveDate,
    mut table: CalTable,
    write: bool,
) -> Result<(StoredTable, bool), IoError> {
    table.header.retain(|(k, _)| k != "version");
    let existing = list_where(dir, sc, inst, |d| d == Some(first_day))?;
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
    let path = dir.join(block_name(sc, inst, first_day, version));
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
            block: Some(first_day),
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
        let day = NaiveDate::from_ymd_opt(2016, 1, 1).unwrap();
        let (s, new) = store(dir.path(), sc, inst, day, table()).unwrap();
        assert!(new && s.table.header_value(calcsv::DATA_HASH_KEY).is_some());
        let text = std::fs::read_to_string(&s.path).unwrap();
        // A table of before the hash line, with the same rows, is found again.
        let old: String = text
            .lines()
            .filter(|l| !l.starts_with("# data_sha256"))
            .map(|l| format!("{l}\n"))
            .collect();
        std::fs::write(&s.path, &old).unwrap();
        let (again, new) = store(dir.path(), sc, inst, day, table()).unwrap();
        assert_eq!((again.version, new), (s.version, false));
        // A changed row under the hash line is refused on reading.
        std::fs::write(&s.path, text.replace("-1.25", "-1.26")).unwrap();
        let e = list(dir.path(), sc, inst).unwrap_err().to_string();
        assert!(e.contains("data_sha256"), "{e}");
    }

    fn block(day: NaiveDate, o1: f64, software: &str) -> CalTable {
        let mut t = table();
        let t0 = Tt2000::from_date(day).unwrap().0;
        let t1 = Tt2000::from_date(day.checked_add_days(chrono::Days::new(2)).unwrap())
            .unwrap()
            .0;
        t.header
            .push((RANGE_KEY.into(), format_range(t0, t1).unwrap()));
        t.header.push(("software".into(), software.into()));
        for r in &mut t.rows {
            r.valid_from = Tt2000(t0);
        }
        t.rows[0].params.o[0] = o1;
        t
    }

    #[test]
    fn each_block_has_its_own_versions_moved_by_its_rows_only() {
        let dir = tempfile::tempdir().unwrap();
        let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
        let d1 = NaiveDate::from_ymd_opt(2016, 1, 1).unwrap();
        let d2 = NaiveDate::from_ymd_opt(2016, 1, 3).unwrap();
        let (a, _) = store(dir.path(), sc, inst, d1, block(d1, 0.1, "x")).unwrap();
        let (b, _) = store(dir.path(), sc, inst, d2, block(d2, 0.1, "x")).unwrap();
        assert_eq!((a.version, b.version), (Version(1, 1, 0), Version(1, 1, 0)));
        assert!(a.path.ends_with("mms1_afg_cal_20160101_v1.1.0.csv"));
        assert_eq!(a.id(), "mms1_afg_cal_20160101@1.1.0");
        // Other software, same rows: the block is kept.
        let (a2, new) = store(dir.path(), sc, inst, d1, block(d1, 0.1, "y")).unwrap();
        assert_eq!((a2.path, new), (a.path.clone(), false));
        // A changed row in the second block moves its version only.
        let (b2, new) = store(dir.path(), sc, inst, d2, block(d2, 0.2, "x")).unwrap();
        assert_eq!((b2.version, new), (Version(1, 2, 0), true));
        let set = TableSet::newest(dir.path(), sc, inst, TableKind::Final).unwrap();
        let day = |d: NaiveDate, k: u64| {
            let d = d.checked_add_days(chrono::Days::new(k)).unwrap();
            let t0 = Tt2000::from_date(d).unwrap();
            let t1 = Tt2000::from_date(d.succ_opt().unwrap()).unwrap();
            set.covering(t0, t1).map(|t| t.path.clone())
        };
        assert_eq!(day(d1, 1), Some(a.path.clone()));
        assert_eq!(day(d2, 0), Some(b2.path.clone()));
        assert_eq!(day(d2, 2), None);
        assert_eq!(
            parse_name("mms1_afg_cal_20160103_v1.2.0.csv", sc, inst),
            Some((Some(d2), Version(1, 2, 0)))
        );
        assert_eq!(
            parse_name("mms1_afg_cal_v1.2.0.csv", sc, inst),
            Some((None, Version(1, 2, 0)))
        );
        assert_eq!(
            parse_name("mms1_afg_cal_2016013_v1.2.0.csv", sc, inst),
            None
        );
    }
}
