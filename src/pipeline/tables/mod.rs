//! Stages 3–4 for one instrument: the temperature model fitted to the dynamic
//! offsets, mapped to every low-range sample, compressed into the final table, one
//! block of days at a time (docs/temperature-model.md §11).
//!
//! The files, by job: `blocks` (the blocks' days and orbits), `inputs` (what the fits
//! read from the archive), `fit` (one block's model and what its compression needs),
//! `seam` (how neighbouring blocks meet, a block's compression), `reuse` (which
//! stored blocks are taken as they are), `header` (the key and figure lines of a
//! block's header), `store` (a block stored), `models` (the models themselves, for
//! the figures). This file runs them in order ([`run_tables_with`]).

mod blocks;
mod fit;
mod header;
mod in_flight;
mod inputs;
mod models;
mod reuse;
mod seam;
mod store;

pub(crate) use blocks::{block_layout, BlockSpan};
pub use blocks::{block_of, context_orbits, table_blocks, BLOCK_EPOCH};
pub use fit::ModelFit;
pub(crate) use fit::{fit_alone, BlockFit};
pub use header::{
    eclipses_of, eclipses_of_set, in_flight_line, in_flight_of, in_flight_of_set,
    in_flight_summary_of_set, summary_of_set, EclipseReport, InFlightEntry, ParamChange,
    IN_FLIGHT_KEY, ORBIT_STATS_KEY,
};
pub(crate) use header::{key_sha256, FitEdges};
pub use inputs::partial_orbits;
pub use models::{fit_blocks, fit_model, BlockModel, BlockModels};
pub(crate) use reuse::plan_blocks;
pub(crate) use seam::{compress_block, join};
pub(crate) use store::compress_and_store;

use super::plan::OrbitPlan;
use super::{InstrumentJob, PipelineError};
use crate::io::calstore;
use crate::l1::DayFile;
use crate::products::dynoff::OrbitOffsets;
use crate::provenance::InputRef;
use crate::table::compress::Knot;
use crate::table::{CalRow, CalTable};
use crate::tempmodel::{self, Jump};
use crate::time::Tt2000;
use crate::types::FieldRange;
use chrono::NaiveDate;
use fit::fit_block;
use header::{edges_text, has_key_lines};
use inputs::{days_in, low_range_runs, SpanInputs};
use rayon::prelude::*;
use seam::BlockPart;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use store::store_block;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrbitTableStats {
    pub orbit: i64,
    pub rows: usize,
    /// Largest |table − o(t)| over the orbit's low-range samples, nT.
    pub max_deviation_nt: f64,
    pub jumps: usize,
    /// Fraction of low-range samples mapped through the eclipse branch.
    pub eclipse_fraction: f64,
}

/// Settings of the final table's blocks (docs/temperature-model.md §11).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TablesConfig {
    /// Whole UTC days per block, counted from [`BLOCK_EPOCH`] (default 2).
    pub block_days: u32,
}

impl Default for TablesConfig {
    fn default() -> Self {
        TablesConfig { block_days: 2 }
    }
}

pub struct TablesRun {
    /// The blocks as stored, in time order: each its own file and version.
    pub tables: calstore::TableSet,
    /// Blocks written now (the others had a stored version with the same rows).
    pub written: usize,
    /// Blocks taken as stored without a fit (`TablesOptions::reuse`).
    pub reused: usize,
    /// The jumps and eclipses of the models of the blocks fitted, each from the
    /// block holding it.
    pub model: AssembledModel,
    /// The low-range knots of the assembled table.
    pub knots: Vec<Knot>,
    pub per_orbit: Vec<OrbitTableStats>,
    pub max_deviation_nt: f64,
    /// Every eclipse along the ephemeris of the span, in time order.
    pub eclipses: Vec<EclipseReport>,
    /// The blocks fitted (every block without `reuse`), in time order.
    pub blocks: Vec<BlockTable>,
    /// Fits that gave a stored block's rows under other key lines, for the catalogue.
    pub memos: Vec<crate::catalogue::BlockMemo>,
    /// The models of the blocks fitted, with [`TablesOptions::keep_models`].
    pub models: BlockModels,
}

/// What the blocks' fits found, each block's part (in its days), in time order.
pub struct AssembledModel {
    pub jumps: Vec<Jump>,
    pub eclipses: Vec<tempmodel::ModelEclipse>,
}

/// One block of the final table: `days` UTC days from `first_day`, fitted on
/// `orbits`, compressed alone.
#[derive(Clone, Debug)]
pub struct BlockTable {
    pub first_day: NaiveDate,
    pub days: u32,
    /// [start, end): TT2000 of the first day's midnight and of the next block's.
    pub start: i64,
    pub end: i64,
    /// The orbits the block's model is fitted on: those overlapping its days and
    /// [`context_orbits`] more on each side. Another block's fit changes this block
    /// only through a pin at a shared edge.
    pub orbits: Vec<i64>,
    /// The block's low-range rows: the first at `start` and the last at `end` where
    /// the edge is pinned (the neighbour has a row there with the same offsets), at
    /// `start` and `end` − 1 ns where it steps, at the first and last point where it
    /// is open (the span's ends).
    pub rows: Vec<CalRow>,
    /// Figures of the parts of the orbits inside the block (rows in [start, end)).
    pub per_orbit: Vec<OrbitTableStats>,
    /// Largest |table − o(t)| at the block's points and pins, its own o(t), nT.
    pub max_deviation_nt: f64,
    /// The block model's jumps in its days.
    pub jumps: Vec<Jump>,
    /// The block model's response time constants and spin-axis coupling.
    pub tau_s: [f64; 2],
    pub coupling: [f64; 2],
    pub coupling_sigma: [f64; 2],
    /// How the block meets its neighbours: [left, right].
    pub edges: [BlockEdge; 2],
}

/// How two neighbouring blocks meet at their shared boundary.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum BlockEdge {
    /// No neighbour there (the span's end, missing days), or neither fit has a value
    /// there: the rows end at the block's last point.
    Open,
    /// Both blocks have a row at the boundary with these offsets: the mean of the two
    /// fits there (the one fit with a value where the other has none). `seam_nt`: the
    /// larger |difference| of the two fits there, nT (NaN where one has none).
    Pinned { o: [f64; 2], seam_nt: f64 },
    /// The table steps there, as at a jump: a forced break of either fit falls at the
    /// boundary, or the fits differ there by more than twice the tolerance.
    Step { seam_nt: f64 },
}

/// Options of [`run_tables_with`].
pub struct TablesOptions<'a> {
    /// Model only the samples in [a, b) (a `--from/--to` run); `None`: the whole
    /// archive, with the partial orbits at its ends.
    pub limit: Option<(i64, i64)>,
    /// (steps done, steps total): coverage, compression, check.
    pub progress: &'a (dyn Fn(u64, u64) + Sync),
    /// The dynamic offsets of the partial orbits at the span's ends, where the
    /// caller has them already (the offsets stage of `reprocess`); None: computed
    /// here from L1.
    pub extra: Option<&'a [OrbitOffsets]>,
    /// Take a stored block whose key lines match instead of fitting it again.
    pub reuse: bool,
    /// Keep the models of the blocks fitted ([`TablesRun::models`]), for figures.
    pub keep_models: bool,
}

impl Default for TablesOptions<'_> {
    /// The whole archive, no progress, offsets of the end orbits from L1, every block
    /// fitted, no models kept.
    fn default() -> Self {
        TablesOptions {
            limit: None,
            progress: &|_, _| {},
            extra: None,
            reuse: false,
            keep_models: false,
        }
    }
}

pub fn run_tables(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    parents: &[InputRef],
) -> Result<TablesRun, PipelineError> {
    run_tables_with(
        job,
        plan,
        offsets,
        prior,
        parents,
        &TablesOptions::default(),
    )
}

/// Like [`run_tables`], restricted to `opts.limit`. The table is made of blocks of
/// `tables.block_days` UTC days (docs/temperature-model.md §11), each stored as its
/// own file with its own versions: each block's model is fitted on its own orbits
/// and their context, and compressed on its own points, pinned to its neighbours'
/// at the shared edges. With `opts.reuse`, a block whose key lines ([`block_key`])
/// match a stored one, and whose neighbours' do, is taken as stored ([`plan_blocks`]);
/// only the others and their neighbours (whose pins they move) are fitted, and the
/// archive is read only for those fits (housekeeping, candidates, B_z of the offsets).
pub fn run_tables_with(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    parents: &[InputRef],
    opts: &TablesOptions,
) -> Result<TablesRun, PipelineError> {
    let (days, sc, inst, cfg) = (job.days, job.sc, job.inst, job.cfg);
    let ctx = || format!("{sc} {inst} temperature model");
    let (lim0, lim1) = opts.limit.unwrap_or((i64::MIN, i64::MAX));
    let span_days: Vec<(&NaiveDate, &DayFile)> = days_in(days, lim0, lim1, 0).collect();
    let layout = block_layout(job, plan, opts.limit, opts.extra)?;
    let (orbits, spans) = (&layout.orbits, &layout.spans);
    let n = spans.len();
    let (keys, mut found): (Vec<_>, Vec<_>) = plan_blocks(job, &layout, parents, opts.reuse, 0..n)?
        .into_iter()
        .map(|b| (b.key, b.stored))
        .unzip();
    let refit: Vec<bool> = found.iter().map(Option::is_none).collect();
    let n_fit = refit.iter().filter(|&&r| r).count();
    // Steps: the runs, a fit and a compression per block fitted.
    let total = 1 + 2 * n_fit as u64;
    let done = AtomicU64::new(0);
    let step = || (opts.progress)(done.fetch_add(1, Ordering::Relaxed) + 1, total);
    let mut fits: Vec<Option<BlockFit>> = (0..n).map(|_| None).collect();
    let mut parts: Vec<Option<BlockPart>> = (0..n).map(|_| None).collect();
    let mut edges: Vec<BlockEdge> = vec![BlockEdge::Open; n + 1];
    if n_fit > 0 {
        let mut need = vec![false; orbits.len()];
        for k in (0..n).filter(|&k| refit[k]) {
            for x in &mut need[spans[k].sel.clone()] {
                *x = true;
            }
        }
        let inputs = SpanInputs::read(
            job,
            plan,
            offsets,
            prior,
            opts.limit,
            opts.extra,
            Some(&need),
        )?;
        // Where the table must hold: the runs of low-range samples of the span, from
        // the offsets of each orbit, read from L1 only where no orbit recorded them.
        let runs = low_range_runs(&span_days, offsets, &inputs.extra, lim0, lim1)?;
        step();
        let fitted: Vec<(usize, BlockFit)> = (0..n)
            .filter(|&k| refit[k])
            .collect::<Vec<_>>()
            .par_iter()
            .map(|&k| {
                let f = fit_block(
                    job,
                    prior,
                    &inputs,
                    &spans[k],
                    &runs,
                    opts.limit,
                    opts.keep_models,
                );
                step();
                f.map(|f| (k, f))
            })
            .collect::<Result<_, _>>()?;
        for (k, f) in fitted {
            fits[k] = Some(f);
        }
        // How each pair of neighbouring blocks meets: edge k is the left edge of block k.
        let edge_of = |k: usize| -> Option<FitEdges> {
            fits[k]
                .as_ref()
                .map(|f| f.edges)
                .or_else(|| found[k].as_ref().map(|x| x.1))
        };
        for k in 1..n {
            if let (Some(l), Some(r)) = (edge_of(k - 1), edge_of(k)) {
                edges[k] = join((spans[k - 1].end, &l), (spans[k].start, &r), &cfg.compress);
            }
        }
        let done_parts: Vec<(usize, BlockPart)> = (0..n)
            .filter(|&k| refit[k])
            .collect::<Vec<_>>()
            .par_iter()
            .map(|&k| {
                let f = fits[k].as_ref().ok_or_else(|| {
                    PipelineError::Plan(format!("{}: block {k} not fitted", ctx()))
                })?;
                let p = compress_block(f, [edges[k], edges[k + 1]], &runs, prior, cfg, &ctx);
                step();
                p.map(|p| (k, p))
            })
            .collect::<Result<_, _>>()?;
        for (k, p) in done_parts {
            parts[k] = Some(p);
        }
    }
    // Each fitted block stored (its version moves only if its rows did), each other
    // taken as stored.
    let mut tables = Vec::with_capacity(n);
    let mut written = 0;
    let mut blocks = Vec::new();
    let mut memos = Vec::new();
    let mut kept = Vec::new();
    let mut model = AssembledModel {
        jumps: Vec::new(),
        eclipses: Vec::new(),
    };
    for k in 0..n {
        let (Some(mut f), Some(p)) = (fits[k].take(), parts[k].take()) else {
            let (t, _) = found[k].take().ok_or_else(|| {
                PipelineError::Plan(format!("{}: block {k} neither fitted nor stored", ctx()))
            })?;
            tables.push(t);
            continue;
        };
        let b = store_block(job, prior, &keys[k], &f, p, [edges[k], edges[k + 1]])?;
        written += usize::from(b.new);
        // Same rows under other key lines: the block is kept, and the fit remembered.
        if !b.new && !has_key_lines(&b.stored.table, &keys[k]) {
            memos.push(crate::catalogue::BlockMemo {
                path: b.stored.path.clone(),
                key_sha256: key_sha256(&keys[k]),
                fit_edges: f.edges.text(),
                edges: edges_text(&[edges[k], edges[k + 1]]),
            });
        }
        tables.push(b.stored);
        if let Some(fit) = f.fit.take() {
            kept.push(BlockModel {
                first_day: f.span.first_day,
                start: f.span.start,
                end: f.span.end,
                fit,
            });
        }
        model.jumps.extend(b.table.jumps.iter().cloned());
        model.eclipses.extend(b.eclipses);
        blocks.push(b.table);
    }
    let set = calstore::TableSet { tables };
    let knots: Vec<Knot> = set
        .assembled()
        .rows_of(FieldRange::Low)
        .map(|r| Knot {
            t: r.valid_from.0,
            o: [r.params.o[0], r.params.o[1]],
        })
        .collect();
    if let Some(w) = knots.windows(2).find(|w| w[1].t <= w[0].t) {
        return Err(PipelineError::Plan(format!(
            "{}: block rows out of order at {}",
            ctx(),
            Tt2000(w[1].t)
        )));
    }
    let (_, per_orbit) = summary_of_set(&set);
    let max_dev = set
        .tables
        .iter()
        .filter_map(|t| {
            t.table
                .header_value("max_deviation_nt")?
                .parse::<f64>()
                .ok()
        })
        .fold(0.0, f64::max);
    Ok(TablesRun {
        eclipses: eclipses_of_set(&set),
        tables: set,
        written,
        reused: n - n_fit,
        model,
        knots,
        per_orbit,
        max_deviation_nt: max_dev,
        blocks,
        memos,
        models: BlockModels(kept),
    })
}
