//! What a finished task leaves: its fragment (the catalogue entries of its outputs
//! and its part of the report), and whether a task is done.

use super::{stamp_of, Plan, Stage, Task, TaskKind, FRAGMENT_SCHEMA};
use crate::catalogue::fragment::FragmentEntry;
use crate::pipeline::products_day::DayProduct;
use crate::pipeline::PipelineError;
use crate::products::Level;
use crate::provenance::InputRef;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A task's part of the run report.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TaskReport {
    pub orbits: usize,
    pub intervals: usize,
    pub good: usize,
    pub offsets_written: usize,
    pub offsets_skipped: usize,
    /// Table blocks stored now (a tables task's preliminary and final block).
    pub tables_written: usize,
    /// Final blocks fitted, and taken as stored (a fits task's).
    pub blocks_fitted: usize,
    pub blocks_reused: usize,
    /// A tables task's block of the preliminary and of the final table.
    pub preliminary_tables: Vec<PathBuf>,
    pub final_tables: Vec<PathBuf>,
    /// The tables' parents (prior; for the final block, the dynamic offsets it is
    /// fitted on), for the products tasks.
    pub pre_parents: Vec<InputRef>,
    pub final_parents: Vec<InputRef>,
    /// Products by level (`l2pre`, `l2`), by day.
    pub products: BTreeMap<Level, Vec<DayProduct>>,
    /// Wall time of the task, s.
    pub seconds: f64,
    /// CPU time of the task (user + system, all threads), s.
    #[serde(default)]
    pub cpu_s: f64,
    /// Peak resident memory of the process when the task ended, MiB (of the array
    /// element so far, where one process runs several tasks).
    #[serde(default)]
    pub max_rss_mib: f64,
    /// Errors that leave the task done (the final table could not be made).
    pub errors: Vec<String>,
}

/// What a finished task leaves: the catalogue entries of its outputs and its part
/// of the report.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Fragment {
    pub schema: String,
    pub run_id: String,
    pub task: String,
    pub entries: Vec<FragmentEntry>,
    /// Files the task left in the run's directory for later tasks (a fits task's fit
    /// files, marks of blocks without a final table): checked like the entries,
    /// never catalogued.
    pub run_files: Vec<RunFile>,
    pub report: TaskReport,
}

/// A file in the run's directory with its stamp, relative to the output root.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunFile {
    pub path: String,
    pub size: u64,
    pub mtime_ns: i64,
}

impl RunFile {
    pub(super) fn of(out: &Path, p: &Path) -> Result<RunFile, PipelineError> {
        let (size, mtime_ns) = stamp_of(p)?;
        Ok(RunFile {
            path: p
                .strip_prefix(out)
                .unwrap_or(p)
                .to_string_lossy()
                .into_owned(),
            size,
            mtime_ns,
        })
    }
}

impl Fragment {
    pub fn read(path: &Path) -> Result<Fragment, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::io::IoError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| {
            PipelineError::Plan(format!(
                "{}: not a task fragment ({e}); fix: delete it and run the task again",
                path.display()
            ))
        })
    }

    /// Present for this run and every output as the task left it.
    pub(super) fn up_to_date(path: &Path, plan: &Plan) -> Option<Fragment> {
        let f = Fragment::read(path).ok()?;
        if f.schema != FRAGMENT_SCHEMA || f.run_id != plan.run_id {
            return None;
        }
        let same = |p: &str, size: u64, mtime_ns: i64| {
            stamp_of(&plan.out.join(p)).is_ok_and(|s| s == (size, mtime_ns))
        };
        (f.entries.iter().all(|e| same(&e.path, e.size, e.mtime_ns))
            && f.run_files
                .iter()
                .all(|r| same(&r.path, r.size, r.mtime_ns)))
        .then_some(f)
    }
}

fn mtime(p: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// Whether a task is done: a work task's fragment is present and its outputs are as
/// it left them; a merge task's shard is newer than the fragments it folds, a
/// reconcile task's than the shards it lists against; the fold's report is newer
/// than every shard.
pub fn task_done(plan: &Plan, t: &Task) -> bool {
    fn newer(p: &Path, than: impl Iterator<Item = PathBuf>) -> bool {
        let Some(m) = mtime(p) else { return false };
        for q in than {
            if mtime(&q).is_none_or(|x| x > m) {
                return false;
            }
        }
        true
    }
    match &t.kind {
        TaskKind::Merge { merges, tasks: ix } => {
            let tasks = plan.stage(*merges);
            let frags = ix
                .iter()
                .filter_map(|&i| tasks.get(i))
                .map(|x| plan.fragment_path(&x.id));
            newer(&plan.shard_path(&t.id), frags)
        }
        TaskKind::Reconcile { tasks: ix, .. } => {
            let merges = plan.stage(Stage::Merge);
            let shards = ix
                .iter()
                .filter_map(|&i| merges.get(i))
                .map(|x| plan.shard_path(&x.id));
            newer(&plan.shard_path(&t.id), shards)
        }
        TaskKind::Fold => {
            let shards = plan
                .tasks
                .iter()
                .filter(|x| matches!(x.stage(), Stage::Merge | Stage::Reconcile))
                .map(|x| plan.shard_path(&x.id));
            newer(&plan.report_path(), shards)
        }
        TaskKind::Offsets { .. }
        | TaskKind::Fits { .. }
        | TaskKind::Tables { .. }
        | TaskKind::Products { .. } => {
            Fragment::up_to_date(&plan.fragment_path(&t.id), plan).is_some()
        }
    }
}

/// CPU time (user + system) of this process, s, and its peak resident memory, MiB.
pub(super) fn usage() -> (f64, f64) {
    // SAFETY: getrusage only writes into the struct it is given.
    let mut r: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut r) } != 0 {
        return (0.0, 0.0);
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (s(r.ru_utime) + s(r.ru_stime), r.ru_maxrss as f64 / 1024.0)
}
