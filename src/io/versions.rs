//! The versions of one file of the output tree (OUTPUT contract §1): a version,
//! once written, never changes. A changed file gets a new version; the older one
//! moves to `<out>/superseded/<same relative path>`, so that the live tree holds
//! one version per slot and audit can still read every old one.

use super::atomic;
use super::IoError;
use crate::types::Version;
use std::path::{Path, PathBuf};

/// The file names in `dir` (none where it cannot be read).
pub fn names_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir).map_or_else(
        |_| Vec::new(),
        |rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        },
    )
}

/// One file slot: every version of `<dir>/<stem>_v<X>.<Y>.<Z>.<ext>`, live and
/// superseded.
#[derive(Clone, Debug)]
pub struct Slot {
    /// The live directory.
    pub dir: PathBuf,
    /// Its mirror under `<out>/superseded/`.
    pub superseded_dir: PathBuf,
    /// The name up to and without `_v`.
    pub stem: String,
    pub ext: String,
}

impl Slot {
    /// The slot of `stem` and `ext` in `dir`, which lies under the output root `out`.
    pub fn new(out: &Path, dir: &Path, stem: &str, ext: &str) -> Slot {
        let rel = dir.strip_prefix(out).unwrap_or(dir);
        Slot {
            dir: dir.to_path_buf(),
            superseded_dir: out.join("superseded").join(rel),
            stem: stem.to_string(),
            ext: ext.to_string(),
        }
    }

    pub fn name(&self, v: Version) -> String {
        format!("{}_v{v}.{}", self.stem, self.ext)
    }

    pub fn path(&self, v: Version) -> PathBuf {
        self.dir.join(self.name(v))
    }

    fn parse(&self, name: &str) -> Option<Version> {
        name.strip_prefix(&self.stem)?
            .strip_prefix("_v")?
            .strip_suffix(&format!(".{}", self.ext))?
            .parse()
            .ok()
    }

    fn versions_in(&self, dir: &Path) -> Vec<(Version, PathBuf)> {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return Vec::new();
        };
        let mut v: Vec<(Version, PathBuf)> = rd
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                self.parse(&name).map(|v| (v, e.path()))
            })
            .collect();
        v.sort();
        v
    }

    /// [`Slot::newest_live`] from a listing of the live directory ([`names_in`]),
    /// for many slots of one directory: one listing, not one per slot.
    pub fn newest_live_in(&self, names: &[String]) -> Option<(Version, PathBuf)> {
        names
            .iter()
            .filter_map(|n| self.parse(n).map(|v| (v, self.dir.join(n))))
            .max()
    }

    /// The live versions, oldest first.
    pub fn live(&self) -> Vec<(Version, PathBuf)> {
        self.versions_in(&self.dir)
    }

    /// The newest live version.
    pub fn newest_live(&self) -> Option<(Version, PathBuf)> {
        self.live().pop()
    }

    /// Every version ever written, live or superseded.
    pub fn all(&self) -> Vec<Version> {
        let mut v: Vec<Version> = self
            .live()
            .into_iter()
            .chain(self.versions_in(&self.superseded_dir))
            .map(|(v, _)| v)
            .collect();
        v.sort();
        v.dedup();
        v
    }

    /// Move every live version but `keep` to `superseded/` (through `io::atomic`,
    /// so that the catalogue records the move). A different file of the same version
    /// already superseded is an error: a version is never changed.
    pub fn supersede_all_but(&self, keep: Version) -> Result<Vec<PathBuf>, IoError> {
        let mut moved = Vec::new();
        for (v, p) in self.live() {
            if v == keep {
                continue;
            }
            std::fs::create_dir_all(&self.superseded_dir)
                .map_err(|e| IoError::io(&self.superseded_dir, e))?;
            let dest = self.superseded_dir.join(self.name(v));
            if dest.exists() {
                let same = std::fs::read(&dest).ok() == std::fs::read(&p).ok();
                if !same {
                    return Err(IoError::Schema(format!(
                        "{}: a different file of this version is already superseded at {}; a version is never changed: move one of them out of the tree",
                        p.display(),
                        dest.display()
                    )));
                }
            }
            atomic::move_file(&p, &dest)?;
            moved.push(dest);
        }
        Ok(moved)
    }
}

/// The next free version X.Y.Z for format `x` and table version `y` among the
/// versions of every slot in `slots` (the formats of one product share versions):
/// Z one above the highest written with the same X and Y, or 0.
pub fn next_version<'a>(slots: impl IntoIterator<Item = &'a Slot>, x: u32, y: u32) -> Version {
    let z = slots
        .into_iter()
        .flat_map(|s| s.all())
        .filter(|v| v.0 == x && v.1 == y)
        .map(|v| v.2 + 1)
        .max()
        .unwrap_or(0);
    Version(x, y, z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_version_counts_live_and_superseded() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path();
        let dir = out.join("mms1/afg/offsets");
        std::fs::create_dir_all(&dir).unwrap();
        let s = Slot::new(out, &dir, "mms1_afg_offsets_orbit00012", "nc");
        assert_eq!(
            next_version(std::slice::from_ref(&s), 1, 0),
            Version(1, 0, 0)
        );
        std::fs::write(s.path(Version(1, 0, 0)), b"a").unwrap();
        std::fs::write(s.path(Version(1, 0, 1)), b"b").unwrap();
        // Another slot's files do not count.
        std::fs::write(dir.join("mms1_afg_offsets_orbit00013_v1.0.7.nc"), b"c").unwrap();
        assert_eq!(s.newest_live().unwrap().0, Version(1, 0, 1));
        let moved = s.supersede_all_but(Version(1, 0, 1)).unwrap();
        assert_eq!(moved.len(), 1);
        assert!(
            moved[0].ends_with("superseded/mms1/afg/offsets/mms1_afg_offsets_orbit00012_v1.0.0.nc")
        );
        assert_eq!(s.live().len(), 1);
        std::fs::remove_file(s.path(Version(1, 0, 1))).unwrap();
        // v1.0.0 is only superseded now, and still counts.
        assert_eq!(next_version([&s], 1, 0), Version(1, 0, 1));
    }
}
