//! The L1 archive layout (contract §1): which daily files and priors there are,
//! the highest version per day, and every other file reported as ignored.

use crate::types::{Instrument, Spacecraft, Version};
use chrono::{Datelike, NaiveDate};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The encoding of an L1 daily file (contract §2 and §2a). The reader tells
/// them apart by content; the name's extension only places the file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum L1Format {
    /// NetCDF-4 (`.nc`).
    #[default]
    Nc,
    /// NASA CDF (`.cdf`).
    Cdf,
}

impl L1Format {
    pub fn extension(self) -> &'static str {
        match self {
            L1Format::Nc => "nc",
            L1Format::Cdf => "cdf",
        }
    }
    /// The format a file name's extension stands for.
    pub fn of_name(name: &str) -> Option<L1Format> {
        if name.ends_with(".nc") {
            Some(L1Format::Nc)
        } else if name.ends_with(".cdf") {
            Some(L1Format::Cdf)
        } else {
            None
        }
    }
}

impl std::str::FromStr for L1Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "nc" | "netcdf" => Ok(L1Format::Nc),
            "cdf" => Ok(L1Format::Cdf),
            _ => Err(format!("unknown L1 format '{s}' (nc or cdf)")),
        }
    }
}

impl std::fmt::Display for L1Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.extension())
    }
}

/// The parts of an L1 file name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct L1Name {
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    pub date: NaiveDate,
    pub version: Version,
}

impl L1Name {
    /// The NetCDF-4 file name.
    pub fn file_name(&self) -> String {
        self.file_name_as(L1Format::Nc)
    }
    pub fn file_name_as(&self, format: L1Format) -> String {
        format!(
            "{}_{}_srvy_l1_{}_v{}.{}",
            self.spacecraft,
            self.instrument,
            self.date.format("%Y%m%d"),
            self.version,
            format.extension()
        )
    }
    /// Path of the NetCDF-4 file inside an archive rooted at `root`.
    pub fn archive_path(&self, root: &Path) -> PathBuf {
        self.archive_path_as(root, L1Format::Nc)
    }
    pub fn archive_path_as(&self, root: &Path, format: L1Format) -> PathBuf {
        root.join(self.spacecraft.to_string())
            .join(self.instrument.as_str())
            .join("srvy/l1")
            .join(format!("{:04}", self.date.year()))
            .join(format!("{:02}", self.date.month()))
            .join(self.file_name_as(format))
    }
}

/// Parse `<sc>_<inst>_srvy_l1_<YYYYMMDD>_v<X>.<Y>.<Z>.nc` (or `.cdf`, §2a).
pub fn parse_l1_name(name: &str) -> Option<L1Name> {
    let stem = name
        .strip_suffix(".nc")
        .or_else(|| name.strip_suffix(".cdf"))?;
    let mut p = stem.split('_');
    let sc: Spacecraft = p.next()?.parse().ok()?;
    let inst: Instrument = p.next()?.parse().ok()?;
    if p.next()? != "srvy" || p.next()? != "l1" {
        return None;
    }
    let d = p.next()?;
    if d.len() != 8 {
        return None;
    }
    let date = NaiveDate::parse_from_str(d, "%Y%m%d").ok()?;
    let version: Version = p.next()?.strip_prefix('v')?.parse().ok()?;
    if p.next().is_some() {
        return None;
    }
    Some(L1Name {
        spacecraft: sc,
        instrument: inst,
        date,
        version,
    })
}

/// Parse `<sc>_<inst>_prior_cal_v<X>.<Y>.<Z>.csv`.
pub fn parse_prior_name(name: &str) -> Option<(Spacecraft, Instrument, Version)> {
    let stem = name.strip_suffix(".csv")?;
    let mut p = stem.split('_');
    let sc: Spacecraft = p.next()?.parse().ok()?;
    let inst: Instrument = p.next()?.parse().ok()?;
    if p.next()? != "prior" || p.next()? != "cal" {
        return None;
    }
    let version: Version = p.next()?.strip_prefix('v')?.parse().ok()?;
    if p.next().is_some() {
        return None;
    }
    Some((sc, inst, version))
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DayFile {
    pub path: PathBuf,
    pub version: Version,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ignored {
    pub path: PathBuf,
    pub reason: String,
}

/// What an archive holds: for each spacecraft and instrument the chosen file of each
/// day and the chosen prior; everything passed over, with the reason.
#[derive(Clone, Debug, Default)]
pub struct Archive {
    pub root: PathBuf,
    pub days: BTreeMap<(Spacecraft, Instrument), BTreeMap<NaiveDate, DayFile>>,
    pub priors: BTreeMap<(Spacecraft, Instrument), DayFile>,
    pub ignored: Vec<Ignored>,
}

impl Archive {
    /// Scan `root`. Only I/O errors on the root itself are fatal.
    pub fn scan(root: &Path) -> std::io::Result<Archive> {
        let mut a = Archive {
            root: root.to_path_buf(),
            ..Default::default()
        };
        let files = walk(root, &mut a.ignored)?;
        for path in files {
            let rel = path.strip_prefix(root).unwrap_or(&path).to_path_buf();
            let parts: Vec<String> = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            let name = parts.last().cloned().unwrap_or_default();
            if let Some(n) = parse_l1_name(&name) {
                let fmt = L1Format::of_name(&name).unwrap_or_default();
                let expect: Vec<String> = n
                    .archive_path_as(Path::new(""), fmt)
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                if parts != expect {
                    a.ignored.push(Ignored {
                        path,
                        reason: format!(
                            "L1 file outside its place (expected {})",
                            expect.join("/")
                        ),
                    });
                    continue;
                }
                let days = a.days.entry((n.spacecraft, n.instrument)).or_default();
                a.ignored.extend(choose(days, n.date, path, n.version));
            } else if let Some((sc, inst, v)) = parse_prior_name(&name) {
                let expect = [sc.to_string(), inst.to_string(), "cal".into(), name.clone()];
                if parts != expect {
                    a.ignored.push(Ignored {
                        path,
                        reason: format!("prior outside its place (expected {})", expect.join("/")),
                    });
                    continue;
                }
                let slot = a.priors.entry((sc, inst));
                match slot {
                    std::collections::btree_map::Entry::Vacant(e) => {
                        e.insert(DayFile { path, version: v });
                    }
                    std::collections::btree_map::Entry::Occupied(mut e) => {
                        let (keep, drop) = if v > e.get().version {
                            (DayFile { path, version: v }, e.get().clone())
                        } else {
                            (e.get().clone(), DayFile { path, version: v })
                        };
                        e.insert(keep.clone());
                        a.ignored.push(Ignored {
                            path: drop.path,
                            reason: format!("superseded by prior v{}", keep.version),
                        });
                    }
                }
            } else {
                a.ignored.push(Ignored {
                    path,
                    reason: "not an L1 file or prior calibration of the contract layout".into(),
                });
            }
        }
        Ok(a)
    }

    /// Number of chosen daily files.
    pub fn n_days(&self) -> usize {
        self.days.values().map(|d| d.len()).sum()
    }

    /// The archive as a source of work: refused, with the root, the layout expected
    /// and every file passed over, when it holds no L1 daily file.
    pub fn require_days(&self) -> Result<(), NoL1Files> {
        if self.n_days() > 0 {
            return Ok(());
        }
        Err(NoL1Files {
            root: self.root.clone(),
            ignored: self.ignored.clone(),
        })
    }
}

/// The layout of contract §1, as a user needs it to place files.
pub const LAYOUT: &str = "  <root>/mms<N>/<afg|dfg>/srvy/l1/<YYYY>/<MM>/mms<N>_<afg|dfg>_srvy_l1_<YYYYMMDD>_v<X>.<Y>.<Z>.nc (or .cdf)
  <root>/mms<N>/<afg|dfg>/cal/mms<N>_<afg|dfg>_prior_cal_v<X>.<Y>.<Z>.csv";

/// An archive root without a single L1 daily file of the contract layout.
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
pub struct NoL1Files {
    pub root: PathBuf,
    pub ignored: Vec<Ignored>,
}

impl std::fmt::Display for NoL1Files {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The first files passed over say what is wrong; the count says how much.
        const SHOWN: usize = 20;
        write!(
            f,
            "{}: no L1 daily file found under this root. The layout expected (contract §1):\n{LAYOUT}",
            self.root.display()
        )?;
        if self.ignored.is_empty() {
            write!(f, "\nThe root holds no files at all.")?;
        } else {
            write!(f, "\n{} file(s) found and ignored:", self.ignored.len())?;
            for i in self.ignored.iter().take(SHOWN) {
                write!(f, "\n  {}: {}", i.path.display(), i.reason)?;
            }
            if self.ignored.len() > SHOWN {
                write!(f, "\n  ... and {} more", self.ignored.len() - SHOWN)?;
            }
        }
        Ok(())
    }
}

/// The highest version of a day wins, whatever its format. The same version in
/// both formats keeps the day (the reader refuses it as ambiguous, naming both
/// files: [`same_version_other_format`]) and lists the other file as ignored.
fn choose(
    days: &mut BTreeMap<NaiveDate, DayFile>,
    date: NaiveDate,
    path: PathBuf,
    version: Version,
) -> Option<Ignored> {
    match days.get(&date) {
        Some(cur) if version == cur.version && cur.path != path => Some(Ignored {
            reason: format!(
                "v{version} in two formats: the day is ambiguous and refused (see {})",
                cur.path.display()
            ),
            path,
        }),
        None => {
            days.insert(date, DayFile { path, version });
            None
        }
        Some(cur) if version > cur.version => {
            let old = cur.clone();
            days.insert(date, DayFile { path, version });
            Some(Ignored {
                path: old.path,
                reason: format!("superseded by v{version}"),
            })
        }
        Some(cur) => Some(Ignored {
            path,
            reason: format!("superseded by v{}", cur.version),
        }),
    }
}

/// The file of the same day and version in the other format, beside `path`.
pub fn same_version_other_format(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?.to_str()?;
    let fmt = L1Format::of_name(name)?;
    let n = parse_l1_name(name)?;
    let other = match fmt {
        L1Format::Nc => L1Format::Cdf,
        L1Format::Cdf => L1Format::Nc,
    };
    let p = path.with_file_name(n.file_name_as(other));
    p.is_file().then_some(p)
}

/// Every file under `root`, sorted. A sub-directory or entry that cannot be read
/// is passed over with the reason; only an unreadable root is fatal.
fn walk(root: &Path, ignored: &mut Vec<Ignored>) -> std::io::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for e in walkdir::WalkDir::new(root)
        .follow_links(true)
        .sort_by_file_name()
    {
        match e {
            Ok(e) if e.file_type().is_file() => files.push(e.into_path()),
            Ok(_) => {}
            Err(e) if e.depth() == 0 => {
                return Err(e
                    .into_io_error()
                    .unwrap_or_else(|| std::io::Error::other("cannot walk the root")))
            }
            Err(e) => ignored.push(Ignored {
                path: e
                    .path()
                    .map_or_else(|| root.to_path_buf(), Path::to_path_buf),
                reason: format!("cannot be read: {e}"),
            }),
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn names() {
        let n = parse_l1_name("mms3_afg_srvy_l1_20160702_v1.10.0.nc").unwrap();
        assert_eq!(n.version, Version(1, 10, 0));
        assert_eq!(n.file_name(), "mms3_afg_srvy_l1_20160702_v1.10.0.nc");
        assert!(parse_l1_name("mms3_afg_srvy_l1_2016072_v1.0.0.nc").is_none());
        assert!(parse_l1_name("mms5_afg_srvy_l1_20160702_v1.0.0.nc").is_none());
        assert!(parse_l1_name("mms3_afg_brst_l1_20160702_v1.0.0.nc").is_none());
        assert!(parse_prior_name("mms3_afg_prior_cal_v1.0.0.csv").is_some());
        let c = parse_l1_name("mms3_afg_srvy_l1_20160702_v1.10.0.cdf").unwrap();
        assert_eq!(c, n);
        assert_eq!(
            c.file_name_as(L1Format::Cdf),
            "mms3_afg_srvy_l1_20160702_v1.10.0.cdf"
        );
        assert!(parse_l1_name("mms3_afg_srvy_l1_20160702_v1.10.0.h5").is_none());
    }
}
