//! `fgmcal inspect FILE…`: dump any CDF, NetCDF-4 or HDF5 file.

use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Files to dump.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Records to show per variable.
    #[arg(long, short = 'n', default_value_t = 3)]
    records: usize,
}

pub fn run(a: Args) -> i32 {
    let mut rc = 0;
    for f in &a.files {
        match fgmcal::io::inspect::inspect(f, a.records) {
            Ok(s) => {
                use std::io::Write;
                // A closed pipe (e.g. `| head`) ends the dump quietly.
                if writeln!(std::io::stdout(), "{s}").is_err() {
                    return rc;
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                rc = 1;
            }
        }
    }
    rc
}
