//! Nothing half-written is ever visible: files are written under a temporary name
//! in the target directory and renamed into place once complete.

use super::IoError;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

/// Told of every file committed or moved under its output root, so that a record
/// of the file (the catalogue) is written in the same transaction as the rename.
pub trait CommitHook: Send + Sync {
    /// `tmp` is complete and about to become `target`. The hook calls `rename`
    /// exactly once and returns its error, if any, undoing its own record.
    fn commit(
        &self,
        tmp: &Path,
        target: &Path,
        rename: &mut dyn FnMut() -> Result<(), IoError>,
    ) -> Result<(), IoError>;
    /// `from` is about to move to `to` (a superseded product).
    fn moved(
        &self,
        from: &Path,
        to: &Path,
        rename: &mut dyn FnMut() -> Result<(), IoError>,
    ) -> Result<(), IoError>;
}

type Hooks = RwLock<Vec<(u64, PathBuf, Arc<dyn CommitHook>)>>;

// Hooks are keyed by output root rather than passed down every writer: each
// writer stays as it is, and runs on other trees (tests in one process) are not
// affected.
static HOOKS: Hooks = RwLock::new(Vec::new());

/// Removes its hook when dropped.
pub struct HookGuard(u64);

impl Drop for HookGuard {
    fn drop(&mut self) {
        if let Ok(mut h) = HOOKS.write() {
            h.retain(|(id, _, _)| *id != self.0);
        }
    }
}

/// Send every commit and move under `root` through `hook` while the guard lives.
pub fn register_hook(root: &Path, hook: Arc<dyn CommitHook>) -> HookGuard {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let id = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let root = std::path::absolute(root).unwrap_or_else(|_| root.to_path_buf());
    if let Ok(mut h) = HOOKS.write() {
        h.push((id, root, hook));
    }
    HookGuard(id)
}

fn hook_for(target: &Path) -> Option<Arc<dyn CommitHook>> {
    let h = HOOKS.read().ok()?;
    if h.is_empty() {
        return None;
    }
    let t = std::path::absolute(target).ok()?;
    h.iter()
        .rev()
        .find(|(_, root, _)| t.starts_with(root))
        .map(|(_, _, k)| k.clone())
}

/// Move a file (renaming it), telling the hook of its root, if any.
pub fn move_file(from: &Path, to: &Path) -> Result<(), IoError> {
    let mut rename = || std::fs::rename(from, to).map_err(|e| IoError::io(to, e));
    match hook_for(from) {
        Some(h) => h.moved(from, to, &mut rename),
        None => rename(),
    }
}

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
        let tmp = dir.join(temp_name(&name));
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
        let (tmp, target) = (self.tmp.clone(), self.target.clone());
        let mut rename = || std::fs::rename(&tmp, &target).map_err(|e| IoError::io(&target, e));
        match hook_for(&self.target) {
            Some(h) => h.commit(&self.tmp, &self.target, &mut rename)?,
            None => rename()?,
        }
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

/// The temporary sibling of a file named `name`: `.<name>.<pid>.tmp`.
pub fn temp_name(name: &str) -> String {
    format!(".{name}.{}.tmp", std::process::id())
}

/// A name that [`temp_name`] gives (of any process).
pub fn is_temp_name(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) else {
        return false;
    };
    match rest.rsplit_once('.') {
        Some((stem, pid)) => {
            !stem.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
        }
        None => false,
    }
}

/// The temporary files of any process under `dir`, in path order.
pub fn temp_files_under(dir: &Path) -> Vec<PathBuf> {
    walkdir::WalkDir::new(dir)
        .sort_by_file_name()
        .into_iter()
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_file() && is_temp_name(&e.file_name().to_string_lossy()))
        .map(|e| e.into_path())
        .collect()
}
