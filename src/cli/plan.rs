//! `fgmcal plan`: the task graph of a reprocessing (docs/cluster.md).

use fgmcal::pipeline::graph::{make_plan, Plan, PlanOptions, STAGES};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    spec: crate::cli::RunSpec,
    /// Write the plan here (default: <out>/slurm/<run-id>/plan.json).
    #[arg(long, value_name = "FILE")]
    write: Option<PathBuf>,
    /// Print the whole plan as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Make the plan of `spec` (exit status on error).
pub(crate) fn plan_of(spec: &crate::cli::RunSpec) -> Result<Plan, i32> {
    let cfg = spec.config()?;
    let archive = crate::cli::scan_archive(&spec.l1)?;
    let select = |sc, inst| spec.select.matches(sc, inst);
    let opts = PlanOptions {
        select: &select,
        from: spec.from,
        to: spec.to,
        recorded_command: spec.recorded_command(),
    };
    // Tasks run with the generation time of the plan where one was given.
    make_plan(&archive, &spec.out, &cfg, &opts).map_err(|e| {
        eprintln!("error: {e}");
        2
    })
}

/// Write `plan` to `path` (temp-and-rename).
pub(crate) fn write_plan(plan: &Plan, path: &Path) -> Result<(), i32> {
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("error: {}: {e}", path.display());
        2
    };
    let text = serde_json::to_vec_pretty(plan).map_err(|e| fail(&e))?;
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| fail(&e))?;
    }
    fgmcal::io::atomic::write_bytes(path, &text).map_err(|e| fail(&e))
}

pub(crate) fn summary(plan: &Plan) -> String {
    let mut s = format!("plan {} ({} task(s)):", plan.run_id, plan.tasks.len());
    for st in STAGES {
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
    let plan = match plan_of(&a.spec) {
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
        println!("written to {}", path.display());
    }
    0
}
