//! `fgmcal slurm submit|status`: a plan's stages as Slurm job arrays, each waiting
//! for the ones before (`--dependency=afterok`), grouped to fit the site's array
//! size, with `--time` and `--mem` from the cost model; the screening of the archive
//! as array tasks first; and what became of each task (docs/cluster.md).

mod script;
mod status;

use crate::cli::plan::{plan_of, unscreened, write_plan, ScreenMode, LOCAL_SCREEN_MAX_BYTES};
use fgmcal::pipeline::graph::jobs::{jobs, mem_for, slurm_time, time_limit};
use fgmcal::pipeline::graph::screening;
use fgmcal::pipeline::graph::{task_done, JobLimits, Plan};
use script::{ranges, sbatch, sh_quote, Script};
use status::{finish, queued, read_submissions, submissions_path, wait_for, JobRecord, Submission};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: SlurmCmd,
}

#[derive(clap::Subcommand)]
enum SlurmCmd {
    /// Plan the run, write one sbatch script per job array under <out>/slurm/<run-id>/
    /// and submit them; tasks already done are left out. L1 files not screened yet
    /// are screened by array tasks first.
    Submit(Box<SubmitArgs>),
    /// Which tasks of a run are done, queued, failed (exit code, last log lines).
    Status(status::StatusArgs),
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
    /// Time limit of every task (sbatch --time), e.g. 02:00:00 (default: each job's
    /// from the cost model, `plan.cost`).
    #[arg(long)]
    time: Option<String>,
    /// Memory of every task (sbatch --mem), e.g. 4G (default: each job's from the
    /// cost model).
    #[arg(long)]
    mem: Option<String>,
    /// Cores of each task (sbatch --cpus-per-task); the task runs that many threads.
    #[arg(long)]
    cpus_per_task: Option<usize>,
    /// Most tasks of one array running at once (the %N of --array).
    #[arg(long)]
    max_parallel: Option<usize>,
    /// Most elements of one job array (the site's MaxArraySize less one at most): a
    /// stage of more tasks runs several of them in each element.
    #[arg(long, default_value_t = 1000)]
    max_array_size: usize,
    /// Where L1 files that no screening covers are screened.
    #[arg(long, value_enum, default_value = "auto")]
    screen: ScreenMode,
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

impl SubmitArgs {
    fn limits(&self) -> JobLimits {
        JobLimits {
            max_array_size: self.max_array_size.max(1),
            cpus_per_task: self.cpus_per_task.unwrap_or(1),
        }
    }

    /// The options of every script, the cost model's `--time`/`--mem` unless given.
    fn options(&self, time_s: u64, mem_mib: u64) -> Vec<(&'static str, String)> {
        let mut v = Vec::new();
        for (k, x) in [("partition", &self.partition), ("account", &self.account)] {
            if let Some(x) = x {
                v.push((k, x.clone()));
            }
        }
        v.push((
            "time",
            self.time.clone().unwrap_or_else(|| slurm_time(time_s)),
        ));
        v.push((
            "mem",
            self.mem.clone().unwrap_or_else(|| format!("{mem_mib}M")),
        ));
        if let Some(c) = self.cpus_per_task {
            v.push(("cpus-per-task", c.to_string()));
        }
        v
    }

    /// `fgmcal slurm submit` again with these options, screening done: what the
    /// plan job of a screening submission runs.
    fn again(&self, exe: &Path) -> String {
        let s = &self.spec;
        let mut v: Vec<String> = vec![exe.display().to_string(), "slurm".into(), "submit".into()];
        v.extend(["--l1".into(), s.l1.display().to_string()]);
        v.extend(["--out".into(), s.out.display().to_string()]);
        if let Some(c) = &s.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        v.extend(s.select.args());
        if let Some(d) = s.from {
            v.extend(["--from".into(), d.to_string()]);
        }
        if let Some(d) = s.to {
            v.extend(["--to".into(), d.to_string()]);
        }
        if let Some(f) = &s.format {
            let x: Vec<&str> = f.iter().map(|x| x.ext()).collect();
            v.extend(["--format".into(), x.join(",")]);
        }
        for (k, x) in [
            ("--partition", &self.partition),
            ("--account", &self.account),
            ("--time", &self.time),
            ("--mem", &self.mem),
        ] {
            if let Some(x) = x {
                v.extend([k.to_string(), x.clone()]);
            }
        }
        for (k, x) in [
            ("--cpus-per-task", self.cpus_per_task),
            ("--max-parallel", self.max_parallel),
        ] {
            if let Some(x) = x {
                v.extend([k.to_string(), x.to_string()]);
            }
        }
        v.extend(["--max-array-size".into(), self.max_array_size.to_string()]);
        v.extend(["--fgmcal".into(), exe.display().to_string()]);
        v.extend(["--screen".into(), "local".into()]);
        v.iter().map(|x| sh_quote(x)).collect::<Vec<_>>().join(" ")
    }
}

/// What screening a submission left: done (plan now), or submitted as jobs.
enum Screened {
    Done,
    Submitted,
}

/// Screen as array tasks what no screening covers (where `--screen` says so). With
/// `--wait` this waits for them; else a plan job, waiting for them, submits the run.
fn screen(a: &SubmitArgs, exe: &Path) -> Result<Screened, i32> {
    if a.screen == ScreenMode::Local {
        return Ok(Screened::Done);
    }
    let archive = crate::cli::scan_archive(&a.spec.l1)?;
    let left = unscreened(&a.spec, &archive);
    let bytes: u64 = left.iter().map(|f| f.size).sum();
    if left.is_empty() || (a.screen == ScreenMode::Auto && bytes <= LOCAL_SCREEN_MAX_BYTES) {
        return Ok(Screened::Done);
    }
    let cfg = a.spec.config()?;
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("error: {e}");
        2
    };
    let n = left.len();
    let (batch_path, batch) = screening::write_batch(&a.spec.out, left, cfg.plan.screen_task_files)
        .map_err(|e| fail(&e))?;
    let dir = batch.dir(&a.spec.out);
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| fail(&e))?;
    let c = &cfg.plan.cost;
    let limits = a.limits();
    let tasks = batch.tasks();
    let group = tasks.div_ceil(limits.max_array_size).max(1);
    let elements: Vec<usize> = (0..tasks.div_ceil(group)).collect();
    let cpu = elements
        .iter()
        .map(|e| {
            (e * group..((e + 1) * group).min(tasks))
                .map(|i| batch.cpu_s_of(i, c))
                .sum::<f64>()
        })
        .fold(0.0, f64::max);
    let unit = batch.files.iter().map(|f| f.size).max().unwrap_or(0);
    // A day's file holds about a vector per 12 bytes at deflate 1 (docs/cluster.md).
    let sc = Script {
        job_name: format!("fgmcal-screen-{}", batch.id),
        name: "screen",
        dir: &dir,
        elements: &elements,
        max_parallel: a.max_parallel,
        options: a.options(
            time_limit(c, true, cpu, limits.cpus_per_task),
            mem_for(c, unit / 12, limits.cpus_per_task),
        ),
        command: format!(
            "{} task --screen {} --index \"$((SLURM_ARRAY_TASK_ID * {group}))\" --count {group}",
            sh_quote(&exe.display().to_string()),
            sh_quote(&batch_path.display().to_string())
        ),
        comment: format!("fgmcal screening batch {} ({n} L1 files)", batch.id),
    };
    let spath = dir.join("screen.sbatch");
    fgmcal::io::atomic::write_bytes(&spath, sc.text().as_bytes()).map_err(|e| fail(&e))?;
    println!(
        "screening: {n} L1 file(s), {:.1} GB, not screened yet: {tasks} task(s) of {} file(s) in {} array element(s)",
        bytes as f64 * 1e-9,
        batch.per_task,
        elements.len()
    );
    if a.dry_run {
        println!("screen    {} (dry run: not submitted)", spath.display());
        return Ok(Screened::Submitted);
    }
    let job = sbatch(&spath, &[]).map_err(|e| fail(&e))?;
    println!(
        "screen    job {job}: {tasks} task(s) ({})",
        ranges(&elements)
    );
    if a.wait {
        let t0 = std::time::Instant::now();
        match wait_for(std::slice::from_ref(&job), t0, a.wait_timeout) {
            Ok(true) => {}
            Ok(false) => {
                eprintln!(
                    "error: screening job {job} not finished after {} s",
                    t0.elapsed().as_secs()
                );
                return Err(1);
            }
            Err(e) => return Err(fail(&e)),
        }
        let still = unscreened(&a.spec, &archive).len();
        println!(
            "screening: job {job} done in {:.0} s, {still} file(s) left to the plan",
            t0.elapsed().as_secs_f64()
        );
        return Ok(Screened::Done);
    }
    // The rest of the submission, once screening has succeeded.
    let cwd = std::env::current_dir().map_err(|e| fail(&e))?;
    let pl = Script {
        job_name: format!("fgmcal-plan-{}", batch.id),
        name: "plan",
        dir: &dir,
        elements: &[0],
        max_parallel: None,
        options: a.options(c.min_time_s.max(600.0) as u64, mem_for(c, 0, 1) * 4),
        command: format!(
            "cd {} && {}",
            sh_quote(&cwd.display().to_string()),
            a.again(exe)
        ),
        comment: "plans the run and submits its jobs once the screening has succeeded".into(),
    };
    let ppath = dir.join("plan.sbatch");
    fgmcal::io::atomic::write_bytes(&ppath, pl.text().as_bytes()).map_err(|e| fail(&e))?;
    let pjob = sbatch(&ppath, std::slice::from_ref(&job)).map_err(|e| fail(&e))?;
    println!(
        "plan      job {pjob}: plans and submits the run after job {job}; its log: {}",
        dir.join("logs").display()
    );
    Ok(Screened::Submitted)
}

fn submit(a: SubmitArgs) -> i32 {
    let exe = match a.fgmcal.clone().map_or_else(std::env::current_exe, Ok) {
        Ok(p) => std::path::absolute(&p).unwrap_or(p),
        Err(e) => {
            eprintln!("error: cannot find this program: {e}; give --fgmcal PATH");
            return 2;
        }
    };
    match screen(&a, &exe) {
        Ok(Screened::Done) => {}
        Ok(Screened::Submitted) => return 0,
        Err(rc) => return rc,
    }
    let plan = match plan_of(&a.spec, ScreenMode::Local) {
        Ok(p) => p,
        Err(rc) => return rc,
    };
    let dir = plan.run_dir();
    // One submission of a run at a time.
    if !a.dry_run {
        if let Some(last) = read_submissions(&dir).last() {
            let ids: Vec<String> = last.jobs.values().map(|j| j.id.clone()).collect();
            match queued(&ids) {
                Ok(q) if !q.is_empty() => {
                    eprintln!(
                        "error: run {} still has {} task(s) in the queue (jobs {}): wait for them, or `scancel {}` first",
                        plan.run_id,
                        q.len(),
                        ids.join(","),
                        ids.join(" ")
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
    if let Err(rc) = write_plan(&plan, &dir.join("plan.json")) {
        return rc;
    }
    if let Err(e) = std::fs::create_dir_all(dir.join("logs")) {
        eprintln!("error: {}: {e}", dir.join("logs").display());
        return 2;
    }
    println!("{}", crate::cli::plan::summary(&plan));
    let sub = match submit_jobs(&a, &plan, &exe) {
        Ok(s) => s,
        Err(rc) => return rc,
    };
    if a.dry_run {
        println!("scripts under {}", dir.display());
        return 0;
    }
    let mut subs = read_submissions(&dir);
    subs.push(sub.clone());
    let written = serde_json::to_vec_pretty(&subs)
        .map_err(|e| e.to_string())
        .and_then(|t| {
            fgmcal::io::atomic::write_bytes(&submissions_path(&dir), &t).map_err(|e| e.to_string())
        });
    if let Err(e) = written {
        eprintln!("error: {e}");
        return 2;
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
    let ids: Vec<String> = sub.jobs.values().map(|j| j.id.clone()).collect();
    let t0 = std::time::Instant::now();
    match wait_for(&ids, t0, a.wait_timeout) {
        Ok(true) => finish(&plan, a.json, 5),
        Ok(false) => {
            eprintln!(
                "error: run {} not finished after {} s (jobs {} still queued)",
                plan.run_id,
                t0.elapsed().as_secs(),
                ids.join(",")
            );
            1
        }
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
}

/// Write and submit the script of every job with elements to run; a job whose
/// tasks are all done is left out, and its dependents wait for what it waited for.
fn submit_jobs(a: &SubmitArgs, plan: &Plan, exe: &Path) -> Result<Submission, i32> {
    let dir = plan.run_dir();
    let mut sub = Submission {
        submitted: chrono::Utc::now().format("%Y-%m-%dT%H:%M:%SZ").to_string(),
        ..Default::default()
    };
    // Job name → the Slurm jobs its dependents wait for.
    let mut waits: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for j in jobs(plan, &a.limits()) {
        let after: Vec<String> = j
            .after
            .iter()
            .flat_map(|n| waits.get(n).cloned().unwrap_or_default())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        let tasks = plan.stage(j.stage);
        // Merge, reconcile and fold always run: they fold the catalogue and write
        // the report.
        let todo: Vec<usize> = (0..j.elements())
            .filter(|&e| !j.stage.is_work() || j.tasks_of(e).any(|i| !task_done(plan, tasks[i])))
            .collect();
        let total = j.count;
        if todo.is_empty() {
            println!("{:<9} all {total} task(s) done: not submitted", j.name);
            waits.insert(j.name.clone(), after);
            continue;
        }
        let group = j.group;
        let command = format!(
            "{} task --plan {} --stage {} --index \"$(({} + SLURM_ARRAY_TASK_ID * {group}))\" --count {group}",
            sh_quote(&exe.display().to_string()),
            sh_quote(&dir.join("plan.json").display().to_string()),
            j.stage,
            j.first
        );
        let s = Script {
            job_name: format!("fgmcal-{}-{}", plan.run_id, j.name),
            name: &j.name,
            dir: &dir,
            elements: &todo,
            max_parallel: a.max_parallel,
            options: a.options(j.time_s, j.mem_mib),
            command,
            comment: format!(
                "fgmcal run {} job {}: {total} task(s), {group} per element; the cost model's largest element {:.0} CPU-s; `fgmcal slurm status {} --out {}`",
                plan.run_id,
                j.name,
                j.cpu_s,
                plan.run_id,
                plan.out.display()
            ),
        };
        let path = dir.join(format!("{}.sbatch", j.name));
        if let Err(e) = fgmcal::io::atomic::write_bytes(&path, s.text().as_bytes()) {
            eprintln!("error: {e}");
            return Err(2);
        }
        let limits = format!("--time {} --mem {}M", slurm_time(j.time_s), j.mem_mib);
        if a.dry_run {
            println!(
                "{:<9} {} element(s) of {group} of {total} task(s), {limits}: {} (dry run: not submitted)",
                j.name,
                todo.len(),
                path.display()
            );
            waits.insert(j.name.clone(), vec![format!("<{}>", j.name)]);
            continue;
        }
        let id = match sbatch(&path, &after) {
            Ok(id) => id,
            Err(e) => {
                eprintln!("error: {e}");
                return Err(2);
            }
        };
        println!(
            "{:<9} job {id}: {} of {total} task(s) in {} element(s) ({}), {limits}",
            j.name,
            todo.iter().map(|&e| j.tasks_of(e).len()).sum::<usize>(),
            todo.len(),
            ranges(&todo)
        );
        sub.jobs.insert(
            j.name.clone(),
            JobRecord {
                id: id.clone(),
                stage: j.stage.to_string(),
                first: j.first,
                count: j.count,
                group: j.group,
                elements: todo,
            },
        );
        waits.insert(j.name.clone(), vec![id]);
    }
    Ok(sub)
}

pub fn run(a: Args) -> i32 {
    match a.cmd {
        SlurmCmd::Submit(s) => submit(*s),
        SlurmCmd::Status(s) => status::status(s),
    }
}
