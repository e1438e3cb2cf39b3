//! `fgmcal catalogue rebuild --out ROOT`: the catalogue made again from the
//! records embedded in the files alone.

use fgmcal::catalogue::rebuild;
use fgmcal::io::lock::OutLock;
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum Cmd {
    /// Rebuild <out>/catalogue.sqlite from the products', offsets' and tables' own records.
    Rebuild {
        /// Output root.
        #[arg(long)]
        out: PathBuf,
        /// L1 archive root to record for `audit` and `stale` (the files do not
        /// name it; the old catalogue's run history is kept where readable).
        #[arg(long)]
        l1: Option<PathBuf>,
        /// Machine-readable report on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Print the catalogue by natural keys (no row ids, runs or mtimes) as JSON: two
    /// catalogues of the same files print the same.
    Dump {
        /// Output root.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

pub fn run(a: Args) -> i32 {
    match a.cmd {
        Cmd::Dump { out } => {
            let d = match fgmcal::catalogue::Catalogue::open_existing(&out).and_then(|c| match c {
                Some(c) => c.dump().map(Some),
                None => Ok(None),
            }) {
                Ok(Some(d)) => d,
                Ok(None) => {
                    eprintln!(
                        "error: {}: no catalogue",
                        out.join(fgmcal::catalogue::FILE_NAME).display()
                    );
                    return 2;
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    return 2;
                }
            };
            crate::cli::print_json(&d).map_or_else(|rc| rc, |()| 0)
        }
        Cmd::Rebuild { out, l1, json } => {
            if !out.is_dir() {
                eprintln!("error: {}: not a directory", out.display());
                return 2;
            }
            let _lock = match OutLock::take(&out) {
                Ok(l) => l,
                Err(e) => {
                    eprintln!("error: {e}");
                    return 2;
                }
            };
            let r = match rebuild(&out, l1.as_deref()) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: {e}");
                    return 2;
                }
            };
            if json {
                if let Err(rc) = crate::cli::print_json(&r) {
                    return rc;
                }
            } else {
                println!(
                    "{}: rebuilt from {} files",
                    out.join(fgmcal::catalogue::FILE_NAME).display(),
                    r.files - r.unreadable.len()
                );
                for u in &r.unreadable {
                    println!("  left out: {u}");
                }
            }
            i32::from(!r.unreadable.is_empty())
        }
    }
}
