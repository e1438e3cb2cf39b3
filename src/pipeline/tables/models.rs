//! The temperature models themselves, for figures and checks: one per block, or one
//! of the whole archive (`fgmcal plot`).

use super::blocks::{block_spans, table_blocks};
use super::fit::{fit_on, ModelFit};
use super::inputs::{low_epochs, SpanInputs};
use super::TablesOptions;
use crate::pipeline::plan::OrbitPlan;
use crate::pipeline::{InstrumentJob, PipelineError};
use crate::products::dynoff::OrbitOffsets;
use crate::table::CalTable;
use crate::tempmodel;
use chrono::NaiveDate;
use rayon::prelude::*;

/// The temperature models of the blocks [`run_tables_with`] makes, each with its own
/// days: for figures and checks, which need o(t) itself (the tables stage keeps
/// none; fitting is deterministic, so these are its models). All are held at once.
pub fn fit_blocks(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    opts: &TablesOptions,
) -> Result<BlockModels, PipelineError> {
    let inputs = SpanInputs::read(job, plan, offsets, prior, opts.limit, opts.extra, None)?;
    let index = table_blocks(job.days.keys(), opts.limit, job.cfg)?;
    let spans = block_spans(&index, &inputs.orbits, job.cfg);
    let blocks = spans
        .par_iter()
        .map(|s| {
            Ok(BlockModel {
                first_day: s.first_day,
                start: s.start,
                end: s.end,
                fit: fit_on(job, prior, &inputs, s.sel.clone(), opts.limit)?,
            })
        })
        .collect::<Result<Vec<_>, PipelineError>>()?;
    Ok(BlockModels(blocks))
}

/// One block's model ([`fit_blocks`]); it holds o(t) in [start, end).
pub struct BlockModel {
    pub first_day: NaiveDate,
    pub start: i64,
    pub end: i64,
    pub fit: ModelFit,
}

/// The block models in time order, evaluated each in its own days (before the
/// first block: the first; in a gap: the block before).
pub struct BlockModels(pub Vec<BlockModel>);

impl BlockModels {
    fn owner(&self, t: i64) -> usize {
        self.0.partition_point(|b| b.start <= t).saturating_sub(1)
    }

    /// The block in force at `t`.
    pub fn block_at(&self, t: i64) -> Option<&BlockModel> {
        self.0.get(self.owner(t))
    }

    /// The model in force at `t`.
    pub fn at(&self, t: i64) -> Option<&tempmodel::TempModel> {
        self.block_at(t).map(|b| &b.fit.model)
    }

    fn eval_with(
        &self,
        t: &[i64],
        f: impl Fn(&tempmodel::TempModel, &[i64]) -> [Vec<f64>; 2],
    ) -> [Vec<f64>; 2] {
        let mut out = [vec![f64::NAN; t.len()], vec![f64::NAN; t.len()]];
        for (k, b) in self.0.iter().enumerate() {
            let idx: Vec<usize> = (0..t.len()).filter(|&i| self.owner(t[i]) == k).collect();
            let ts: Vec<i64> = idx.iter().map(|&i| t[i]).collect();
            let [a, c] = f(&b.fit.model, &ts);
            for (j, &i) in idx.iter().enumerate() {
                out[0][i] = a[j];
                out[1][i] = c[j];
            }
        }
        out
    }

    /// o(t) on its nodes ([`tempmodel::TempModel::eval`]), each time by its block.
    pub fn eval(&self, t: &[i64]) -> [Vec<f64>; 2] {
        self.eval_with(t, |m, x| m.eval(x))
    }

    /// o(t) composed exactly ([`tempmodel::TempModel::eval_exact`]).
    pub fn eval_exact(&self, t: &[i64]) -> [Vec<f64>; 2] {
        self.eval_with(t, |m, x| m.eval_exact(x))
    }

    /// Each model with the span it is in force in, [lo, hi) (the first from the
    /// start of time, the last to its end).
    pub fn in_force(&self) -> Vec<(i64, i64, &tempmodel::TempModel)> {
        let n = self.0.len();
        (0..n)
            .map(|k| {
                let lo = if k == 0 { i64::MIN } else { self.0[k].start };
                let hi = if k + 1 == n {
                    i64::MAX
                } else {
                    self.0[k + 1].start
                };
                (lo, hi, &self.0[k].fit.model)
            })
            .collect()
    }

    /// The spans where the lag is curved, each block's inside its days, sorted.
    pub fn curved_spans(&self) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        for (lo, hi, m) in self.in_force() {
            v.extend(
                m.curved_spans()
                    .into_iter()
                    .filter(|s| s.1 >= lo && s.0 < hi)
                    .map(|s| (s.0.max(lo), s.1.min(hi))),
            );
        }
        v
    }

    /// The models' breaks ([`tempmodel::TempModel::breaks`]), each block's in its days.
    pub fn breaks(&self) -> Vec<i64> {
        let mut v = Vec::new();
        for (lo, hi, m) in self.in_force() {
            v.extend(m.breaks().into_iter().filter(|&t| t >= lo && t < hi));
        }
        v
    }
}

/// Fit one temperature model of the whole archive, with its low-range sample times,
/// for the figures (the final table fits blocks instead: [`fit_blocks`]).
pub fn fit_model(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
) -> Result<ModelFit, PipelineError> {
    let mut f = fit_model_in(job, plan, offsets, prior, None, None)?;
    for d in job.days.values() {
        f.epoch.extend(low_epochs(d, i64::MIN, i64::MAX)?);
    }
    f.epoch.sort_unstable();
    f.epoch.dedup();
    Ok(f)
}

/// The model fit on the samples in `limit` (None: the whole archive and its partial
/// end orbits): one fit over every orbit.
fn fit_model_in(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    limit: Option<(i64, i64)>,
    given_extra: Option<&[OrbitOffsets]>,
) -> Result<ModelFit, PipelineError> {
    let inputs = SpanInputs::read(job, plan, offsets, prior, limit, given_extra, None)?;
    fit_on(job, prior, &inputs, 0..inputs.orbits.len(), limit)
}
