//! `fgmcal plan`: the task graph of a reprocessing (docs/cluster.md).

use fgmcal::pipeline::graph::screening::{self, BatchFile};
use fgmcal::pipeline::graph::{make_plan, Plan, PlanOptions, Stage};
use std::path::{Path, PathBuf};

/// Where the L1 files no screening covers yet are screened.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ScreenMode {
    /// Here, when they are at most 2 GB; else as Slurm array tasks (`slurm submit`)
    /// or refused (`plan`).
    Auto,
    /// Here, whatever their size.
    Local,
    /// As Slurm array tasks (`slurm submit`); `plan` refuses to screen any.
    Tasks,
}

/// Unscreened L1 that `auto` still screens in the planning process, bytes (about
/// 40 CPU-s at the measured screening rate, docs/cluster.md).
pub(crate) const LOCAL_SCREEN_MAX_BYTES: u64 = 2_000_000_000;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    spec: crate::cli::RunSpec,
    /// Where L1 files that no screening covers are screened.
    #[arg(long, value_enum, default_value = "auto")]
    screen: ScreenMode,
    /// Write the plan here (default: <out>/slurm/<run-id>/plan.json).
    #[arg(long, value_name = "FILE")]
    write: Option<PathBuf>,
    /// Print the whole plan as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The L1 files of `spec` that neither the catalogue nor a screening task covers.
pub(crate) fn unscreened(
    spec: &crate::cli::RunSpec,
    archive: &fgmcal::l1::Archive,
) -> Vec<BatchFile> {
    let select = |sc, inst| spec.select.matches(sc, inst);
    let known = screening::known(&spec.out);
    screening::unscreened(archive, &select, &known)
}

/// Make the plan of `spec` (exit status on error), screening here what no
/// screening covers (`fgmcal plan` refuses where `mode` says so).
pub(crate) fn plan_of(spec: &crate::cli::RunSpec, mode: ScreenMode) -> Result<Plan, i32> {
    let cfg = spec.config()?;
    let archive = crate::cli::scan_archive(&spec.l1)?;
    if mode != ScreenMode::Local {
        let left = unscreened(spec, &archive);
        let bytes: u64 = left.iter().map(|f| f.size).sum();
        if !left.is_empty() && (mode == ScreenMode::Tasks || bytes > LOCAL_SCREEN_MAX_BYTES) {
            eprintln!(
                "error: {} L1 file(s) ({:.1} GB) have not been screened: `fgmcal slurm submit` screens them as array tasks first; or plan with --screen local to screen them here",
                left.len(),
                bytes as f64 * 1e-9
            );
            return Err(2);
        }
    }
    let select = |sc, inst| spec.select.matches(sc, inst);
    let opts = PlanOptions {
        select: &select,
        from: spec.from,
        to: spec.to,
        run: fgmcal::provenance::RunContext::of_process().with_command(spec.recorded_command()),
    };
    // Tasks run with the generation time of the plan where one was given.
    make_plan(&archive, &spec.out, &cfg, &opts).map_err(|e| {
        eprintln!("error: {e}");
        2
    })
}

/// Write `plan` to `path` without its tasks' reads, writes and waits (what the
/// tasks read), and those to `tasks.json` beside it (temp-and-rename).
pub(crate) fn write_plan(plan: &Plan, path: &Path) -> Result<(), i32> {
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("error: {}: {e}", path.display());
        2
    };
    let text = serde_json::to_vec(&plan.compact()).map_err(|e| fail(&e))?;
    let lists = serde_json::to_vec(&plan.task_lists()).map_err(|e| fail(&e))?;
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| fail(&e))?;
    }
    fgmcal::io::atomic::write_bytes(&path.with_file_name("tasks.json"), &lists)
        .map_err(|e| fail(&e))?;
    fgmcal::io::atomic::write_bytes(path, &text).map_err(|e| fail(&e))
}

pub(crate) fn summary(plan: &Plan) -> String {
    let mut s = format!("plan {} ({} task(s)):", plan.run_id, plan.tasks.len());
    for st in Stage::ALL {
        s.push_str(&format!(" {st} {}", plan.stage(st).len()));
    }
    for ip in &plan.instruments {
        s.push_str(&format!(
            "\n  {} {}: {} day(s), {} refused, {} orbit(s){}",
            ip.spacecraft,
            ip.instrument,
            ip.days.len(),
            ip.input.rejected.len(),
            ip.orbits.len(),
            ip.error
                .as_ref()
                .map_or(String::new(), |e| format!(", not processed: {e}"))
        ));
    }
    s
}

pub fn run(a: Args) -> i32 {
    let t0 = std::time::Instant::now();
    let plan = match plan_of(&a.spec, a.screen) {
        Ok(p) => p,
        Err(rc) => return rc,
    };
    let path = a
        .write
        .clone()
        .unwrap_or_else(|| plan.run_dir().join("plan.json"));
    if let Err(rc) = write_plan(&plan, &path) {
        return rc;
    }
    if a.json {
        if let Err(rc) = crate::cli::print_json(&plan) {
            return rc;
        }
    } else {
        println!("{}", summary(&plan));
        println!(
            "written to {} in {:.1} s",
            path.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    0
}
