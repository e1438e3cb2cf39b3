//! Nothing half-written is ever visible: files are written under a temporary name
//! in the target directory and renamed into place once complete.

use super::IoError;
use std::path::{Path, PathBuf};

/// A temporary sibling of `target`; removed on drop unless committed.
pub struct AtomicPath {
    target: PathBuf,
    tmp: PathBuf,
    done: bool,
}

impl AtomicPath {
    pub fn new(target: &Path) -> Result<Self, IoError> {
        let dir = target.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| IoError::io(dir, e))?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| IoError::Schema(format!("{} has no file name", target.display())))?;
        let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
        Ok(AtomicPath {
            target: target.to_path_buf(),
            tmp,
            done: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Flush the temporary file to disk and rename it over the target.
    pub fn commit(mut self) -> Result<(), IoError> {
        if let Ok(f) = std::fs::File::open(&self.tmp) {
            f.sync_all().map_err(|e| IoError::io(&self.tmp, e))?;
        }
        std::fs::rename(&self.tmp, &self.target).map_err(|e| IoError::io(&self.target, e))?;
        self.done = true;
        Ok(())
    }
}

impl Drop for AtomicPath {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Write bytes atomically.
pub fn write_bytes(target: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let tmp = AtomicPath::new(target)?;
    std::fs::write(tmp.path(), bytes).map_err(|e| IoError::io(tmp.path(), e))?;
    tmp.commit()
}
