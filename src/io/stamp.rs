//! What identifies one state of a file's content, for caches that must notice a
//! rewrite: device, inode, size, and the modification and status-change times to
//! the nanosecond (a rewrite, a rename onto the path or a touch changes one).

use std::path::Path;

pub type FileStamp = (u64, u64, u64, i64, i64, i64, i64);

/// The file's stamp, `None` where it cannot be read.
pub fn stamp(path: &Path) -> Option<FileStamp> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(path).ok()?;
    Some((
        m.dev(),
        m.ino(),
        m.size(),
        m.mtime(),
        m.mtime_nsec(),
        m.ctime(),
        m.ctime_nsec(),
    ))
}

/// `read()` of the file at `path`, with the stamp under which its result may be
/// remembered: the file's stamp, where it was the same before and after the read
/// (`None` if it changed meanwhile or cannot be stamped).
pub fn read_stable<T, E>(
    path: &Path,
    read: impl FnOnce() -> Result<T, E>,
) -> Result<(T, Option<FileStamp>), E> {
    let before = stamp(path);
    let r = read()?;
    Ok((r, before.filter(|s| stamp(path).as_ref() == Some(s))))
}
