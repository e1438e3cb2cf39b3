//! Child processes for tests that also write HDF5 files in-process.
//!
//! Tests of one binary run on parallel threads. HDF5 and libnetcdf open files
//! without O_CLOEXEC and take a flock on them; a child spawned by another test at
//! that moment inherits the descriptor and keeps the lock for its whole life, so
//! the writer's next open of its own file fails ("unable to lock file, errno =
//! 11"). Here every inherited descriptor is marked close-on-exec in the child, so
//! none outlives the exec.

use std::ffi::OsStr;
use std::os::unix::process::CommandExt;
use std::process::Command;

/// `Command::new(program)` whose child closes, at exec, every descriptor but
/// stdin, stdout and stderr.
pub fn command(program: impl AsRef<OsStr>) -> Command {
    let mut c = Command::new(program);
    // SAFETY: close_range is async-signal-safe and touches no memory of the parent.
    unsafe {
        c.pre_exec(|| {
            const CLOSE_RANGE_CLOEXEC: libc::c_uint = 1 << 2;
            // On kernels before 5.11 this fails and the child inherits as before.
            libc::syscall(libc::SYS_close_range, 3u32, u32::MAX, CLOSE_RANGE_CLOEXEC);
            Ok(())
        });
    }
    c
}
