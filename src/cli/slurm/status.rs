//! What became of a run's tasks: the submissions of a run, Slurm's queue, the exit
//! codes and logs of the array elements.

use fgmcal::pipeline::graph::{task_done, Plan, Stage, Task};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One submitted job array: its Slurm job id and what its elements run.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct JobRecord {
    pub id: String,
    pub stage: String,
    /// The job's tasks are `first .. first + count` of `stage`, `group` per element.
    pub first: usize,
    pub count: usize,
    pub group: usize,
    /// The elements submitted.
    pub elements: Vec<usize>,
}

impl JobRecord {
    /// The element that runs task `t`, if this job does.
    pub fn element_of(&self, t: &Task) -> Option<usize> {
        (t.stage().as_str() == self.stage
            && t.index >= self.first
            && t.index < self.first + self.count)
            .then(|| (t.index - self.first) / self.group.max(1))
    }
}

/// One submission of a run: its jobs by name.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct Submission {
    pub submitted: String,
    pub jobs: BTreeMap<String, JobRecord>,
}

pub(super) fn submissions_path(dir: &Path) -> PathBuf {
    dir.join("submissions.json")
}

pub(super) fn read_submissions(dir: &Path) -> Vec<Submission> {
    std::fs::read_to_string(submissions_path(dir))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

/// Array elements of `jobs` still in the queue: "<job>_<index>" → state.
pub(super) fn queued(jobs: &[String]) -> Result<BTreeMap<String, String>, String> {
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

/// Wait until `jobs` have left the queue (false: `timeout` s passed first).
pub(super) fn wait_for(
    jobs: &[String],
    t0: std::time::Instant,
    timeout: Option<u64>,
) -> Result<bool, String> {
    loop {
        if queued(jobs)?.is_empty() {
            return Ok(true);
        }
        if timeout.is_some_and(|s| t0.elapsed().as_secs() >= s) {
            return Ok(false);
        }
        std::thread::sleep(std::time::Duration::from_secs(2));
    }
}

#[derive(Debug, Serialize)]
pub(super) struct TaskState {
    pub stage: String,
    pub index: usize,
    pub id: String,
    /// done, queued, failed, not run.
    pub state: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exit_code: Option<i32>,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub why: String,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub log_tail: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<PathBuf>,
}

/// The newest log of array element `e` of job `name`.
fn newest_log(dir: &Path, name: &str, e: usize) -> Option<PathBuf> {
    let prefix = format!("{name}-{e}-");
    std::fs::read_dir(dir.join("logs"))
        .ok()?
        .flatten()
        .filter(|x| {
            let n = x.file_name().to_string_lossy().into_owned();
            n.starts_with(&prefix) && n.ends_with(".log")
        })
        .max_by_key(|x| x.metadata().and_then(|m| m.modified()).ok())
        .map(|x| x.path())
}

fn tail(p: &Path, n: usize) -> Vec<String> {
    let text = std::fs::read_to_string(p).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(n)..]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// The state of every task of `plan`.
pub(super) fn states(plan: &Plan, lines: usize) -> Result<Vec<TaskState>, String> {
    let dir = plan.run_dir();
    let subs = read_submissions(&dir);
    let last = subs.last().cloned().unwrap_or_default();
    let ids: Vec<String> = last.jobs.values().map(|j| j.id.clone()).collect();
    let q = queued(&ids)?;
    let mut v = Vec::new();
    for t in &plan.tasks {
        let mut s = TaskState {
            stage: t.stage().to_string(),
            index: t.index,
            id: t.id.clone(),
            state: String::new(),
            exit_code: None,
            why: String::new(),
            log_tail: Vec::new(),
            log: None,
        };
        // The newest submission that ran the task: its job, element, queue state.
        let ran = subs.iter().rev().find_map(|sub| {
            sub.jobs.iter().find_map(|(name, j)| {
                j.element_of(t)
                    .filter(|e| j.elements.contains(e))
                    .map(|e| (name.clone(), j.id.clone(), e))
            })
        });
        let mut rc: Option<i32> = None;
        let mut in_queue = None;
        if let Some((name, job, e)) = &ran {
            s.log = newest_log(&dir, name, *e);
            rc = std::fs::read_to_string(dir.join("status").join(format!("{name}-{e}.rc")))
                .ok()
                .and_then(|x| x.trim().parse().ok());
            in_queue = q.get(&format!("{job}_{e}"));
        }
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
            if t.stage() != Stage::Offsets && !subs.is_empty() {
                s.why = "waits for the stage before".into();
            }
        }
        v.push(s);
    }
    Ok(v)
}

pub(super) fn print_states(v: &[TaskState]) {
    for st in Stage::ALL {
        let of: Vec<&TaskState> = v.iter().filter(|s| s.stage == st.as_str()).collect();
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

/// After the run's jobs left the queue: the state of every task, and the report.
pub(super) fn finish(plan: &Plan, json: bool, lines: usize) -> i32 {
    let v = match states(plan, lines) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let report = std::fs::read_to_string(plan.report_path())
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

#[derive(clap::Args)]
pub(super) struct StatusArgs {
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

pub(super) fn status(a: StatusArgs) -> i32 {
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
