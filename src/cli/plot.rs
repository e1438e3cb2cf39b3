//! `fgmcal plot`: diagnostic figures (PNG) from the products on disk.

use fgmcal::plot::{self, Kind, PlotRequest};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Figure kinds, comma-separated: week, temperature, branches, epoch, tables, spintone, edges, spincal.
    #[arg(value_delimiter = ',', required = true)]
    kinds: Vec<Kind>,
    /// Products root of a reprocess (offsets, tables, L2pre, L2).
    #[arg(long)]
    out: PathBuf,
    /// L1 archive root (housekeeping, ephemeris, sun pulses).
    #[arg(long)]
    l1: PathBuf,
    /// Simulator output root holding truth/ (adds the error against truth).
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Folder for the PNG files.
    #[arg(long)]
    out_dir: PathBuf,
    #[command(flatten)]
    select: crate::cli::Selection,
    /// Orbits to show: N, N-M or a comma-separated list (default: every orbit; a
    /// 7-orbit window about the middle one for temperature, branches and epoch).
    #[arg(long)]
    orbits: Option<String>,
    /// Indexed-colour PNG (256 colours, about half the size; docs/figures/ uses it).
    #[arg(long)]
    palette: bool,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> i32 {
    let orbits = match a.orbits.as_deref().map(plot::parse_orbits).transpose() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let archive = match crate::cli::scan_archive(&a.l1) {
        Ok(x) => x,
        Err(rc) => return rc,
    };
    let req = PlotRequest {
        products: &a.out,
        archive: &archive,
        truth: a.truth.as_deref(),
        out_dir: &a.out_dir,
        select: &|sc, inst| a.select.matches(sc, inst),
        orbits,
        palette: a.palette,
        fast_png: false,
        models: None,
    };
    let mut rc = 0;
    let mut all = plot::PlotReport::default();
    for &k in &a.kinds {
        match plot::plot(k, &req) {
            Ok(r) => {
                all.figures.extend(r.figures);
                all.errors.extend(r.errors);
            }
            Err(e) => {
                eprintln!("error: {k}: {e}");
                rc = 2;
            }
        }
    }
    if a.json {
        if let Err(rc) = crate::cli::print_json(&all) {
            return rc;
        }
    } else {
        for f in &all.figures {
            println!("{} {}x{} {}", f.kind, f.width, f.height, f.path.display());
            for n in &f.notes {
                println!("  note: {n}");
            }
        }
        for e in &all.errors {
            eprintln!("error: {e}");
        }
    }
    if !all.errors.is_empty() && rc == 0 {
        rc = 1;
    }
    rc
}
