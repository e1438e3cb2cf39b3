//! One block's temperature model, fitted on its orbits and their context, and what
//! its compression needs from it.

use super::blocks::{block_of, BlockLayout, BlockSpan};
use super::header::FitEdges;
use super::inputs::{day_bounds, days_in, low_range_runs, SpanInputs};
use crate::l1::DayFile;
use crate::orbit::Orbit;
use crate::pipeline::plan::OrbitPlan;
use crate::pipeline::{InstrumentJob, PipelineError};
use crate::products::dynoff::OrbitOffsets;
use crate::table::coverage::SampleRun;
use crate::table::CalTable;
use crate::tempmodel::{self, Jump, OffsetSample};
use crate::time::Tt2000;
use chrono::NaiveDate;
use rayon::prelude::*;

/// The fits of blocks `ks` of `layout`, each alone, as a fits task of the cluster
/// makes them: the archive read once for their orbits, as [`run_tables_with`] reads
/// it for the blocks it fits, and each block's runs of low-range samples from its own
/// days and the orbits overlapping them (a run lies inside the orbit that recorded
/// it, or inside its day where read from L1, so these are the span's runs that
/// reach the block). Each fit with those runs, all its compression counts.
pub(crate) fn fit_alone(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    layout: &BlockLayout,
    ks: &[usize],
) -> Result<Vec<(BlockFit, Vec<SampleRun>)>, PipelineError> {
    let cfg = job.cfg;
    let limit = layout.limit;
    let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
    let spans: Vec<&BlockSpan> = ks
        .iter()
        .map(|&k| {
            layout.spans.get(k).ok_or_else(|| {
                PipelineError::Plan(format!(
                    "{} {}: no table block {k} of {}",
                    job.sc,
                    job.inst,
                    layout.len()
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let mut need = vec![false; layout.orbits.len()];
    for s in &spans {
        for x in &mut need[s.sel.clone()] {
            *x = true;
        }
    }
    let inputs = SpanInputs::read(job, plan, offsets, prior, limit, None, Some(&need))?;
    spans
        .par_iter()
        .map(|s| {
            let own_days: Vec<(&NaiveDate, &DayFile)> = days_in(job.days, lim0, lim1, 0)
                .filter(|(d, _)| block_of(**d, cfg).is_ok_and(|b| b.0 == s.first_day))
                .collect();
            let runs: Vec<SampleRun> =
                low_range_runs(&own_days, offsets, &inputs.extra, lim0, lim1)?
                    .into_iter()
                    .filter(|r| r.last >= s.start && r.first < s.end)
                    .collect();
            let f = fit_block(job, prior, &inputs, s, &runs, limit, false)?;
            Ok((f, runs))
        })
        .collect()
}

/// What a block's fit leaves for its compression (the model itself is dropped).
pub(crate) struct BlockFit {
    pub(crate) span: BlockSpan,
    pub(crate) orbit_numbers: Vec<i64>,
    /// The orbits overlapping the block's days.
    pub(crate) own_orbits: Vec<Orbit>,
    /// The points inside the block and o(t) there, and its σ.
    pub(crate) pt: Vec<i64>,
    pub(crate) o: [Vec<f64>; 2],
    pub(crate) sigma: [Vec<f64>; 2],
    /// Forced breaks inside the block.
    pub(crate) breaks: Vec<i64>,
    /// o(t) at the edges, and the forced breaks there.
    pub(crate) edges: FitEdges,
    pub(crate) jumps: Vec<Jump>,
    /// Where σ steps: the time spans of jumps the data leave open (at least
    /// `sigma.jump_span_min_s`) and the unverified orbits.
    pub(crate) sigma_spans: Vec<(i64, i64)>,
    pub(crate) eclipses: Vec<tempmodel::ModelEclipse>,
    pub(crate) tau_s: [f64; 2],
    pub(crate) coupling: [f64; 2],
    pub(crate) coupling_sigma: [f64; 2],
    /// The model itself, where [`TablesOptions::keep_models`] asks for it.
    pub(crate) fit: Option<ModelFit>,
    /// The in-flight parameters of the orbits reaching the block and of the one
    /// before it (docs/spin-harmonics.md §6).
    pub(crate) in_flight: Vec<crate::pipeline::spincal_orbit::OrbitSpan>,
    /// The smoothed T_S at `pt`, °C (the in-flight values follow it).
    pub(crate) temp: Vec<f64>,
    /// (interval centre, RMS despun spin-plane field nT) of the intervals with
    /// harmonics reaching the block, sorted: a row's in-flight tolerance.
    pub(crate) bperp: Vec<(i64, f64)>,
}

/// The forced breaks of a model: every jump; a branch switch only where o(t) really
/// steps there (the onset and recovery terms make it nearly continuous; a step the
/// tolerance can absorb costs fewer rows than a break's two).
fn forced_breaks(model: &tempmodel::TempModel, tol: f64) -> Vec<i64> {
    let jt: Vec<i64> = model.jumps.iter().map(|j| j.t).collect();
    model
        .breaks()
        .into_iter()
        .filter(|&tb| {
            if jt.contains(&tb) {
                return true;
            }
            let [a, b] = model.eval(&[tb - 1, tb]);
            let step = (a[1] - a[0]).abs().max((b[1] - b[0]).abs());
            step.is_nan() || step > 0.5 * tol
        })
        .collect()
}

/// The points of [a, b): every node of o(t) inside a run and the run's ends. o(t) is
/// linear between consecutive nodes, and the table between consecutive points, so the
/// bound at the points holds at every time of every run (tempmodel::grid). A run that
/// crosses a block edge is closed there by the edge's pin or point ([`compress_block`]).
fn block_points(model: &tempmodel::TempModel, runs: &[SampleRun], a: i64, b: i64) -> Vec<i64> {
    let mut pt = Vec::new();
    let k0 = runs.partition_point(|r| r.last < a);
    for r in runs[k0..].iter().take_while(|r| r.first < b) {
        if r.first >= a {
            pt.push(r.first);
        }
        let k = model.grid.range(r.first.max(a), r.last.min(b - 1));
        pt.extend(
            model.grid.t[k]
                .iter()
                .filter(|&&t| t > r.first && t < r.last),
        );
        if r.last > r.first && r.last < b {
            pt.push(r.last);
        }
    }
    pt
}

/// Fits one block and evaluates what its compression needs.
pub(super) fn fit_block(
    job: &InstrumentJob,
    prior: &CalTable,
    inputs: &SpanInputs,
    span: &BlockSpan,
    runs: &[SampleRun],
    limit: Option<(i64, i64)>,
    keep: bool,
) -> Result<BlockFit, PipelineError> {
    let cfg = job.cfg;
    let fit = fit_on(job, prior, inputs, span.sel.clone(), limit)?;
    let model = &fit.model;
    let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
    let (a, b) = (span.start.max(lim0), span.end.min(lim1));
    let all_breaks = forced_breaks(model, cfg.compress.tolerance_nt);
    let pt = block_points(model, runs, a, b);
    let [o1, o2] = model.eval(&pt);
    let sigma = model.eval_sigma(&pt);
    let [e1, e2] = model.eval(&[span.start, span.end - 1, span.end]);
    let temp = model.smoothed.eval(&pt).0;
    let reach = 2 * 3600 * 1_000_000_000;
    let (b0, b1) = (
        inputs.bperp.partition_point(|x| x.0 < span.start - reach),
        inputs.bperp.partition_point(|x| x.0 < span.end + reach),
    );
    Ok(BlockFit {
        temp,
        bperp: inputs.bperp[b0..b1].to_vec(),
        orbit_numbers: fit.orbits.iter().map(|o| o.number).collect(),
        own_orbits: fit
            .orbits
            .iter()
            .filter(|o| o.start_tt2000_ns < span.end && o.end_tt2000_ns > span.start)
            .copied()
            .collect(),
        pt,
        o: [o1, o2],
        sigma,
        breaks: all_breaks
            .iter()
            .copied()
            .filter(|&t| t >= span.start && t < span.end)
            .collect(),
        edges: FitEdges {
            break_at: [
                all_breaks.contains(&span.start),
                all_breaks.contains(&span.end),
            ],
            at_start: [e1[0], e2[0]],
            before_end: [e1[1], e2[1]],
            at_end: [e1[2], e2[2]],
        },
        jumps: model.jumps.clone(),
        sigma_spans: {
            let min_span = (cfg.tempmodel.sigma.jump_span_min_s * 1e9) as i64;
            model
                .jumps
                .iter()
                .filter(|j| j.t_hi - j.t_lo >= min_span)
                .map(|j| (j.t_lo, j.t_hi))
                .chain(model.unverified.iter().copied())
                .collect()
        },
        eclipses: model.eclipses.clone(),
        tau_s: model.tau_s,
        coupling: model.coupling,
        coupling_sigma: model.coupling_sigma,
        span: span.clone(),
        fit: keep.then_some(fit),
        in_flight: {
            let first = inputs
                .in_flight
                .iter()
                .rposition(|o| o.start <= span.start)
                .unwrap_or(0);
            inputs.in_flight[first.min(inputs.in_flight.len())..]
                .iter()
                .filter(|o| o.start < span.end)
                .cloned()
                .collect()
        },
    })
}

/// A temperature model as the tables stage fits it, with what went into it: one block's
/// ([`fit_blocks`]), or one fit of the whole span ([`fit_model`], which `fgmcal plot`
/// draws).
pub struct ModelFit {
    pub model: tempmodel::TempModel,
    /// The eclipses along the ephemeris (every one, also those the model ignores).
    pub eclipses: Vec<crate::shadow::Eclipse>,
    /// Low-range sample times of the whole archive, sorted: filled by [`fit_model`]
    /// only (the tables stage streams them a day at a time instead).
    pub epoch: Vec<i64>,
    /// The plan's orbits and the partial end orbits.
    pub orbits: Vec<Orbit>,
    /// Dynamic offsets of the partial orbits at the archive ends (not on disk).
    pub extra: Vec<OrbitOffsets>,
    /// Housekeeping T_S of the span, one sample per time.
    pub hk_t: Vec<i64>,
    pub hk_v: Vec<f32>,
}

/// The model fitted on the orbits `sel` of `inputs` (all of them: the whole span; a
/// block's: its own and the context), with what went into it: housekeeping of the
/// days they reach and a day around, the eclipses of those days; in-orbit jumps
/// placed to a spin, then refitted.
pub(super) fn fit_on(
    job: &InstrumentJob,
    prior: &CalTable,
    inputs: &SpanInputs,
    sel: std::ops::Range<usize>,
    limit: Option<(i64, i64)>,
) -> Result<ModelFit, PipelineError> {
    let (days, sc, inst, cfg) = (job.days, job.sc, job.inst, job.cfg);
    let ctx = || format!("{sc} {inst} temperature model");
    let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
    const DAY_NS: i64 = 86_400_000_000_000;
    let orbits: Vec<Orbit> = inputs.orbits[sel.clone()].to_vec();
    let numbers: Vec<i64> = orbits.iter().map(|o| o.number).collect();
    let candidates: Vec<i64> = inputs.candidates[sel].iter().flatten().copied().collect();
    let samples: Vec<OffsetSample> = inputs
        .samples
        .iter()
        .filter(|(n, _)| numbers.contains(n))
        .flat_map(|(_, s)| s.iter().cloned())
        .collect();
    let extra: Vec<OrbitOffsets> = inputs
        .extra
        .iter()
        .filter(|x| numbers.contains(&x.orbit))
        .cloned()
        .collect();
    let (t_first, t_last) = (
        orbits.first().map_or(i64::MAX, |o| o.start_tt2000_ns),
        orbits.last().map_or(i64::MIN, |o| o.end_tt2000_ns),
    );
    // Housekeeping of the days the orbits reach (and a day around them for the
    // smoothing windows), one sample per time.
    let date = |t: i64| Tt2000(t).utc_date().ok();
    let d0 = date(t_first.max(lim0).saturating_sub(DAY_NS));
    let d1 = date(t_last.min(lim1).saturating_add(DAY_NS));
    let (mut hk_t, mut hk_v) = (Vec::new(), Vec::new());
    for (d, (t, v)) in &inputs.hk {
        if d0.is_none_or(|x| *d >= x) && d1.is_none_or(|x| *d <= x) {
            hk_t.extend_from_slice(t);
            hk_v.extend_from_slice(v);
        }
    }
    let mut idx: Vec<usize> = (0..hk_t.len()).collect();
    idx.sort_by_key(|&i| hk_t[i]);
    idx.dedup_by_key(|i| hk_t[*i]);
    let hk_t: Vec<i64> = idx.iter().map(|&i| hk_t[i]).collect();
    let hk_v: Vec<f32> = idx.iter().map(|&i| hk_v[i]).collect();
    drop(idx);
    // The eclipses of the days the orbits reach and a day around (as
    // `edges::eclipses_in` reads them).
    let e0 = date(t_first.saturating_sub(DAY_NS)).map(day_bounds);
    let e1 = date(t_last.saturating_add(DAY_NS)).map(day_bounds);
    let eclipses: Vec<crate::shadow::Eclipse> = inputs
        .eclipses
        .iter()
        .filter(|e| e0.is_none_or(|x| e.end >= x.0) && e1.is_none_or(|x| e.start < x.1))
        .cloned()
        .collect();
    let smooth_cache = tempmodel::thermal::SmoothCache::default();
    let mut fit_inputs = tempmodel::FitInputs {
        candidates: &candidates,
        eclipses: Some(&eclipses),
        placed_jumps: &[],
        tau_s: None,
        smooth_cache: Some(&smooth_cache),
        placed_spans: &[],
        single_pass: false,
    };
    let fit = |fi: &tempmodel::FitInputs| {
        tempmodel::fit_auto(&samples, &hk_t, &hk_v, &orbits, fi, &cfg.tempmodel).map_err(|e| {
            PipelineError::TempModel {
                context: ctx(),
                source: e,
            }
        })
    };
    let mut model = fit(&fit_inputs)?;
    let placed = crate::pipeline::edges::place_jumps(days, prior, &model, &orbits, cfg)?;
    let placed_t: Vec<i64> = placed.iter().map(|p| p.t).collect();
    let placed_spans: Vec<(i64, i64)> = placed.iter().map(|p| p.span).collect();
    if !placed.is_empty() {
        fit_inputs.placed_jumps = &placed_t;
        fit_inputs.placed_spans = &placed_spans;
        fit_inputs.tau_s = Some(model.tau_s);
        model = fit(&fit_inputs)?;
    }
    Ok(ModelFit {
        model,
        eclipses,
        epoch: Vec::new(),
        orbits,
        extra,
        hk_t,
        hk_v,
    })
}
