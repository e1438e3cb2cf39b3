//! `fgmcal task`: run tasks of a plan, or a screening task (docs/cluster.md).

use fgmcal::pipeline::graph::screening;
use fgmcal::pipeline::graph::{run_task, Plan, Stage, TaskOutcome, TaskRun};
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["plan", "screen"])))]
pub struct Args {
    /// The plan (`fgmcal plan`, or `<out>/slurm/<run-id>/plan.json`).
    #[arg(long)]
    plan: Option<PathBuf>,
    /// A screening batch (`<out>/slurm/screen/<id>/batch.json`): run its task INDEX.
    #[arg(long, value_name = "BATCH")]
    screen: Option<PathBuf>,
    /// offsets, fits, tables, products, merge, reconcile or fold.
    #[arg(long, requires = "plan")]
    stage: Option<String>,
    /// The task's index in its stage (or the screening task's).
    #[arg(long)]
    index: usize,
    /// Run this many tasks of the stage from INDEX, one after the other (an array
    /// element of a grouped job).
    #[arg(long, default_value_t = 1)]
    count: usize,
    /// Threads (default: SLURM_CPUS_PER_TASK, else all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// The fold's report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn threads(a: &Args) -> usize {
    a.jobs
        .or_else(|| {
            std::env::var("SLURM_CPUS_PER_TASK")
                .ok()
                .and_then(|s| s.parse().ok())
        })
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1)
}

pub fn run(a: Args) -> i32 {
    let jobs = threads(&a);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build_global();
    if let Some(b) = &a.screen {
        let tasks = match screening::ScreenBatch::read(b) {
            Ok(x) => x.tasks(),
            Err(e) => {
                eprintln!("error: {e}");
                return 2;
            }
        };
        let mut rc = 0;
        for i in a.index..(a.index + a.count.max(1)).min(tasks) {
            rc = rc.max(screen_one(b, i, jobs));
        }
        return rc;
    }
    let Some(path) = &a.plan else {
        eprintln!("error: give --plan or --screen");
        return 2;
    };
    let plan = match Plan::read(path) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let stage: Stage = match a.stage.as_deref().unwrap_or("").parse() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: --stage: {e}");
            return 2;
        }
    };
    let pause = std::env::var("FGMCAL_FAILPOINT_MERGE_PAUSE_MS")
        .ok()
        .and_then(|s| s.parse().ok())
        .map(std::time::Duration::from_millis);
    let how = TaskRun {
        progress: &|_, _| {},
        merge_pause: pause,
    };
    let n = plan.stage(stage).len();
    if a.index >= n {
        eprintln!("error: stage {stage} has {n} task(s): no index {}", a.index);
        return 2;
    }
    let mut rc = 0;
    for index in a.index..(a.index + a.count.max(1)).min(n) {
        rc = rc.max(run_one(&plan, stage, index, &how, &a, jobs));
    }
    rc
}

fn screen_one(batch: &std::path::Path, index: usize, jobs: usize) -> i32 {
    let t0 = std::time::Instant::now();
    match screening::screen_task(batch, index) {
        Ok((n, left)) => {
            eprintln!(
                "screening task {index}: {n} L1 file(s) screened in {:.1} s on {jobs} thread(s){}",
                t0.elapsed().as_secs_f64(),
                if left > 0 {
                    format!(", {left} left to the plan (no row kept)")
                } else {
                    String::new()
                }
            );
            0
        }
        Err(e) => {
            eprintln!("error: screening task {index}: {e}");
            1
        }
    }
}

fn run_one(plan: &Plan, stage: Stage, index: usize, how: &TaskRun, a: &Args, jobs: usize) -> i32 {
    let t0 = std::time::Instant::now();
    let id = plan
        .task(stage, index)
        .map(|t| t.id.clone())
        .unwrap_or_default();
    match run_task(plan, stage, index, how) {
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
                "{id}: done in {:.1} s ({:.1} CPU-s, {:.0} MiB) on {jobs} thread(s): {} output(s), {written} written",
                t0.elapsed().as_secs_f64(),
                f.report.cpu_s,
                f.report.max_rss_mib,
                f.entries.len()
            );
            for e in &f.report.errors {
                eprintln!("error: {e}");
            }
            0
        }
        Ok(TaskOutcome::Shard(s)) => {
            eprintln!(
                "{id}: shard {} in {:.2} s ({:.2} CPU-s): {} entries ({} read again), {} files listed",
                s.path.display(),
                s.seconds,
                s.cpu_s,
                s.counts.entries,
                s.counts.reread,
                s.counts.listed
            );
            0
        }
        Ok(TaskOutcome::Folded(r)) => {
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
