//! The fgmcal command line. It parses arguments, runs library calls and renders
//! reports; the science and the formats live in the library.

mod cli;

fn main() {
    std::process::exit(cli::run());
}
