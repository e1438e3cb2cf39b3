//! `fgmcal validate PATH…`: report on L1 files, priors or whole archives.

use fgmcal::l1::{self, Archive, L1Error, L1Warning};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// L1 files (.nc or .cdf), prior calibrations (.csv) or archive roots (directories).
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// Machine-readable report on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct FileReport {
    path: PathBuf,
    kind: &'static str,
    ok: bool,
    samples: Option<usize>,
    errors: Vec<L1Error>,
    warnings: Vec<L1Warning>,
}

#[derive(Serialize)]
struct IgnoredReport {
    path: PathBuf,
    reason: String,
}

#[derive(Serialize)]
struct Report {
    files: Vec<FileReport>,
    ignored: Vec<IgnoredReport>,
    n_files: usize,
    n_failed: usize,
    n_warnings: usize,
}

fn check(path: &Path) -> FileReport {
    let is_csv = path.extension().is_some_and(|e| e == "csv");
    if is_csv {
        let r = l1::read_prior(path);
        return FileReport {
            path: path.to_path_buf(),
            kind: "prior",
            ok: r.is_ok(),
            samples: None,
            errors: r.err().into_iter().collect(),
            warnings: vec![],
        };
    }
    match l1::read_day(path) {
        Ok(r) => FileReport {
            path: path.to_path_buf(),
            kind: "l1",
            ok: true,
            samples: Some(r.day.epoch.len()),
            errors: vec![],
            warnings: r.warnings,
        },
        Err(e) => FileReport {
            path: path.to_path_buf(),
            kind: "l1",
            ok: false,
            samples: None,
            errors: e.0,
            warnings: vec![],
        },
    }
}

pub fn run(a: Args) -> i32 {
    let mut targets = Vec::new();
    let mut ignored = Vec::new();
    for p in &a.paths {
        if p.is_dir() {
            match Archive::scan(p) {
                Ok(ar) => {
                    // Nothing under the root to validate: a wrong root, not a pass.
                    if let (true, Err(e)) = (ar.priors.is_empty(), ar.require_days()) {
                        eprintln!("error: {e}");
                        return 2;
                    }
                    targets.extend(ar.priors.values().map(|d| d.path.clone()));
                    for days in ar.days.values() {
                        targets.extend(days.values().map(|d| d.path.clone()));
                    }
                    ignored.extend(ar.ignored.into_iter().map(|i| IgnoredReport {
                        path: i.path,
                        reason: i.reason,
                    }));
                }
                Err(e) => {
                    eprintln!("error: {}: cannot scan the archive: {e}", p.display());
                    return 2;
                }
            }
        } else if p.exists() {
            targets.push(p.clone());
        } else {
            eprintln!("error: {}: no such file or directory", p.display());
            return 2;
        }
    }
    let pb = crate::cli::progress(targets.len() as u64, "validate");
    let files: Vec<FileReport> = targets
        .par_iter()
        .map(|p| {
            let r = check(p);
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    let report = Report {
        n_files: files.len(),
        n_failed: files.iter().filter(|f| !f.ok).count(),
        n_warnings: files.iter().map(|f| f.warnings.len()).sum(),
        files,
        ignored,
    };
    if a.json {
        if let Err(rc) = crate::cli::print_json(&report) {
            return rc;
        }
    } else {
        for f in &report.files {
            let status = if f.ok { "ok" } else { "FAILED" };
            match f.samples {
                Some(n) => println!("{status:6} {} ({n} samples)", f.path.display()),
                None => println!("{status:6} {}", f.path.display()),
            }
            for e in &f.errors {
                println!("  error: {e}");
            }
            for w in &f.warnings {
                println!("  warning: {w}");
            }
        }
        for i in &report.ignored {
            println!("ignored {}: {}", i.path.display(), i.reason);
        }
        println!(
            "{} files, {} failed, {} warnings, {} ignored",
            report.n_files,
            report.n_failed,
            report.n_warnings,
            report.ignored.len()
        );
    }
    i32::from(report.n_failed > 0)
}
