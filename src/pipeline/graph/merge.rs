//! The end of a run, with no serial walk over the mission's files: merge tasks fold
//! the fragments of a stage into shards as that stage ends (in parallel, at most
//! `plan.merge_task_fragments` fragments each), reconcile tasks list one directory
//! of the tree each against the shards and the catalogue, and the fold attaches
//! the shards to `<out>/catalogue.sqlite` and writes the run report from the
//! reconcile tasks' parts (docs/cluster.md).

use super::fragments::{usage, Fragment, TaskReport};
use super::inputs::set_at;
use super::{Plan, Stage, Task};
use crate::catalogue::shard::{self, ShardCounts, ShardWriter};
use crate::pipeline::products_day::DayProduct;
use crate::pipeline::reprocess::{DayOrbitFlags, InstrumentReport, Report, UncertainDay};
use crate::pipeline::screen::SampleAccounting;
use crate::pipeline::tables;
use crate::pipeline::PipelineError;
use crate::products::Level;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The key of a shard's part of the report.
const PART: &str = "part";

/// What a merge or reconcile task left.
#[derive(Clone, Debug, Serialize)]
pub struct ShardSummary {
    pub task: String,
    pub path: PathBuf,
    pub counts: ShardCounts,
    pub seconds: f64,
    pub cpu_s: f64,
}

/// A merge task's part of the run report: its tasks' reports, in task order.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct MergePart {
    stage: Stage,
    reports: Vec<TaskReport>,
    seconds: f64,
    cpu_s: f64,
}

/// A reconcile task's part: the instrument's report (where the directory is an
/// instrument's own) and the temporary files it removed.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct ReconcilePart {
    report: Option<InstrumentReport>,
    errors: Vec<String>,
    removed_temp_files: Vec<String>,
    added: Vec<String>,
    updated: Vec<String>,
    unreadable: Vec<String>,
    seconds: f64,
    cpu_s: f64,
}

fn mtime(p: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

fn json<T: Serialize>(v: &T) -> Result<String, PipelineError> {
    serde_json::to_string(v).map_err(|e| PipelineError::Plan(format!("shard part: {e}")))
}

/// A day's product as the report needs it: its record's inputs and tables left
/// out (the catalogue has them).
fn thin(mut r: TaskReport) -> TaskReport {
    for p in r.products.values_mut().flatten() {
        p.record.inputs.clear();
        p.record.tables.clear();
        p.record.parameters = serde_json::Value::Null;
    }
    r
}

/// A merge task: the fragments of its tasks into its shard. A fragment older than
/// the last report was counted by that run's fold: its files were up to date for
/// this one.
pub(super) fn merge_task(
    plan: &Plan,
    task: &Task,
    (of, folds): (Stage, &[usize]),
    pause: Option<Duration>,
) -> Result<ShardSummary, PipelineError> {
    let (t0, (cpu0, _)) = (Instant::now(), usage());
    let tasks = plan.stage(of);
    let last = mtime(&plan.report_path());
    let mut entries = Vec::new();
    let mut reports = Vec::with_capacity(folds.len());
    let mut missing = Vec::new();
    for &i in folds {
        let t = tasks.get(i).ok_or_else(|| {
            PipelineError::Plan(format!(
                "{}: stage {of} has no task {i}; fix: plan again",
                task.id
            ))
        })?;
        let path = plan.fragment_path(&t.id);
        let Some(f) = Fragment::up_to_date(&path, plan) else {
            missing.push(t.id.clone());
            continue;
        };
        let mut r = f.report;
        if last.is_some_and(|l| mtime(&path).is_some_and(|m| m <= l)) {
            r.offsets_skipped += r.offsets_written;
            r.offsets_written = 0;
            r.tables_written = 0;
            for p in r.products.values_mut().flatten() {
                p.skipped = true;
            }
        }
        entries.extend(f.entries);
        reports.push(thin(r));
    }
    if !missing.is_empty() {
        return Err(PipelineError::Plan(format!(
            "{}: {} task(s) not done or their outputs changed since: {}; fix: submit again (only these run)",
            task.id,
            missing.len(),
            missing.join(", ")
        )));
    }
    let target = plan.shard_path(&task.id);
    let mut w = ShardWriter::create(&target)?;
    w.put_fragments(&plan.out, &entries, pause)?;
    let (cpu1, _) = usage();
    let part = MergePart {
        stage: of,
        reports,
        seconds: t0.elapsed().as_secs_f64(),
        cpu_s: cpu1 - cpu0,
    };
    commit_shard(w, &part, task, target, t0, cpu0)
}

/// Commit shard `w` at `path` with `part` as its report part: task `task`'s summary,
/// timed from `t0` and `cpu0`.
fn commit_shard(
    w: ShardWriter,
    part: &impl Serialize,
    task: &Task,
    path: PathBuf,
    t0: Instant,
    cpu0: f64,
) -> Result<ShardSummary, PipelineError> {
    w.set_meta(PART, &json(part)?)?;
    let counts = w.commit()?;
    Ok(ShardSummary {
        task: task.id.clone(),
        path,
        counts,
        seconds: t0.elapsed().as_secs_f64(),
        cpu_s: usage().0 - cpu0,
    })
}

/// The shards of merge tasks `ix`, each present (else the merge task has not run).
fn merge_shards<'a>(
    plan: &'a Plan,
    task: &Task,
    ix: &[usize],
) -> Result<Vec<(&'a Task, PathBuf)>, PipelineError> {
    let merges = plan.stage(Stage::Merge);
    let mut v = Vec::new();
    let mut missing = Vec::new();
    for &i in ix {
        let m = merges.get(i).copied().ok_or_else(|| {
            PipelineError::Plan(format!("{}: no merge task {i}; fix: plan again", task.id))
        })?;
        let p = plan.shard_path(&m.id);
        if p.is_file() {
            v.push((m, p));
        } else {
            missing.push(m.id.clone());
        }
    }
    if !missing.is_empty() {
        return Err(PipelineError::Plan(format!(
            "{}: the shards of {} merge task(s) are missing: {}; fix: submit again",
            task.id,
            missing.len(),
            missing.join(", ")
        )));
    }
    Ok(v)
}

/// A reconcile task: its directory of the tree (live and under `superseded/`)
/// listed; the files that neither the shards of the merge tasks writing into it
/// nor the catalogue know with their present size and mtime are read into its
/// shard; temporary files of killed tasks removed (every task has ended). Where the
/// directory is an instrument's own, the instrument's part of the run report.
pub(super) fn reconcile_task(
    plan: &Plan,
    task: &Task,
    dir: &str,
    merges: &[usize],
) -> Result<ShardSummary, PipelineError> {
    let (t0, (cpu0, _)) = (Instant::now(), usage());
    let out = &plan.out;
    let prefixes = [format!("{dir}/"), format!("superseded/{dir}/")];
    let shards = merge_shards(plan, task, merges)?;
    // The catalogue's view, then the shards' (newer) over it.
    let cat = out.join(crate::catalogue::FILE_NAME);
    let mut in_catalogue: BTreeMap<String, (i64, i64)> = BTreeMap::new();
    if cat.is_file() {
        for p in &prefixes {
            match shard::stamps_under(&cat, p) {
                Ok(m) => in_catalogue.extend(m),
                Err(e) => tracing::warn!("{e}: the files under {p} not in a shard are read again"),
            }
        }
    }
    let mut known = in_catalogue.clone();
    let mut parts: Vec<MergePart> = Vec::new();
    for (_, s) in &shards {
        for p in &prefixes {
            known.extend(shard::stamps_under(s, p)?);
        }
        let text = shard::meta(s, PART)?.ok_or_else(|| {
            PipelineError::Plan(format!(
                "{}: no report part; fix: submit again",
                s.display()
            ))
        })?;
        parts.push(serde_json::from_str(&text).map_err(|e| {
            PipelineError::Plan(format!(
                "{}: report part: {e}; fix: submit again",
                s.display()
            ))
        })?);
    }
    let mut listing = Vec::new();
    let mut part = ReconcilePart::default();
    for p in &prefixes {
        let (files, temps) = shard::list_tree(out, p)?;
        for t in temps {
            std::fs::remove_file(&t).map_err(|e| crate::io::IoError::io(&t, e))?;
            part.removed_temp_files
                .push(t.strip_prefix(out).unwrap_or(&t).display().to_string());
        }
        listing.extend(files);
    }
    let mut changed = Vec::new();
    for (rel, size, m) in &listing {
        match known.get(rel) {
            Some(s) if *s == (*size, *m) => {}
            _ => {
                if in_catalogue.contains_key(rel) {
                    part.updated.push(rel.clone());
                } else {
                    part.added.push(rel.clone());
                }
                changed.push(rel.clone());
            }
        }
    }
    let target = plan.shard_path(&task.id);
    let mut w = ShardWriter::create(&target)?;
    w.put_listing(&prefixes, &listing)?;
    part.unreadable = w.put_files(out, &changed)?;
    if let Some(k) = task.instrument {
        let (r, errors) = instrument_report(plan, k, &parts)?;
        part.report = Some(r);
        part.errors = errors;
    }
    part.seconds = t0.elapsed().as_secs_f64();
    part.cpu_s = usage().0 - cpu0;
    commit_shard(w, &part, task, target, t0, cpu0)
}

/// The report of instrument `k` from its merge tasks' parts (in stage and task
/// order), as `reprocess` gives it, and its errors.
fn instrument_report(
    plan: &Plan,
    k: usize,
    parts: &[MergePart],
) -> Result<(InstrumentReport, Vec<String>), PipelineError> {
    let ip = &plan.instruments[k];
    let (sc, inst) = (ip.spacecraft, ip.instrument);
    let mut errors = Vec::new();
    for f in &ip.input.rejected {
        errors.extend(f.errors.iter().map(|e| format!("{sc} {inst}: {e}")));
    }
    let mut r = InstrumentReport {
        spacecraft: sc.to_string(),
        instrument: inst.to_string(),
        notes: ip.notes.clone(),
        ..Default::default()
    };
    let mut input = ip.input.clone();
    if let Some(e) = &ip.error {
        errors.push(format!("{sc} {inst}: {e}"));
        r.inputs = input;
        return Ok((r, errors));
    }
    let mut levels: BTreeMap<Level, Vec<DayProduct>> = BTreeMap::new();
    // The blocks of the tables in time order (the tables tasks are), and whether
    // the final table failed.
    let (mut pre_tables, mut final_tables) = (Vec::new(), Vec::new());
    let mut table_failed = false;
    for part in parts {
        for x in &part.reports {
            match part.stage {
                Stage::Offsets => {
                    r.orbits += x.orbits;
                    r.intervals += x.intervals;
                    r.good_fraction += x.good as f64;
                    r.offsets_written += x.offsets_written;
                    r.offsets_skipped += x.offsets_skipped;
                    r.times.offsets_s += x.seconds;
                }
                Stage::Fits => {
                    r.blocks_fitted += x.blocks_fitted;
                    r.blocks_reused += x.blocks_reused;
                    table_failed |= !x.errors.is_empty();
                    r.times.tables_s += x.seconds;
                    errors.extend(x.errors.iter().cloned());
                }
                Stage::Tables => {
                    r.tables_written += x.tables_written;
                    pre_tables.extend(x.preliminary_tables.iter().cloned());
                    final_tables.extend(x.final_tables.iter().cloned());
                    table_failed |= !x.errors.is_empty();
                    r.times.tables_s += x.seconds;
                    errors.extend(x.errors.iter().cloned());
                }
                _ => {
                    for (l, v) in &x.products {
                        levels.entry(*l).or_default().extend(v.iter().cloned());
                    }
                    r.times.products_s += x.seconds;
                }
            }
        }
    }
    r.good_fraction /= r.intervals.max(1) as f64;
    let text =
        |v: &[PathBuf]| -> Vec<String> { v.iter().map(|p| p.display().to_string()).collect() };
    r.preliminary_tables = text(&pre_tables);
    if table_failed {
        // As `reprocess` reports a final table it could not make.
        r.blocks_fitted = 0;
        r.blocks_reused = 0;
    } else {
        r.tables_reused = r.blocks_fitted == 0;
        r.final_tables = text(&final_tables);
        // The eclipses, jumps and rows per orbit, as reprocess reports them, from
        // the blocks' headers.
        match set_at(&plan.out, sc, inst, &final_tables) {
            Ok(set) => {
                r.eclipses = tables::eclipses_of_set(&set);
                r.in_flight = tables::in_flight_summary_of_set(&set);
                let (jumps, per_orbit) = tables::summary_of_set(&set);
                r.jumps = jumps;
                let rows: Vec<usize> = per_orbit.iter().map(|o| o.rows).collect();
                r.rows_per_orbit_mean =
                    rows.iter().sum::<usize>() as f64 / rows.len().max(1) as f64;
                r.rows_per_orbit_max = rows.iter().copied().max().unwrap_or(0);
            }
            Err(e) => errors.push(format!("{sc} {inst}: {e}")),
        }
    }
    for level in [Level::L2pre, Level::L2] {
        let Some(v) = levels.get_mut(&level) else {
            continue;
        };
        v.sort_by_key(|p| p.date);
        for p in v.iter() {
            if p.skipped {
                r.products_skipped += p.files.len();
            } else {
                r.products_written += p.files.len();
            }
        }
        if level == Level::L2pre {
            r.days = v.len();
            r.vectors = v.iter().map(|p| p.samples).sum();
            input.add_span_warnings(v);
        }
        r.accounting.push(SampleAccounting::of(level, &input, v));
        r.uncertain_days.extend(UncertainDay::of(
            level,
            v,
            plan.config.calibrate.sigma_flag_nt,
        ));
        r.orbit_flags.extend(DayOrbitFlags::of(level, v));
    }
    r.inputs = input;
    Ok((r, errors))
}

/// Temporary files directly in `dir` (not below it), removed; their paths relative
/// to `out`.
fn sweep_dir(out: &Path, dir: &Path) -> Result<Vec<String>, PipelineError> {
    let mut removed = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(removed);
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if crate::io::atomic::is_temp_name(&name) && e.file_type().is_ok_and(|t| t.is_file()) {
            let p = e.path();
            std::fs::remove_file(&p).map_err(|x| crate::io::IoError::io(&p, x))?;
            removed.push(p.strip_prefix(out).unwrap_or(&p).display().to_string());
        }
    }
    Ok(removed)
}

/// The fold: the shards of every merge and reconcile task attached to the
/// catalogue (`catalogue::shard::attach`), the run report from the reconcile
/// tasks' parts, the temporary files of killed tasks in the run's directory
/// removed. It reads no fragment and lists no directory of the tree.
pub fn fold(plan: &Plan) -> Result<Report, PipelineError> {
    let t0 = Instant::now();
    let out = &plan.out;
    let _lock = crate::io::lock::OutLock::take(out)?;
    let run = plan.run_dir();
    let mut removed = sweep_dir(out, out)?;
    for d in [
        "fragments",
        "shards",
        "fits",
        "no-final",
        "status",
        "logs",
        "",
    ] {
        removed.extend(sweep_dir(out, &run.join(d))?);
    }
    let ends: Vec<&Task> = plan
        .tasks
        .iter()
        .filter(|t| matches!(t.stage(), Stage::Merge | Stage::Reconcile))
        .collect();
    let paths: Vec<PathBuf> = ends.iter().map(|t| plan.shard_path(&t.id)).collect();
    let missing: Vec<&str> = ends
        .iter()
        .zip(&paths)
        .filter(|(_, p)| !p.is_file())
        .map(|(t, _)| t.id.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(PipelineError::Plan(format!(
            "fold: {} merge or reconcile task(s) have left no shard: {}; fix: submit again (only what is not done runs)",
            missing.len(),
            missing.join(", ")
        )));
    }
    let params = plan.config.recorded_parameters();
    shard::attach(out, Some(&plan.l1_root), Some(&params), "cluster", &paths)?;
    let mut report = Report {
        from: plan.from,
        to: plan.to,
        threads: rayon::current_num_threads(),
        ..Default::default()
    };
    let mut owned: BTreeMap<usize, ReconcilePart> = BTreeMap::new();
    for (t, p) in ends.iter().zip(&paths) {
        if t.stage() != Stage::Reconcile {
            continue;
        }
        let text = shard::meta(p, PART)?.unwrap_or_default();
        let part: ReconcilePart = serde_json::from_str(&text).map_err(|e| {
            PipelineError::Plan(format!(
                "{}: report part: {e}; fix: submit again",
                p.display()
            ))
        })?;
        removed.extend(part.removed_temp_files.iter().cloned());
        if let Some(k) = t.instrument {
            owned.insert(k, part);
        }
    }
    for k in 0..plan.instruments.len() {
        let part = owned.remove(&k).ok_or_else(|| {
            PipelineError::Plan(format!(
                "fold: no reconcile task reports instrument {}; fix: plan again",
                super::pair(&plan.instruments[k])
            ))
        })?;
        report.errors.extend(part.errors);
        report.instruments.extend(part.report);
    }
    removed.sort();
    report.removed_temp_files = removed;
    report.finish(t0);
    let text = serde_json::to_vec_pretty(&report)
        .map_err(|e| PipelineError::Plan(format!("report: {e}")))?;
    std::fs::create_dir_all(&run).map_err(|e| crate::io::IoError::io(&run, e))?;
    crate::io::atomic::write_bytes(&plan.report_path(), &text)?;
    Ok(report)
}
