//! `fgmcal report --out OUT`: the run report's page again from the tree, the
//! catalogue and the run's record (docs/products.md, "Run report").

use fgmcal::pipeline::Config;
use fgmcal::report::{write_report, ReportOutcome, ReportRequest, RunRecord};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Output root of a reprocess.
    #[arg(long)]
    out: PathBuf,
    /// L1 archive the figures read (default: the one the run recorded, else the
    /// catalogue's newest run's).
    #[arg(long)]
    l1: Option<PathBuf>,
    /// Parameters whose thresholds mark the orbits (default: the run's).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(flatten)]
    select: crate::cli::Selection,
    /// Machine-readable summary on stdout.
    #[arg(long)]
    json: bool,
}

/// The parameters of the recorded run, where it kept them.
pub(crate) fn run_config(record: Option<&RunRecord>) -> Option<Config> {
    serde_json::from_value(record?.parameters.clone()).ok()
}

pub(crate) fn print_outcome(o: &ReportOutcome) {
    println!(
        "report {}: {} orbits of {} instrument(s), {} to check; {} figures ({} drawn), {} products; {:.1} s",
        o.page.display(),
        o.orbits,
        o.instruments,
        o.marked,
        o.figures,
        o.figures_drawn,
        o.products,
        o.seconds
    );
    for p in &o.problems {
        println!("  note: {p}");
    }
}

pub fn run(a: Args) -> i32 {
    if !a.out.is_dir() {
        eprintln!(
            "error: {}: not a directory (give the --out of a reprocess)",
            a.out.display()
        );
        return 2;
    }
    let record = match RunRecord::load(&a.out) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let cfg = match (&a.config, run_config(record.as_ref())) {
        (None, Some(c)) => c,
        (path, _) => match crate::cli::config::load(path.as_deref()) {
            Ok(c) => c,
            Err(rc) => return rc,
        },
    };
    let l1 =
        a.l1.clone()
            .or_else(|| record.as_ref().map(|r| PathBuf::from(&r.l1_root)))
            .filter(|p| !p.as_os_str().is_empty())
            .or_else(|| {
                fgmcal::catalogue::Catalogue::open_existing(&a.out)
                    .ok()
                    .flatten()
                    .and_then(|c| c.last_l1_root().ok().flatten())
            });
    let archive = match l1.as_deref().filter(|p| p.is_dir()) {
        Some(p) => match crate::cli::scan_archive(p) {
            Ok(x) => Some(x),
            Err(rc) => return rc,
        },
        None => {
            eprintln!("note: no L1 archive (--l1): the figures on disk are listed, not drawn");
            None
        }
    };
    let _lock = match fgmcal::io::lock::OutLock::take(&a.out) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}; write the report when the run has finished");
            return 2;
        }
    };
    match write(&a.out, archive.as_ref(), &a.select, &cfg) {
        Ok(o) if a.json => crate::cli::print_json(&o).map_or_else(|rc| rc, |()| 0),
        Ok(o) => {
            print_outcome(&o);
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
}

pub(crate) fn write(
    out: &Path,
    archive: Option<&fgmcal::l1::Archive>,
    select: &crate::cli::Selection,
    cfg: &Config,
) -> Result<ReportOutcome, fgmcal::report::ReportError> {
    write_report(&ReportRequest {
        out,
        archive,
        select: &|sc, inst| select.matches(sc, inst),
        cfg,
    })
}
