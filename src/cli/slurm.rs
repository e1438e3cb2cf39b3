//! `fgmcal slurm submit|status`: a plan's stages as Slurm job arrays, one per stage,
//! each waiting for the one before (`--dependency=afterok`); and what became of
//! each task (docs/cluster.md).

use fgmcal::pipeline::graph::{task_done, Plan, Task, STAGES};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: SlurmCmd,
}

#[derive(clap::Subcommand)]
enum SlurmCmd {
    /// Plan the run, write one sbatch script per stage under <out>/slurm/<run-id>/
    /// and submit them; tasks already done are left out.
    Submit(Box<SubmitArgs>),
    /// Which tasks of a run are done, queued, failed (exit code, last log lines).
    Status(StatusArgs),
}

#[derive(clap::Args)]
struct SubmitArgs {
    #[command(flatten)]
    spec: crate::cli::RunSpec,
    /// Slurm partition (sbatch --partition).
    #[arg(long)]
    partition: Option<String>,
    /// Slurm account (sbatch --account).
    #[arg(long)]
    account: Option<String>,
    /// Time limit of each task (sbatch --time), e.g. 02:00:00.
    #[arg(long)]
    time: Option<String>,
    /// Memory of each task (sbatch --mem), e.g. 4G.
    #[arg(long)]
    mem: Option<String>,
    /// Cores of each task (sbatch --cpus-per-task); the task runs that many threads.
    #[arg(long)]
    cpus_per_task: Option<usize>,
    /// Most tasks of one array running at once (the %N of --array).
    #[arg(long)]
    max_parallel: Option<usize>,
    /// Write the scripts and submit nothing.
    #[arg(long)]
    dry_run: bool,
    /// Wait until the run's jobs have left the queue, then show its state.
    #[arg(long)]
    wait: bool,
    /// Give up waiting after this many seconds (exit status 1).
    #[arg(long, value_name = "S")]
    wait_timeout: Option<u64>,
    /// The fgmcal the nodes run (default: this program; it must be on a path every
    /// node sees).
    #[arg(long, value_name = "PATH")]
    fgmcal: Option<PathBuf>,
    /// The run's report (after --wait) as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct StatusArgs {
    /// The run id (as `submit` printed it), or the run's directory.
    run: String,
    /// Output root (not needed when RUN is a directory).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Lines of each failed task's log to show.
    #[arg(long, default_value_t = 5)]
    lines: usize,
    #[arg(long)]
    json: bool,
}

/// One submission of a run: its job per stage and the tasks it asked for.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Submission {
    submitted: String,
    /// stage → (job id, task indices).
    jobs: BTreeMap<String, (String, Vec<usize>)>,
}

fn submissions_path(dir: &Path) -> PathBuf {
    dir.join("submissions.json")
}

fn read_submissions(dir: &Path) -> Vec<Submission> {
    std::fs::read_to_string(submissions_path(dir))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

/// `0-3,5`: an --array list.
fn ranges(ix: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < ix.len() {
        let mut j = i;
        while j + 1 < ix.len() && ix[j + 1] == ix[j] + 1 {
            j += 1;
        }
        out.push(if j > i {
            format!("{}-{}", ix[i], ix[j])
        } else {
            ix[i].to_string()
        });
        i = j + 1;
    }
    out.join(",")
}

fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The sbatch script of one stage.
fn script(a: &SubmitArgs, plan: &Plan, exe: &Path, stage: &str, todo: &[usize]) -> String {
    let dir = plan.run_dir();
    let d = dir.display().to_string();
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "#SBATCH --job-name=fgmcal-{}-{stage}\n",
        plan.run_id
    ));
    let throttle = a.max_parallel.map_or(String::new(), |n| format!("%{n}"));
    s.push_str(&format!("#SBATCH --array={}{throttle}\n", ranges(todo)));
    s.push_str(&format!("#SBATCH --output={d}/logs/{stage}-%a-%A.log\n"));
    s.push_str("#SBATCH --kill-on-invalid-dep=yes\n");
    s.push_str("#SBATCH --requeue\n");
    for (k, v) in [
        ("partition", &a.partition),
        ("account", &a.account),
        ("time", &a.time),
        ("mem", &a.mem),
    ] {
        if let Some(v) = v {
            s.push_str(&format!("#SBATCH --{k}={v}\n"));
        }
    }
    if let Some(c) = a.cpus_per_task {
        s.push_str(&format!("#SBATCH --cpus-per-task={c}\n"));
    }
    s.push_str(&format!(
        "# fgmcal run {} stage {stage}: `fgmcal slurm status {} --out {}`\n",
        plan.run_id,
        plan.run_id,
        plan.out.display()
    ));
    s.push_str("set -u\n");
    s.push_str(&format!(
        "rc_file={}/status/{stage}-\"$SLURM_ARRAY_TASK_ID\".rc\n",
        sh_quote(&d)
    ));
    s.push_str("mkdir -p \"$(dirname \"$rc_file\")\"\nrm -f \"$rc_file\"\n");
    s.push_str("trap 'echo \"fgmcal: the task got SIGTERM (scancel, time limit or preemption)\" >&2' TERM\n");
    s.push_str(&format!(
        "{} task --plan {} --stage {stage} --index \"$SLURM_ARRAY_TASK_ID\"\nrc=$?\n",
        sh_quote(&exe.display().to_string()),
        sh_quote(&format!("{d}/plan.json"))
    ));
    // The exit code beside the log, through a temporary name the merge sweeps.
    s.push_str("tmp=\"$(dirname \"$rc_file\")/.$(basename \"$rc_file\").$$.tmp\"\n");
    s.push_str("echo \"$rc\" > \"$tmp\" && mv -f \"$tmp\" \"$rc_file\"\nexit \"$rc\"\n");
    s
}

/// Array elements of `jobs` still in the queue: "<job>_<index>" → state.
fn queued(jobs: &[String]) -> Result<BTreeMap<String, String>, String> {
    let mut m = BTreeMap::new();
    if jobs.is_empty() {
        return Ok(m);
    }
    let o = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i|%T|%r", "-j", &jobs.join(",")])
        .output()
        .map_err(|e| {
            format!("cannot run squeue: {e} (is the Slurm client installed and SLURM_CONF set?)")
        })?;
    // squeue refuses job ids it no longer knows: then none is queued.
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        if err.contains("Invalid job id") {
            return Ok(m);
        }
        return Err(format!("squeue failed: {}", err.trim()));
    }
    for l in String::from_utf8_lossy(&o.stdout).lines() {
        let f: Vec<&str> = l.split('|').collect();
        if let [id, state, reason] = f[..] {
            // Jobs that ended stay listed for MinJobAge: not queued.
            const ENDED: [&str; 9] = [
                "COMPLETED",
                "FAILED",
                "CANCELLED",
                "TIMEOUT",
                "NODE_FAIL",
                "OUT_OF_MEMORY",
                "PREEMPTED",
                "BOOT_FAIL",
                "DEADLINE",
            ];
            if ENDED.contains(&state) {
                continue;
            }
            m.insert(id.to_string(), format!("{state} ({reason})"));
        }
    }
    Ok(m)
}

#[derive(Debug, Serialize)]
struct TaskState {
    stage: String,
    index: usize,
    id: String,
    /// done, queued, failed, not run.
    state: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    exit_code: Option<i32>,
    #[serde(skip_serializing_if = "String::is_empty")]
    why: String,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    log_tail: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    log: Option<PathBuf>,
}

/// The newest log of a task.
fn newest_log(dir: &Path, t: &Task) -> Option<PathBuf> {
    let prefix = format!("{}-{}-", t.stage, t.index);
    std::fs::read_dir(dir.join("logs"))
        .ok()?
        .flatten()
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with(&prefix) && n.ends_with(".log")
        })
        .max_by_key(|e| e.metadata().and_then(|m| m.modified()).ok())
        .map(|e| e.path())
}

fn tail(p: &Path, n: usize) -> Vec<String> {
    let text = std::fs::read_to_string(p).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(n)..]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

fn states(plan: &Plan, lines: usize) -> Result<Vec<TaskState>, String> {
    let dir = plan.run_dir();
    let subs = read_submissions(&dir);
    let last = subs.last().cloned().unwrap_or_default();
    let jobs: Vec<String> = last.jobs.values().map(|(j, _)| j.clone()).collect();
    let q = queued(&jobs)?;
    let mut v = Vec::new();
    for t in &plan.tasks {
        let mut s = TaskState {
            stage: t.stage.clone(),
            index: t.index,
            id: t.id.clone(),
            state: String::new(),
            exit_code: None,
            why: String::new(),
            log_tail: Vec::new(),
            log: newest_log(&dir, t),
        };
        let in_queue = last
            .jobs
            .get(&t.stage)
            .and_then(|(j, _)| q.get(&format!("{j}_{}", t.index)));
        let rc: Option<i32> = std::fs::read_to_string(
            dir.join("status")
                .join(format!("{}-{}.rc", t.stage, t.index)),
        )
        .ok()
        .and_then(|x| x.trim().parse().ok());
        if task_done(plan, t) {
            s.state = "done".into();
        } else if let Some(st) = in_queue {
            s.state = "queued".into();
            s.why = st.clone();
        } else if let Some(rc) = rc {
            s.state = "failed".into();
            s.exit_code = Some(rc);
            s.why = match rc {
                0 => "exited 0 but its outputs are not in place (changed since?)".into(),
                137 => "killed (SIGKILL)".into(),
                143 => "terminated (SIGTERM: scancel, time limit or preemption)".into(),
                _ => "the task failed: see its log".into(),
            };
            s.log_tail = s.log.as_deref().map_or(Vec::new(), |p| tail(p, lines));
        } else if s.log.is_some() {
            s.state = "failed".into();
            s.why = "ended without an exit code: its node was lost, or the job was killed before the task ended".into();
            s.log_tail = s.log.as_deref().map_or(Vec::new(), |p| tail(p, lines));
        } else {
            s.state = "not run".into();
            if t.stage != "offsets" && !subs.is_empty() {
                s.why = "waits for the stage before".into();
            }
        }
        v.push(s);
    }
    Ok(v)
}

fn print_states(v: &[TaskState]) {
    for st in STAGES {
        let of: Vec<&TaskState> = v.iter().filter(|s| s.stage == st).collect();
        let n = |k: &str| of.iter().filter(|s| s.state == k).count();
        println!(
            "{st:<9} {} task(s): {} done, {} queued, {} failed, {} not run",
            of.len(),
            n("done"),
            n("queued"),
            n("failed"),
            n("not run")
        );
        for s in of
            .iter()
            .filter(|s| s.state == "failed" || s.state == "queued")
        {
            println!(
                "  {} [{}] {}{}: {}",
                s.id,
                s.index,
                s.state,
                s.exit_code
                    .map_or(String::new(), |c| format!(", exit code {c}")),
                s.why
            );
            if let Some(l) = &s.log {
                if s.state == "failed" {
                    println!("    log {}", l.display());
                }
            }
            for l in &s.log_tail {
                println!("    | {l}");
            }
        }
    }
}

fn submit(a: SubmitArgs) -> i32 {
    let plan = match crate::cli::plan::plan_of(&a.spec) {
        Ok(p) => p,
        Err(rc) => return rc,
    };
    let dir = plan.run_dir();
    let exe = match a.fgmcal.clone().map_or_else(std::env::current_exe, Ok) {
        Ok(p) => std::path::absolute(&p).unwrap_or(p),
        Err(e) => {
            eprintln!("error: cannot find this program: {e}; give --fgmcal PATH");
            return 2;
        }
    };
    // One submission of a run at a time.
    if !a.dry_run {
        let subs = read_submissions(&dir);
        if let Some(last) = subs.last() {
            let jobs: Vec<String> = last.jobs.values().map(|(j, _)| j.clone()).collect();
            match queued(&jobs) {
                Ok(q) if !q.is_empty() => {
                    eprintln!(
                        "error: run {} still has {} task(s) in the queue (jobs {}): wait for them, or `scancel {}` first",
                        plan.run_id,
                        q.len(),
                        jobs.join(","),
                        jobs.join(" ")
                    );
                    return 2;
                }
                Ok(_) => {}
                Err(e) => {
                    eprintln!("error: {e}");
                    return 2;
                }
            }
        }
    }
    if let Err(rc) = crate::cli::plan::write_plan(&plan, &dir.join("plan.json")) {
        return rc;
    }
    if let Err(e) = std::fs::create_dir_all(dir.join("logs")) {
        eprintln!("error: {}: {e}", dir.join("logs").display());
        return 2;
    }
    println!("{}", crate::cli::plan::summary(&plan));
    let mut sub = Submission {
        submitted: chrono::Utc::now().format("%Y-%m-%dT%H:%M:%SZ").to_string(),
        ..Default::default()
    };
    let mut prev: Option<String> = None;
    for st in STAGES {
        // The merge always runs: it folds the catalogue and writes the report.
        let todo: Vec<usize> = plan
            .stage(st)
            .iter()
            .filter(|t| st == "merge" || !task_done(&plan, t))
            .map(|t| t.index)
            .collect();
        let total = plan.stage(st).len();
        if todo.is_empty() {
            println!("{st:<9} all {total} task(s) done: not submitted");
            continue;
        }
        let path = dir.join(format!("{st}.sbatch"));
        let text = script(&a, &plan, &exe, st, &todo);
        if let Err(e) = fgmcal::io::atomic::write_bytes(&path, text.as_bytes()) {
            eprintln!("error: {e}");
            return 2;
        }
        let mut c = Command::new("sbatch");
        c.arg("--parsable");
        if let Some(p) = &prev {
            c.arg(format!("--dependency=afterok:{p}"));
        }
        c.arg(&path);
        if a.dry_run {
            println!(
                "{st:<9} {} of {total} task(s): {} (dry run: not submitted)",
                todo.len(),
                path.display()
            );
            prev = Some(format!("<{st}>"));
            continue;
        }
        let o = match c.output() {
            Ok(o) => o,
            Err(e) => {
                eprintln!("error: cannot run sbatch: {e} (is the Slurm client installed?)");
                return 2;
            }
        };
        if !o.status.success() {
            eprintln!(
                "error: sbatch {}: {}",
                path.display(),
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return 2;
        }
        let out = String::from_utf8_lossy(&o.stdout);
        let job = out.trim().split(';').next().unwrap_or("").to_string();
        println!(
            "{st:<9} job {job}: {} of {total} task(s) ({})",
            todo.len(),
            ranges(&todo)
        );
        sub.jobs.insert(st.to_string(), (job.clone(), todo));
        prev = Some(job);
    }
    if a.dry_run {
        println!("scripts under {}", dir.display());
        return 0;
    }
    let mut subs = read_submissions(&dir);
    subs.push(sub.clone());
    match serde_json::to_vec_pretty(&subs) {
        Ok(t) => {
            if let Err(e) = fgmcal::io::atomic::write_bytes(&submissions_path(&dir), &t) {
                eprintln!("error: {e}");
                return 2;
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    }
    println!(
        "run {}: `fgmcal slurm status {} --out {}`",
        plan.run_id,
        plan.run_id,
        a.spec.out.display()
    );
    if !a.wait {
        return 0;
    }
    let jobs: Vec<String> = sub.jobs.values().map(|(j, _)| j.clone()).collect();
    let t0 = std::time::Instant::now();
    loop {
        match queued(&jobs) {
            Ok(q) if q.is_empty() => break,
            Ok(_) => {}
            Err(e) => {
                eprintln!("error: {e}");
                return 2;
            }
        }
        if a.wait_timeout.is_some_and(|s| t0.elapsed().as_secs() >= s) {
            eprintln!(
                "error: run {} not finished after {} s (jobs {} still queued)",
                plan.run_id,
                t0.elapsed().as_secs(),
                jobs.join(",")
            );
            return 1;
        }
        std::thread::sleep(std::time::Duration::from_secs(2));
    }
    finish(&plan, a.json, 5)
}

/// After the run's jobs left the queue: the state of every task, and the report.
fn finish(plan: &Plan, json: bool, lines: usize) -> i32 {
    let v = match states(plan, lines) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let report = std::fs::read_to_string(plan.run_dir().join("report.json"))
        .ok()
        .and_then(|s| serde_json::from_str::<fgmcal::pipeline::reprocess::Report>(&s).ok());
    let merged = v.iter().all(|s| s.state == "done") && report.is_some();
    if json {
        if let Some(r) = report.as_ref().filter(|_| merged) {
            if let Err(rc) = crate::cli::print_json(r) {
                return rc;
            }
        }
    } else {
        print_states(&v);
        if let Some(r) = report.as_ref().filter(|_| merged) {
            crate::cli::reprocess::print_report(r);
        }
    }
    if !merged {
        eprintln!(
            "run {} is not finished: submit again to redo only what is not done",
            plan.run_id
        );
        return 1;
    }
    i32::from(report.is_some_and(|r| !r.errors.is_empty()))
}

fn status(a: StatusArgs) -> i32 {
    let dir = if Path::new(&a.run).is_dir() {
        PathBuf::from(&a.run)
    } else if let Some(o) = &a.out {
        o.join("slurm").join(&a.run)
    } else {
        eprintln!("error: give --out OUT with a run id (or the run's directory)");
        return 2;
    };
    let plan = match Plan::read(&dir.join("plan.json")) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let v = match states(&plan, a.lines) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    if a.json {
        if let Err(rc) = crate::cli::print_json(&v) {
            return rc;
        }
    } else {
        println!("run {} ({})", plan.run_id, dir.display());
        print_states(&v);
    }
    i32::from(!v.iter().all(|s| s.state == "done"))
}

pub fn run(a: Args) -> i32 {
    match a.cmd {
        SlurmCmd::Submit(s) => submit(*s),
        SlurmCmd::Status(s) => status(s),
    }
}
