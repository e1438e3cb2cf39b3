//! The fits and tables tasks: a block's temperature model fitted alone (or taken
//! as stored), and its tables compressed with the pins of its neighbours' fits.

use super::fragments::TaskReport;
use super::inputs::{orbit_plan, read_offsets};
use super::{InstrumentPlan, Plan, Task};
use crate::pipeline::fit_file::{self, FitFile, FitOutcome, FIT_SCHEMA};
use crate::pipeline::offsets_instrument::{preliminary_block, table_parents};
use crate::pipeline::tables::{self, BlockEdge};
use crate::pipeline::{InstrumentJob, PipelineError};
use crate::products::dynoff::OrbitOffsets;
use crate::provenance::InputRef;
use crate::table::CalTable;
use chrono::NaiveDate;
use std::path::PathBuf;

/// What a fits or tables task works with.
#[derive(Clone, Copy)]
pub(super) struct StageCtx<'a> {
    pub plan: &'a Plan,
    pub task: &'a Task,
    pub ip: &'a InstrumentPlan,
    pub job: &'a InstrumentJob<'a>,
    pub prior: &'a CalTable,
    pub prior_ref: &'a InputRef,
}

/// The files a task leaves: those the catalogue lists, and those in the run's
/// directory for later tasks.
#[derive(Default)]
pub(super) struct StageOut {
    pub files: Vec<PathBuf>,
    pub run_files: Vec<PathBuf>,
}

/// Mark the block from `first_day` as one without a final table (the text says
/// why); the products tasks then make no L2 for the instrument, as `reprocess`.
fn mark_no_final(cx: &StageCtx, first_day: NaiveDate, why: &str) -> Result<PathBuf, PipelineError> {
    let p = cx.plan.no_final_path(cx.job.sc, cx.job.inst, first_day);
    if let Some(d) = p.parent() {
        std::fs::create_dir_all(d).map_err(|e| crate::io::IoError::io(d, e))?;
    }
    crate::io::atomic::write_bytes(&p, why.as_bytes())?;
    Ok(p)
}

enum FitsError {
    /// What it reads is not in place (an offsets task has not run): the task fails.
    Task(PipelineError),
    /// The final table cannot be made, as `reprocess` finds (reported there, and
    /// L2pre made alone): the task is done, its fit files say why.
    Table(PipelineError),
}

/// A fits task: for each of its blocks, whether it is taken as stored or fitted
/// (`tables::plan_blocks`, as `reprocess` decides it), and the block's fit
/// file. Returns the fit files written.
pub(super) fn fits_task(
    cx: &StageCtx,
    blocks: &[NaiveDate],
    rep: &mut TaskReport,
) -> Result<StageOut, PipelineError> {
    let StageCtx {
        plan,
        task,
        ip,
        job,
        prior,
        prior_ref,
    } = *cx;
    let (sc, inst, out) = (job.sc, job.inst, job.out);
    let file = |first_day: NaiveDate, key, parents, outcome| FitFile {
        schema: FIT_SCHEMA.into(),
        run_id: plan.run_id.clone(),
        spacecraft: sc,
        instrument: inst,
        first_day,
        key,
        parents,
        outcome,
    };
    let oplan = orbit_plan(ip);
    let made = (|| -> Result<Vec<FitFile>, FitsError> {
        let layout = tables::block_layout(job, &oplan, ip.limit, None).map_err(FitsError::Table)?;
        let ks: Vec<usize> = blocks
            .iter()
            .map(|d| {
                layout.index_of(*d).ok_or_else(|| {
                    FitsError::Task(PipelineError::Plan(format!(
                        "{sc} {inst}: the archive has no table block from {d} now; fix: plan again"
                    )))
                })
            })
            .collect::<Result<_, _>>()?;
        let (Some(&a), Some(&z)) = (ks.first(), ks.last()) else {
            return Ok(Vec::new());
        };
        if ks != (a..z + 1).collect::<Vec<_>>() {
            return Err(FitsError::Task(PipelineError::Plan(format!(
                "{}: its blocks are not consecutive; fix: plan again",
                task.id
            ))));
        }
        let in_plan = |numbers: Vec<i64>| -> Vec<i64> {
            oplan
                .orbits
                .iter()
                .map(|o| o.number)
                .filter(|n| numbers.contains(n))
                .collect()
        };
        // The decision takes the key lines of the blocks up to two away, so the
        // parents of the orbits they are fitted on.
        let near = in_plan(layout.fitted_orbits(a.saturating_sub(2)..z + 3));
        let parents = table_parents(out, sc, inst, prior_ref, near).map_err(FitsError::Task)?;
        let planned = tables::plan_blocks(job, &layout, &parents, true, a..z + 1)
            .map_err(FitsError::Table)?;
        let fit_ks: Vec<usize> = (a..=z)
            .filter(|&k| planned[k - a].stored.is_none())
            .collect();
        let mut fits = Vec::new();
        if !fit_ks.is_empty() {
            let mut need = Vec::new();
            for &k in &fit_ks {
                need.extend(layout.fitted_orbits(k..k + 1));
            }
            let offs = read_offsets(out, sc, inst, &in_plan(need)).map_err(FitsError::Task)?;
            fits = tables::fit_alone(job, &oplan, &offs, prior, &layout, &fit_ks)
                .map_err(FitsError::Table)?;
        }
        let mut fits = fits.into_iter();
        Ok(planned
            .into_iter()
            .zip(a..=z)
            .map(|(b, k)| {
                let outcome = match b.stored {
                    Some((t, e)) => FitOutcome::Reused {
                        path: t.path,
                        fit_edges: fit_file::Edges::of(&e),
                    },
                    None => match fits.next() {
                        Some((f, runs)) => {
                            FitOutcome::Fitted(Box::new(fit_file::Fit::of(&f, &runs)))
                        }
                        None => FitOutcome::Failed {
                            error: format!("block {k} was not fitted"),
                        },
                    },
                };
                file(
                    blocks[k - a],
                    b.key,
                    layout.own_parents(&parents, k),
                    outcome,
                )
            })
            .collect())
    })();
    let made = match made {
        Ok(v) => v,
        Err(FitsError::Task(e)) => return Err(e),
        Err(FitsError::Table(e)) => {
            rep.errors.push(format!(
                "{sc} {inst}: final table: {e} (L2pre is made; L2 is not)"
            ));
            let error = e.to_string();
            blocks
                .iter()
                .map(|&d| {
                    file(
                        d,
                        Vec::new(),
                        Vec::new(),
                        FitOutcome::Failed {
                            error: error.clone(),
                        },
                    )
                })
                .collect()
        }
    };
    let mut out = StageOut::default();
    for f in &made {
        let mark = plan.no_final_path(sc, inst, f.first_day);
        match &f.outcome {
            FitOutcome::Reused { .. } => rep.blocks_reused += 1,
            FitOutcome::Fitted(_) => rep.blocks_fitted += 1,
            FitOutcome::Failed { error } => {
                out.run_files.push(mark_no_final(cx, f.first_day, error)?);
            }
        }
        if !matches!(f.outcome, FitOutcome::Failed { .. }) {
            match std::fs::remove_file(&mark) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(crate::io::IoError::io(&mark, e).into())
                }
                _ => {}
            }
        }
        let path = plan.fit_path(sc, inst, f.first_day);
        f.write(&path)?;
        out.run_files.push(path);
    }
    Ok(out)
}

/// A tables task: its block of the preliminary table and, where the block is one
/// of the final table's, of the final table: as stored, or compressed from its fit
/// with the pins its fit and its neighbours' give at the shared edges (the fit
/// files), as `reprocess` stores it. Returns the tables it leaves.
pub(super) fn tables_task(
    cx: &StageCtx,
    day: NaiveDate,
    rep: &mut TaskReport,
) -> Result<StageOut, PipelineError> {
    let StageCtx {
        plan,
        ip,
        job,
        prior,
        prior_ref,
        ..
    } = *cx;
    let (sc, inst, out, cfg) = (job.sc, job.inst, job.out, job.cfg);
    let dates: Vec<NaiveDate> = ip.days.iter().map(|d| d.date).collect();
    let block = tables::table_blocks(&dates, ip.limit, cfg)?
        .into_iter()
        .find(|b| b.0 == day)
        .ok_or_else(|| {
            PipelineError::Plan(format!(
                "{sc} {inst}: the archive has no table block from {day}; fix: plan again"
            ))
        })?;
    let oplan = orbit_plan(ip);
    let offsets_of = |n: i64| -> Result<OrbitOffsets, PipelineError> {
        read_offsets(out, sc, inst, &[n])?
            .pop()
            .ok_or_else(|| PipelineError::Plan(format!("{sc} {inst} orbit {n}: no offsets")))
    };
    let (pre, new) = preliminary_block(job, &oplan, &offsets_of, prior, prior_ref, block)?;
    let mut out_files = StageOut {
        files: vec![pre.path.clone()],
        run_files: Vec::new(),
    };
    let files = &mut out_files.files;
    rep.preliminary_tables = vec![pre.path];
    rep.tables_written = usize::from(new);
    rep.pre_parents = vec![prior_ref.clone()];
    let finals = tables::table_blocks(&dates, ip.limit, cfg)?;
    let Some(k) = finals.iter().position(|b| b.0 == day) else {
        return Ok(out_files);
    };
    let read = |j: usize| {
        FitFile::read(
            &plan.fit_path(sc, inst, finals[j].0),
            &plan.run_id,
            finals[j].0,
        )
    };
    let own = read(k)?;
    let left = k.checked_sub(1).map(read).transpose()?;
    let right = (k + 1 < finals.len()).then(|| read(k + 1)).transpose()?;
    match &own.outcome {
        // Its fits task reported why.
        FitOutcome::Failed { .. } => {}
        FitOutcome::Reused { path, .. } => {
            files.push(path.clone());
            rep.final_tables = vec![path.clone()];
            rep.final_parents = own.parents.clone();
        }
        FitOutcome::Fitted(fit) => {
            let (f, runs) = fit.get(day);
            // A neighbour whose fit failed leaves no pin here: no final block, as
            // `reprocess` stores none (the neighbour's fits task reported why).
            let side = |n: &Option<FitFile>| match n {
                None => Some(None),
                Some(x) => x.fit_edges().map(Some),
            };
            let (Some(l), Some(r)) = (side(&left), side(&right)) else {
                return Ok(out_files);
            };
            let cc = &cfg.compress;
            let edges = [
                l.map_or(BlockEdge::Open, |l| {
                    tables::join((finals[k - 1].2, &l), (f.span.start, &f.edges), cc)
                }),
                r.map_or(BlockEdge::Open, |r| {
                    tables::join((f.span.end, &f.edges), (finals[k + 1].1, &r), cc)
                }),
            ];
            match tables::compress_and_store(job, prior, &own.key, &f, &runs, edges) {
                Ok(b) => {
                    rep.tables_written += usize::from(b.new);
                    files.push(b.stored.path.clone());
                    rep.final_tables = vec![b.stored.path];
                    rep.final_parents = own.parents.clone();
                }
                Err(e) => {
                    let why = format!("{sc} {inst}: final table: {e} (L2pre is made; L2 is not)");
                    out_files.run_files.push(mark_no_final(cx, day, &why)?);
                    rep.errors.push(why);
                }
            }
        }
    }
    Ok(out_files)
}
