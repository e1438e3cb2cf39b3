//! The fgmcal command line. It parses arguments, runs library calls and renders
//! reports; the science and the formats live in the library.

mod cli;

fn main() {
    // Day-sized buffers straight from mmap and back to the system on free: glibc's
    // adaptive threshold keeps them in the heap instead, and the peak RSS then
    // creeps up with the days processed (measured in docs/bench.md).
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: called first, before any other thread or allocation of ours.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
    std::process::exit(cli::run());
}
