//! The fgmcal command line. It parses arguments, runs library calls and renders
//! reports; the science and the formats live in the library.

mod cli;

// mimalloc keeps freed day-sized buffers for the next day instead of giving them
// back to the kernel and faulting them in again: glibc (with a fixed mmap
// threshold) and mimalloc's default 10 ms purge spent a sixth to a quarter of the
// offsets stage zeroing fresh pages. The peak RSS is then the largest working set
// of the work in flight, whatever the days processed (docs/bench.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `mi_option_purge_delay` of mimalloc.h (v2 and v3): -1 never returns freed memory.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

fn main() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets a plain option value; mimalloc reads it on its next purge.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
    }
    std::process::exit(cli::run());
}
