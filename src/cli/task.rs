//! `fgmcal task`: run one task of a plan (docs/cluster.md).

use fgmcal::pipeline::graph::{run_task, Plan, TaskOutcome};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The plan (`fgmcal plan`, or `<out>/slurm/<run-id>/plan.json`).
    #[arg(long)]
    plan: PathBuf,
    /// offsets, fits, tables, products or merge.
    #[arg(long)]
    stage: String,
    /// The task's index in its stage (a Slurm array task's SLURM_ARRAY_TASK_ID).
    #[arg(long)]
    index: usize,
    /// Threads (default: SLURM_CPUS_PER_TASK, else all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// The merge's report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> i32 {
    let plan = match Plan::read(&a.plan) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    if let Some(e) = &plan.source_date_epoch {
        // Before any thread starts: the products' generation time is the plan's.
        std::env::set_var("SOURCE_DATE_EPOCH", e);
    }
    let jobs = a
        .jobs
        .or_else(|| {
            std::env::var("SLURM_CPUS_PER_TASK")
                .ok()
                .and_then(|s| s.parse().ok())
        })
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build_global();
    let t0 = std::time::Instant::now();
    let id = plan
        .task(&a.stage, a.index)
        .map(|t| t.id.clone())
        .unwrap_or_default();
    match run_task(&plan, &a.stage, a.index, &|_, _| {}) {
        Ok(TaskOutcome::UpToDate) => {
            eprintln!("{id}: up to date (its fragment and outputs are in place): nothing to do");
            0
        }
        Ok(TaskOutcome::Done(f)) => {
            let written = f.report.offsets_written
                + f.report.tables_written
                + f.report
                    .products
                    .values()
                    .flatten()
                    .filter(|p| !p.skipped)
                    .map(|p| p.files.len())
                    .sum::<usize>();
            eprintln!(
                "{id}: done in {:.1} s on {jobs} thread(s): {} output(s), {written} written",
                t0.elapsed().as_secs_f64(),
                f.entries.len()
            );
            for e in &f.report.errors {
                eprintln!("error: {e}");
            }
            0
        }
        Ok(TaskOutcome::Merged(r)) => {
            if a.json {
                if let Err(rc) = crate::cli::print_json(&r) {
                    return rc;
                }
            } else {
                crate::cli::reprocess::print_report(&r);
            }
            i32::from(!r.errors.is_empty())
        }
        Err(e) => {
            eprintln!("error: {id}: {e}");
            1
        }
    }
}
