//! Running one task of a plan.

use super::fragments::{usage, Fragment, RunFile, TaskReport};
use super::inputs::{orbits_of, planned_archive, set_at};
use super::merge::{self, ShardSummary};
use super::stages::{fits_task, tables_task, StageCtx, StageOut};
use super::{pair, InstrumentPlan, Plan, Stage, TaskKind, FRAGMENT_SCHEMA};
use crate::catalogue::fragment;
use crate::io::calstore::TableSet;
use crate::pipeline::offsets_instrument::{load_prior, orbit_offsets_of};
use crate::pipeline::products_instrument::{run_levels, LevelJob};
use crate::pipeline::reprocess::Report;
use crate::pipeline::{InstrumentJob, PipelineError};
use crate::products::dynoff;
use crate::products::Level;
use crate::provenance::{self, InputRef};
use chrono::NaiveDate;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How a task is run.
#[derive(Clone, Copy)]
pub struct TaskRun<'a> {
    /// (done, total) of the task's units.
    pub progress: &'a (dyn Fn(u64, u64) + Sync),
    /// Fault injection for tests (`FGMCAL_FAILPOINT_MERGE_PAUSE_MS`): a merge task
    /// sleeps this long after each entry it puts into its shard, so that a test can
    /// kill it mid-write.
    pub merge_pause: Option<Duration>,
}

/// How a task ended.
pub enum TaskOutcome {
    /// Its fragment was present and its outputs unchanged: nothing was done.
    UpToDate,
    Done(Box<Fragment>),
    /// A merge or reconcile task: what its shard holds.
    Shard(ShardSummary),
    /// The fold: the run's report.
    Folded(Box<Report>),
}

/// Run one task of `plan`. Every file goes through temp-and-rename; the catalogue
/// is written by the fold alone.
pub fn run_task(
    plan: &Plan,
    stage: Stage,
    index: usize,
    how: &TaskRun,
) -> Result<TaskOutcome, PipelineError> {
    let task = plan.task(stage, index)?;
    match &task.kind {
        TaskKind::Merge { merges, tasks } => {
            let pause = how.merge_pause;
            return merge::merge_task(plan, task, (*merges, tasks), pause).map(TaskOutcome::Shard);
        }
        TaskKind::Reconcile { tasks, dir } => {
            return merge::reconcile_task(plan, task, dir, tasks).map(TaskOutcome::Shard)
        }
        TaskKind::Fold => return merge::fold(plan).map(|r| TaskOutcome::Folded(Box::new(r))),
        _ => {}
    }
    let frag_path = plan.fragment_path(&task.id);
    if Fragment::up_to_date(&frag_path, plan).is_some() {
        return Ok(TaskOutcome::UpToDate);
    }
    let (t0, (cpu0, _)) = (Instant::now(), usage());
    let out = &plan.out;
    let k = task.instrument.ok_or_else(|| {
        PipelineError::Plan(format!("{}: a work task without an instrument", task.id))
    })?;
    let ip = &plan.instruments[k];
    let (sc, inst) = (ip.spacecraft, ip.instrument);
    let archive = planned_archive(plan, ip, &task.l1_days)?;
    let days = archive.days.get(&(sc, inst)).cloned().unwrap_or_default();
    let run = provenance::RunContext::new(
        plan.recorded_command.clone(),
        plan.source_date_epoch
            .as_deref()
            .and_then(provenance::parse_epoch),
    );
    let job = InstrumentJob {
        archive: &archive,
        days: &days,
        sc,
        inst,
        out,
        cfg: &plan.config,
        dry_run: None,
        known: None,
        envelopes: false,
        run: &run,
    };
    let (prior, prior_ref) = load_prior(&archive, sc, inst)?;
    let mut rep = TaskReport::default();
    let cx = StageCtx {
        plan,
        task,
        ip,
        job: &job,
        prior: &prior,
        prior_ref: &prior_ref,
    };
    let made = match &task.kind {
        TaskKind::Offsets { orbits } => {
            let whole = orbits_of(ip, Some(orbits));
            let (orbits, _, skipped) =
                orbit_offsets_of(&job, &whole, &[], &prior, &prior_ref, how.progress)?;
            rep.orbits = orbits.len();
            rep.intervals = orbits.iter().map(|o| o.rows.len()).sum();
            rep.good = orbits
                .iter()
                .flat_map(|o| &o.rows)
                .filter(|r| r.good)
                .count();
            rep.offsets_skipped = skipped;
            rep.offsets_written = orbits.len() - skipped;
            StageOut {
                files: orbits
                    .iter()
                    .filter_map(|o| dynoff::live_path(out, sc, inst, o.orbit))
                    .collect(),
                run_files: Vec::new(),
            }
        }
        TaskKind::Fits { blocks } => fits_task(&cx, blocks, &mut rep)?,
        TaskKind::Tables { block } => tables_task(&cx, *block, &mut rep)?,
        TaskKind::Products { days, tasks } => products_task(&cx, (*days, tasks), how, &mut rep)?,
        TaskKind::Merge { .. } | TaskKind::Reconcile { .. } | TaskKind::Fold => {
            return Err(PipelineError::Plan(format!("{}: not a work task", task.id)))
        }
    };
    rep.seconds = t0.elapsed().as_secs_f64();
    let entries = fragment::entries_of(out, &made.files)?;
    let run_files = made
        .run_files
        .iter()
        .map(|p| RunFile::of(out, p))
        .collect::<Result<_, _>>()?;
    let (cpu1, rss) = usage();
    rep.cpu_s = cpu1 - cpu0;
    rep.max_rss_mib = rss;
    let frag = Fragment {
        schema: FRAGMENT_SCHEMA.into(),
        run_id: plan.run_id.clone(),
        task: task.id.clone(),
        entries,
        run_files,
        report: rep,
    };
    let text = serde_json::to_vec_pretty(&frag)
        .map_err(|e| PipelineError::Plan(format!("fragment: {e}")))?;
    if let Some(d) = frag_path.parent() {
        std::fs::create_dir_all(d).map_err(|e| crate::io::IoError::io(d, e))?;
    }
    crate::io::atomic::write_bytes(&frag_path, &text)?;
    Ok(TaskOutcome::Done(Box::new(frag)))
}

/// Whether a block of the instrument's final table could not be made (its fits or
/// tables task marked it): then L2 takes no final table, as in `reprocess`.
fn final_failed(plan: &Plan, ip: &InstrumentPlan) -> Result<bool, PipelineError> {
    let dir = plan.no_final_dir();
    let rd = match std::fs::read_dir(&dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
        Err(e) => return Err(crate::io::IoError::io(&dir, e).into()),
    };
    let prefix = format!("{}_", pair(ip));
    Ok(rd.flatten().any(|e| {
        let n = e.file_name().to_string_lossy().into_owned();
        n.starts_with(&prefix) && !crate::io::atomic::is_temp_name(&n)
    }))
}

/// A products task: L2pre and, for the survey instrument, L2 of its days, with the
/// blocks of the tables that cover them (the fragments of the tables tasks it
/// waits for: those of its days and a day around).
fn products_task(
    cx: &StageCtx,
    (days, covering): ((NaiveDate, NaiveDate), &[usize]),
    how: &TaskRun,
    rep: &mut TaskReport,
) -> Result<StageOut, PipelineError> {
    let StageCtx { plan, task, ip, .. } = *cx;
    let job = cx.job;
    let (sc, inst, out, cfg) = (ip.spacecraft, ip.instrument, &plan.out, &plan.config);
    let tables = plan.stage(Stage::Tables);
    let frags: Vec<Fragment> = covering
        .iter()
        .map(|&j| {
            let t = tables.get(j).ok_or_else(|| {
                PipelineError::Plan(format!("{}: no tables task {j}; fix: plan again", task.id))
            })?;
            Fragment::read(&plan.fragment_path(&t.id))
        })
        .collect::<Result<_, _>>()?;
    let pre_paths: Vec<PathBuf> = frags
        .iter()
        .flat_map(|f| f.report.preliminary_tables.iter().cloned())
        .collect();
    if pre_paths.is_empty() {
        return Err(PipelineError::Plan(format!(
            "{}: no preliminary table in its tables tasks' fragments",
            pair(ip)
        )));
    }
    let pre = set_at(out, sc, inst, &pre_paths)?;
    let pre_parents = frags
        .first()
        .map_or(Vec::new(), |f| f.report.pre_parents.clone());
    // L2 takes the final table only whole, as `reprocess` makes it or none.
    let has_final = plan.stage(Stage::Fits).iter().any(|t| {
        t.instrument == task.instrument
            && matches!(&t.kind, TaskKind::Fits { blocks } if !blocks.is_empty())
    });
    let fin_paths: Vec<PathBuf> = frags
        .iter()
        .flat_map(|f| f.report.final_tables.iter().cloned())
        .collect();
    let mut fin_parents: Vec<InputRef> = Vec::new();
    for p in frags.iter().flat_map(|f| &f.report.final_parents) {
        if !fin_parents.contains(p) {
            fin_parents.push(p.clone());
        }
    }
    let fin: Option<TableSet> = if inst == cfg.products.survey_instrument
        && has_final
        && !fin_paths.is_empty()
        && !final_failed(plan, ip)?
    {
        Some(set_at(out, sc, inst, &fin_paths)?)
    } else {
        None
    };
    let mut jobs = vec![LevelJob {
        level: Level::L2pre,
        table: &pre,
        table_parents: &pre_parents,
    }];
    if let Some(t) = &fin {
        jobs.push(LevelJob {
            level: Level::L2,
            table: t,
            table_parents: &fin_parents,
        });
    }
    let per_level = run_levels(job, &jobs, &ip.orbits, Some(days), how.progress)?;
    let mut made = StageOut::default();
    for (lj, v) in jobs.iter().zip(per_level) {
        made.files
            .extend(v.iter().flat_map(|p| p.files.iter().cloned()));
        rep.products.insert(lj.level, v);
    }
    Ok(made)
}
