//! The blocks of the final table: whole UTC days counted from [`BLOCK_EPOCH`], each
//! with the orbits its model is fitted on.

use super::inputs::{day_bounds, span_orbits};
use crate::orbit::Orbit;
use crate::pipeline::plan::OrbitPlan;
use crate::pipeline::{Config, InstrumentJob, PipelineError};
use crate::products::dynoff::OrbitOffsets;
use crate::provenance::InputRef;
use crate::tempmodel;
use crate::time::Tt2000;
use chrono::NaiveDate;
use std::path::Path;

/// A block's own parents among the table's: the prior, then the products of the
/// orbits it is fitted on (those that have one).
pub(super) fn own_parents<'a>(
    parents: &'a [InputRef],
    span: &BlockSpan,
    orbits: &'a [Orbit],
) -> impl Iterator<Item = &'a InputRef> {
    parents.iter().take(1).chain(
        orbits[span.sel.clone()]
            .iter()
            .filter_map(|o| parent_of(parents, o.number)),
    )
}

/// The parent (dynamic-offsets product) of `orbit` among a table's parents.
pub(super) fn parent_of(parents: &[InputRef], orbit: i64) -> Option<&InputRef> {
    let stem = format!("_offsets_orbit{orbit:05}_v");
    parents.iter().find(|p| {
        Path::new(&p.path)
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.contains(&stem))
    })
}

/// The blocks of a span and the orbits they are cut from ([`block_layout`]).
pub(crate) struct BlockLayout {
    /// The plan's orbits and the partial end orbits, in time order.
    pub(super) orbits: Vec<Orbit>,
    pub(super) spans: Vec<BlockSpan>,
    pub(super) limit: Option<(i64, i64)>,
}

impl BlockLayout {
    pub(crate) fn len(&self) -> usize {
        self.spans.len()
    }

    /// The index of the block from `first_day`.
    pub(crate) fn index_of(&self, first_day: NaiveDate) -> Option<usize> {
        self.spans.iter().position(|s| s.first_day == first_day)
    }

    /// The numbers of the orbits the blocks `r` are fitted on, in time order.
    pub(crate) fn fitted_orbits(&self, r: std::ops::Range<usize>) -> Vec<i64> {
        let r = r.start.min(self.len())..r.end.min(self.len());
        let mut sel = 0..0;
        for s in &self.spans[r] {
            sel = if sel.is_empty() {
                s.sel.clone()
            } else {
                sel.start.min(s.sel.start)..sel.end.max(s.sel.end)
            };
        }
        self.orbits[sel].iter().map(|o| o.number).collect()
    }

    /// The parents of block `k` among the table's: the prior and the products of
    /// the orbits it is fitted on.
    pub(crate) fn own_parents(&self, parents: &[InputRef], k: usize) -> Vec<InputRef> {
        self.spans.get(k).map_or(Vec::new(), |s| {
            own_parents(parents, s, &self.orbits).cloned().collect()
        })
    }
}

/// The blocks holding the days of the span (`limit`; None: the whole archive) and
/// the orbits they are cut from: the plan's and the partial ones at the span's ends
/// (`extra`'s, where the caller has their offsets, else found from L1).
pub(crate) fn block_layout(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    limit: Option<(i64, i64)>,
    extra: Option<&[OrbitOffsets]>,
) -> Result<BlockLayout, PipelineError> {
    let (sc, inst, cfg) = (job.sc, job.inst, job.cfg);
    let orbits = span_orbits(job, plan, limit, extra)?;
    let spans = block_spans(&table_blocks(job.days.keys(), limit, cfg)?, &orbits, cfg);
    if spans.is_empty() {
        return Err(PipelineError::TempModel {
            context: format!("{sc} {inst} temperature model"),
            source: tempmodel::TempModelError::NoOrbits,
        });
    }
    Ok(BlockLayout {
        orbits,
        spans,
        limit,
    })
}

/// Day 0 of the blocks: fixed, so that no boundary moves when the archive grows.
pub const BLOCK_EPOCH: NaiveDate = match NaiveDate::from_ymd_opt(2015, 1, 1) {
    Some(d) => d,
    None => NaiveDate::MIN,
};

/// The block holding day `d`: its first day and [start, end) in TT2000.
pub fn block_of(d: NaiveDate, cfg: &Config) -> Result<(NaiveDate, i64, i64), PipelineError> {
    let b = cfg.tables.block_days;
    if b == 0 {
        return Err(PipelineError::Plan(
            "tables.block_days must be at least 1".into(),
        ));
    }
    let k = (d - BLOCK_EPOCH).num_days().div_euclid(i64::from(b));
    let bad = || PipelineError::Plan(format!("block {k} of the tables: no date"));
    let first_day = BLOCK_EPOCH
        .checked_add_signed(chrono::TimeDelta::days(k * i64::from(b)))
        .ok_or_else(bad)?;
    let next = first_day
        .checked_add_days(chrono::Days::new(u64::from(b)))
        .ok_or_else(bad)?;
    Ok((first_day, day_bounds(first_day).0, day_bounds(next).0))
}

/// Whole orbits fitted on each side of a block's own: half the fit window, so the
/// windows centred on the block's orbits are whole.
pub fn context_orbits(cfg: &Config) -> usize {
    cfg.tempmodel.block_orbits / 2
}

/// One block: `days` UTC days from `first_day`, [start, end) in TT2000, and the
/// indices (into the span's orbits) of the orbits its model is fitted on.
#[derive(Clone, Debug)]
pub(crate) struct BlockSpan {
    pub(crate) first_day: NaiveDate,
    pub(crate) days: u32,
    pub(crate) start: i64,
    pub(crate) end: i64,
    pub(crate) sel: std::ops::Range<usize>,
}

/// The blocks holding the days `dates` (sorted) inside `limit` (None: all), in time
/// order: first day, [start, end) in TT2000. The final table's blocks are those of
/// the span's days, the preliminary table's those of every day.
pub fn table_blocks<'a>(
    dates: impl IntoIterator<Item = &'a NaiveDate>,
    limit: Option<(i64, i64)>,
    cfg: &Config,
) -> Result<Vec<(NaiveDate, i64, i64)>, PipelineError> {
    let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
    // The days whose files can hold samples in the limit, as `days_in` takes them.
    let d0 = Tt2000(lim0).utc_date().ok();
    let d1 = Tt2000(lim1).utc_date().ok();
    let mut v: Vec<(NaiveDate, i64, i64)> = Vec::new();
    for d in dates {
        if d0.is_some_and(|x| *d < x) || d1.is_some_and(|x| *d > x) {
            continue;
        }
        let b = block_of(*d, cfg)?;
        if v.last() != Some(&b) {
            v.push(b);
        }
    }
    Ok(v)
}

/// The blocks `index` ([`table_blocks`]), each with the orbits overlapping its days
/// (the nearest one if none does) and `context_orbits` more on each side.
pub(super) fn block_spans(
    index: &[(NaiveDate, i64, i64)],
    orbits: &[Orbit],
    cfg: &Config,
) -> Vec<BlockSpan> {
    let b = cfg.tables.block_days;
    let ctx = context_orbits(cfg);
    let mut out = Vec::with_capacity(index.len());
    for &(first_day, start, end) in index {
        let over: Vec<usize> = (0..orbits.len())
            .filter(|&i| orbits[i].start_tt2000_ns < end && orbits[i].end_tt2000_ns > start)
            .collect();
        let (k0, k1) = match (over.first(), over.last()) {
            (Some(&a), Some(&z)) => (a, z),
            _ => {
                let n = orbits
                    .partition_point(|o| o.end_tt2000_ns <= start)
                    .min(orbits.len().saturating_sub(1));
                (n, n)
            }
        };
        let sel = if orbits.is_empty() {
            0..0
        } else {
            k0.saturating_sub(ctx)..(k1 + ctx + 1).min(orbits.len())
        };
        out.push(BlockSpan {
            first_day,
            days: b,
            start,
            end,
            sel,
        });
    }
    out
}
