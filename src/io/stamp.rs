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
