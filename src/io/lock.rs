//! The lock on an output tree: `flock` on `<out>/.lock`, held for the life of the
//! run. The kernel releases it when the process ends, however it ends, so a lock
//! cannot go stale. The file stays; it holds the pid of the last holder, for the
//! message of a refused run only.
//!
//! A flock belongs to the open file description, and a child forked by any thread
//! holds a copy of every descriptor until its exec closes it. A run that starts
//! while another thread is spawning can therefore find its own process's previous
//! lock still held for that moment. Trees locked in this process are kept in a
//! registry, so a second lock of one is refused at once; a flock held with our pid
//! written in it and no entry in the registry is such a copy, and is waited for.

use super::IoError;
use std::collections::HashSet;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Output trees (canonical paths) locked by this process.
static HELD: Mutex<Option<HashSet<PathBuf>>> = Mutex::new(None);

/// How long a copy of our own descriptor in a child between fork and exec is
/// waited for: that window is short, but a loaded machine may not run the child.
const OWN_COPY_WAIT: Duration = Duration::from_secs(10);

/// The lock file's name in an output tree.
pub const LOCK_NAME: &str = ".lock";

/// Holds the lock on `<out>` until dropped (or the process ends).
#[derive(Debug)]
pub struct OutLock {
    // Declared before `_held`: the flock is released before the registry entry.
    _file: File,
    path: PathBuf,
    _held: Held,
}

/// This process's registry entry for one tree, removed on drop.
#[derive(Debug)]
struct Held(PathBuf);

impl Held {
    fn reserve(key: PathBuf) -> Option<Held> {
        let mut held = HELD.lock().unwrap_or_else(|p| p.into_inner());
        // Not `then_some`: a Held built and dropped here would lock HELD again.
        if held.get_or_insert_with(HashSet::new).insert(key.clone()) {
            Some(Held(key))
        } else {
            None
        }
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        let mut held = HELD.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(h) = held.as_mut() {
            h.remove(&self.0);
        }
    }
}

impl OutLock {
    /// Take the lock, or fail with [`IoError::Locked`] if another process (or
    /// another run in this one) holds it.
    pub fn take(out: &Path) -> Result<OutLock, IoError> {
        std::fs::create_dir_all(out).map_err(|e| IoError::io(out, e))?;
        let path = out.join(LOCK_NAME);
        let me = std::process::id();
        let key = out.canonicalize().map_err(|e| IoError::io(out, e))?;
        let Some(held) = Held::reserve(key) else {
            return Err(IoError::Locked {
                path,
                holder: Some(me),
            });
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| IoError::io(&path, e))?;
        let t0 = Instant::now();
        loop {
            match file.try_lock() {
                Ok(()) => break,
                // Our pid, and no run of ours holds it: a forked child's copy.
                Err(TryLockError::WouldBlock) => match holder(&mut file) {
                    Some(h) if h == me && t0.elapsed() < OWN_COPY_WAIT => {
                        std::thread::sleep(Duration::from_millis(5))
                    }
                    holder => return Err(IoError::Locked { holder, path }),
                },
                Err(TryLockError::Error(e)) => return Err(IoError::io(&path, e)),
            }
        }
        let pid = me.to_string();
        let write = |f: &mut File| -> std::io::Result<()> {
            f.set_len(0)?;
            f.seek(SeekFrom::Start(0))?;
            f.write_all(pid.as_bytes())?;
            f.write_all(b"\n")
        };
        write(&mut file).map_err(|e| IoError::io(&path, e))?;
        Ok(OutLock {
            _file: file,
            path,
            _held: held,
        })
    }

    /// Check that the lock on `out` is held, by process `pid`: a worker process
    /// runs only under its parent's lock.
    pub fn check_held_by(out: &Path, pid: u32) -> Result<(), IoError> {
        let path = out.join(LOCK_NAME);
        let not_held = |detail: String| IoError::Read {
            path: path.clone(),
            detail: format!("{detail}: a worker runs only under its parent's lock (process {pid})"),
        };
        let mut file = File::open(&path).map_err(|e| IoError::io(&path, e))?;
        match file.try_lock_shared() {
            Ok(()) => Err(not_held("not locked".into())),
            Err(TryLockError::WouldBlock) => match holder(&mut file) {
                Some(h) if h == pid => Ok(()),
                h => Err(not_held(format!("held by process {h:?}"))),
            },
            Err(TryLockError::Error(e)) => Err(IoError::io(&path, e)),
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Let the process `c` starts share this lock: it inherits the locked file
    /// description, and the kernel releases the lock only when this process and
    /// every such child have ended. A worker that outlives a killed parent for a
    /// moment therefore still keeps the next run out.
    pub fn share_with(&self, c: &mut std::process::Command) {
        use std::os::fd::AsRawFd;
        use std::os::unix::process::CommandExt;
        let fd = self._file.as_raw_fd();
        // SAFETY: fcntl is async-signal-safe; the closure allocates nothing. It
        // clears close-on-exec on the child's copy of the descriptor only.
        unsafe {
            c.pre_exec(move || {
                if libc::fcntl(fd, libc::F_SETFD, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
}

/// The pid written by the holder (None while it is being written).
fn holder(file: &mut File) -> Option<u32> {
    let mut s = String::new();
    file.seek(SeekFrom::Start(0)).ok()?;
    file.read_to_string(&mut s).ok()?;
    s.trim().parse().ok()
}
