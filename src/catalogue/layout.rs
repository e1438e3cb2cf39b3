//! What a path of the output tree is (OUTPUT contract §1, docs/products.md), and
//! which archive root a recorded path is relative to.

use crate::l1::{parse_l1_name, parse_prior_name};
use crate::types::Version;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FileKind {
    /// An L2pre or L2 daily product (`level` is `l2pre` or `l2`).
    Product {
        level: String,
        format: String,
        day: String,
    },
    Offsets {
        orbit: i64,
    },
    Table,
}

/// A file of the output tree, named by its path relative to the output root.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutFile {
    pub kind: FileKind,
    /// Relative path as stored in the catalogue ('/'-separated).
    pub rel: String,
    pub sc: String,
    pub instrument: String,
    pub version: String,
    /// False under `superseded/`.
    pub current: bool,
}

impl OutFile {
    /// `l2pre`, `l2`, `offsets` or `table`.
    pub fn kind_name(&self) -> &str {
        match &self.kind {
            FileKind::Product { level, .. } => level,
            FileKind::Offsets { .. } => "offsets",
            FileKind::Table => "table",
        }
    }
}

/// '/'-joined components of a relative path (None if it is not plain UTF-8 parts).
pub fn rel_string(rel: &Path) -> Option<String> {
    let parts: Option<Vec<&str>> = rel
        .components()
        .map(|c| match c {
            std::path::Component::Normal(s) => s.to_str(),
            _ => None,
        })
        .collect();
    parts.map(|p| p.join("/"))
}

/// Classify a path relative to the output root; None for anything else (the
/// catalogue itself, temporary files, reports).
pub fn classify(rel: &str) -> Option<OutFile> {
    let (current, live) = match rel.strip_prefix("superseded/") {
        Some(r) => (false, r),
        None => (true, rel),
    };
    let parts: Vec<&str> = live.split('/').collect();
    let name = *parts.last()?;
    if name.starts_with('.') {
        return None;
    }
    let mk = |kind, sc: &str, inst: &str, version: Version| OutFile {
        kind,
        rel: rel.to_string(),
        sc: sc.to_string(),
        instrument: inst.to_string(),
        version: version.to_string(),
        current,
    };
    match parts.as_slice() {
        [sc, inst, "cal", _] => {
            let (_, v) = crate::io::calstore::parse_name(name, sc, inst)?;
            Some(mk(FileKind::Table, sc, inst, v))
        }
        [sc, inst, "offsets", _] => {
            let rest = name
                .strip_prefix(&format!("{sc}_{inst}_offsets_orbit"))?
                .strip_suffix(".nc")?;
            let (orbit, v) = rest.split_once("_v")?;
            Some(mk(
                FileKind::Offsets {
                    orbit: orbit.parse().ok()?,
                },
                sc,
                inst,
                v.parse().ok()?,
            ))
        }
        [sc, inst, "srvy", level @ ("l2pre" | "l2"), yyyy, mm, _] => {
            let (stem, ext) = name.rsplit_once('.')?;
            if !matches!(ext, "nc" | "cdf" | "h5") {
                return None;
            }
            let (head, v) = stem.rsplit_once("_v")?;
            let day = head.strip_prefix(&format!("{sc}_{inst}_srvy_{level}_"))?;
            let date = chrono::NaiveDate::parse_from_str(day, "%Y%m%d").ok()?;
            if date.format("%Y").to_string() != *yyyy || date.format("%m").to_string() != *mm {
                return None;
            }
            Some(mk(
                FileKind::Product {
                    level: level.to_string(),
                    format: ext.to_string(),
                    day: date.format("%Y-%m-%d").to_string(),
                },
                sc,
                inst,
                v.parse().ok()?,
            ))
        }
        _ => None,
    }
}

/// The archive root a recorded path belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Root {
    /// The L1 archive: L1 files and priors (the L1 contract's names).
    L1,
    /// The output tree: dynamic-offset products and tables.
    Out,
}

impl Root {
    pub fn as_str(self) -> &'static str {
        match self {
            Root::L1 => "l1",
            Root::Out => "out",
        }
    }
    /// Recorded paths carry no root; the file name tells, as both layouts are fixed
    /// by the contracts.
    pub fn of(path: &str) -> Root {
        let name = path.rsplit('/').next().unwrap_or(path);
        if parse_l1_name(name).is_some() || parse_prior_name(name).is_some() {
            Root::L1
        } else {
            Root::Out
        }
    }
}

/// The output root of a file of the output tree: the nearest ancestor relative to
/// which the file classifies (stepping over `superseded/`).
pub fn infer_out_root(file: &Path) -> Option<(PathBuf, OutFile)> {
    let abs = std::path::absolute(file).ok()?;
    for a in abs.ancestors().skip(1) {
        let Some(rel) = abs.strip_prefix(a).ok().and_then(rel_string) else {
            continue;
        };
        if let Some(f) = classify(&rel) {
            if a.file_name().is_some_and(|n| n == "superseded") {
                let up = a.parent()?;
                let rel = rel_string(abs.strip_prefix(up).ok()?)?;
                return classify(&rel).map(|f| (up.to_path_buf(), f));
            }
            return Some((a.to_path_buf(), f));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_the_output_layout() {
        let p = classify("mms1/fgm/srvy/l2/2016/07/mms1_fgm_srvy_l2_20160703_v1.2.0.cdf").unwrap();
        assert_eq!(p.kind_name(), "l2");
        assert_eq!(p.version, "1.2.0");
        assert!(p.current);
        let s = classify(
            "superseded/mms1/afg/srvy/l2pre/2016/07/mms1_afg_srvy_l2pre_20160703_v1.1.0.nc",
        )
        .unwrap();
        assert!(!s.current);
        let o = classify("mms1/afg/offsets/mms1_afg_offsets_orbit00012_v1.0.0.nc").unwrap();
        assert_eq!(o.kind, FileKind::Offsets { orbit: 12 });
        assert_eq!(
            classify("mms1/afg/cal/mms1_afg_cal_v1.3.0.csv")
                .unwrap()
                .kind,
            FileKind::Table
        );
        let b = classify("mms1/afg/cal/mms1_afg_cal_20160121_v1.3.0.csv").unwrap();
        assert_eq!((b.kind, b.version.as_str()), (FileKind::Table, "1.3.0"));
        assert!(classify("mms1/afg/cal/mms1_afg_cal_2016012_v1.3.0.csv").is_none());
        assert!(classify("mms1/afg/cal/.mms1_afg_cal_v1.3.0.csv.77.tmp").is_none());
        assert!(classify("catalogue.sqlite").is_none());
        assert!(
            classify("mms1/fgm/srvy/l2/2016/08/mms1_fgm_srvy_l2_20160703_v1.2.0.cdf").is_none()
        );
        assert_eq!(
            Root::of("mms1/afg/srvy/l1/2016/07/mms1_afg_srvy_l1_20160705_v1.0.0.nc"),
            Root::L1
        );
        assert_eq!(
            Root::of("mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv"),
            Root::L1
        );
        assert_eq!(
            Root::of("mms1/afg/offsets/mms1_afg_offsets_orbit00012_v1.0.0.nc"),
            Root::Out
        );
    }

    #[test]
    fn finds_the_output_root() {
        let (r, f) = infer_out_root(Path::new(
            "/x/out/superseded/mms1/afg/srvy/l2pre/2016/07/mms1_afg_srvy_l2pre_20160703_v1.1.0.nc",
        ))
        .unwrap();
        assert_eq!(r, Path::new("/x/out"));
        assert!(!f.current);
        let (r, _) =
            infer_out_root(Path::new("/x/out/mms1/afg/cal/mms1_afg_cal_v1.3.0.csv")).unwrap();
        assert_eq!(r, Path::new("/x/out"));
    }
}
