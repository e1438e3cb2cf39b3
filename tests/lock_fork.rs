//! Its own binary: its child holds every descriptor of the process (HDF5's too) for 300 ms.
//!
//! The output tree's lock against a forked child's copy of its descriptor (`io::lock`).

#[path = "it/support/mod.rs"]
mod support;

use fgmcal::io::lock::OutLock;

/// A child forked by another thread holds a copy of the lock's descriptor until its
/// exec: a run that follows ours in this process waits for that, not fails.
#[test]
fn lock_outlives_a_forked_copy_only_until_exec() {
    use std::os::unix::process::CommandExt;
    let out = support::tmpdir("reprocess-lock-fork");
    let held = OutLock::take(&out).unwrap();
    // The child says on this pipe that it has forked, then sleeps before its exec.
    let mut fds = [0i32; 2];
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    let [rd, wr] = fds;
    let child = std::thread::spawn(move || {
        let mut c = std::process::Command::new("true");
        // SAFETY: write and nanosleep are async-signal-safe.
        unsafe {
            c.pre_exec(move || {
                libc::write(wr, b"f".as_ptr().cast(), 1);
                let t = libc::timespec {
                    tv_sec: 0,
                    tv_nsec: 300_000_000,
                };
                libc::nanosleep(&t, std::ptr::null_mut());
                Ok(())
            });
        }
        c.status().unwrap()
    });
    let mut b = [0u8; 1];
    assert_eq!(unsafe { libc::read(rd, b.as_mut_ptr().cast(), 1) }, 1);
    drop(held);
    let t = std::time::Instant::now();
    let again = OutLock::take(&out).unwrap();
    let waited = t.elapsed();
    assert!(child.join().unwrap().success());
    // It did meet the child's copy (and a second take is still refused at once).
    assert!(waited > std::time::Duration::from_millis(50), "{waited:?}");
    assert!(OutLock::take(&out).is_err());
    drop(again);
    unsafe {
        libc::close(rd);
        libc::close(wr);
    }
}
