//! The fgmcal command line. It parses arguments, runs library calls and renders
//! reports; the science and the formats live in the library.

mod cli;

// mimalloc keeps freed day-sized buffers for the next day instead of giving them
// back to the kernel and faulting them in again (glibc with a fixed mmap threshold
// spent a quarter of the offsets stage in page faults), and returns what stays
// unused, so the peak RSS does not creep up with the days processed (docs/bench.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    std::process::exit(cli::run());
}
