//! `fgmcal config`: the configuration file format; and `--config FILE` for the
//! commands that take the pipeline parameters.

use fgmcal::pipeline::Config;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Print a TOML file with every parameter at its default, each with its unit and meaning.
    #[arg(long)]
    print_defaults: bool,
    /// Check a configuration file and print it in full (defaults filled in).
    #[arg(long, value_name = "FILE")]
    check: Option<PathBuf>,
}

pub fn run(a: Args) -> i32 {
    if a.print_defaults {
        print!("{}", fgmcal::config::defaults_toml());
        return 0;
    }
    if let Some(p) = a.check {
        return match fgmcal::config::load(&p) {
            Ok(c) => match toml::to_string(&c) {
                Ok(s) => {
                    print!("{s}");
                    0
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    2
                }
            },
            Err(e) => {
                eprintln!("error: {e}");
                2
            }
        };
    }
    eprintln!("error: nothing to do: give --print-defaults or --check FILE");
    2
}

/// The parameters: the file's, or the defaults without one (exit status 2 on error).
pub(crate) fn load(path: Option<&Path>) -> Result<Config, i32> {
    match path {
        None => Ok(Config::default()),
        Some(p) => fgmcal::config::load(p).map_err(|e| {
            eprintln!("error: {e}");
            2
        }),
    }
}
