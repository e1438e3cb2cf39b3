//! Stages 3–4 for one instrument: the temperature model fitted to the dynamic
//! offsets, mapped to every low-range sample, compressed into the final table, one
//! block of days at a time (docs/temperature-model.md §11).

use super::offsets_orbit::orbit_offsets;
use super::plan::OrbitPlan;
use super::{Config, InstrumentJob, PipelineError};
use crate::io::calstore::{self, StoredTable};
use crate::l1::{read_epoch_range, read_hk, read_sun, AuxFilter, DayFile};
use crate::orbit::Orbit;
use crate::products::dynoff::OrbitOffsets;
use crate::provenance::InputRef;
use crate::table::compress::{self, Knot, Pin};
use crate::table::coverage::{sample_runs, SampleRun};
use crate::table::{CalRow, CalTable};
use crate::tempmodel::{self, Jump, OffsetSample};
use crate::time::Tt2000;
use crate::types::FieldRange;
use chrono::NaiveDate;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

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

/// One eclipse as the tables stage reports it (the table's `eclipses` header line,
/// `reprocess --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EclipseReport {
    /// First loss of sunlight and full sunlight again (penumbra entry and exit), UTC.
    pub start: String,
    pub end: String,
    pub start_tt2000: i64,
    pub end_tt2000: i64,
    /// From first to last loss of light, in the umbra, in the penumbra (both sides), s.
    pub duration_s: f64,
    pub umbra_s: f64,
    pub penumbra_s: f64,
    /// Least illuminated fraction (0 with an umbra).
    pub min_illumination: f64,
    /// An ephemeris gap or end cuts it.
    pub truncated: bool,
    /// A dT_S/dt stretch overlaps it, so it drives the model's eclipse response.
    pub thermal: bool,
    /// The dT_S/dt stretch's start − the half-light entry and its end − the
    /// half-light exit, s (None without a stretch).
    pub stretch_entry_s: Option<f64>,
    pub stretch_exit_s: Option<f64>,
}

impl EclipseReport {
    pub fn of(e: &tempmodel::ModelEclipse) -> Self {
        let s = &e.shadow;
        let sec = |d: i64| d as f64 * 1e-9;
        EclipseReport {
            start: Tt2000(s.start).to_string(),
            end: Tt2000(s.end).to_string(),
            start_tt2000: s.start,
            end_tt2000: s.end,
            duration_s: s.duration_s(),
            umbra_s: s.umbra_s(),
            penumbra_s: s.penumbra_s(),
            min_illumination: s.min_illumination,
            truncated: s.truncated,
            thermal: e.thermal,
            stretch_entry_s: e.stretch.map(|st| sec(st.0 - s.half_light_entry())),
            stretch_exit_s: e.stretch.map(|st| sec(st.1 - s.half_light_exit())),
        }
    }
}

/// Header key of the eclipse list (JSON of [`EclipseReport`]s).
const ECLIPSES_KEY: &str = "eclipses";

fn jumps_text(j: &[Jump]) -> String {
    let v: Vec<String> = j
        .iter()
        .map(|x| {
            format!(
                "{} orbit {}->{} dO1 {:+.4}±{:.4} dO2 {:+.4}±{:.4} nT",
                Tt2000(x.t),
                x.orbit_before,
                x.orbit_after,
                x.d[0],
                x.sigma[0],
                x.d[1],
                x.sigma[1]
            )
        })
        .collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join("; ")
    }
}

/// Header keys whose values decide a final block: its inputs (the prior and the
/// dynamic offsets products of the orbits it is fitted on, whose own records carry
/// the L1 hashes), the parameters, the software, and the span modelled. A stored
/// block with equal values is what fitting again would give ([`run_tables_with`]
/// takes it with `reuse`).
fn block_key(
    parents: &[InputRef],
    span: &BlockSpan,
    orbits: &[Orbit],
    limit: Option<(i64, i64)>,
    cfg: &Config,
) -> Vec<(String, String)> {
    let sel = &orbits[span.sel.clone()];
    let parents_text: Vec<String> = own_parents(parents, span, orbits)
        .map(|p| format!("{} sha256:{}", p.path, p.sha256))
        .collect();
    // The fitted orbits with their extents: a partial orbit at an archive end has no
    // product, so its extent stands for it.
    let fitted: Vec<String> = sel
        .iter()
        .map(|o| {
            if parent_of(parents, o.number).is_some() {
                o.number.to_string()
            } else {
                format!("{} [{}, {})", o.number, o.start_tt2000_ns, o.end_tt2000_ns)
            }
        })
        .collect();
    let mut span_text = format!(
        "block {} ({} days), orbits {}",
        span.first_day,
        span.days,
        fitted.join(" ")
    );
    if let Some((a, b)) = limit {
        span_text.push_str(&format!(", samples in [{}, {})", Tt2000(a), Tt2000(b)));
    }
    vec![
        ("parents".into(), parents_text.join(" ")),
        (
            "parameters".into(),
            serde_json::json!({"tempmodel": cfg.tempmodel, "compress": cfg.compress, "tables": cfg.tables}).to_string(),
        ),
        ("span".into(), span_text),
        (
            "software".into(),
            format!(
                "fgmcal {} {}",
                env!("CARGO_PKG_VERSION"),
                env!("FGMCAL_SOURCE_REVISION")
            ),
        ),
    ]
}

/// Whether a stored block's header holds exactly these key lines.
fn has_key_lines(t: &CalTable, key: &[(String, String)]) -> bool {
    key.iter()
        .all(|(k, v)| t.header_value(k) == Some(v.as_str()))
}

/// SHA-256 of a block's key lines, as the catalogue's memo of a fit names them.
pub(crate) fn key_sha256(key: &[(String, String)]) -> String {
    let text: String = key.iter().map(|(k, v)| format!("{k}: {v}\n")).collect();
    crate::io::hash::sha256_hex(text.as_bytes())
}

/// A block's own parents among the table's: the prior, then the products of the
/// orbits it is fitted on (those that have one).
fn own_parents<'a>(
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
fn parent_of(parents: &[InputRef], orbit: i64) -> Option<&InputRef> {
    let stem = format!("_offsets_orbit{orbit:05}_v");
    parents.iter().find(|p| {
        Path::new(&p.path)
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.contains(&stem))
    })
}

/// Header key of the per-orbit figures of a block's parts (JSON of [`PartStats`]).
pub const ORBIT_STATS_KEY: &str = "orbit_stats";
/// Header key of what a block's own fit gives at its edges ([`FitEdges`]), which a
/// neighbour's pin takes when the block is not fitted again.
const FIT_EDGES_KEY: &str = "fit_edges";
/// Header key of how the block meets its neighbours.
const EDGES_KEY: &str = "edges";
/// Header key of the block fit's response time constants and coupling.
const RESPONSE_KEY: &str = "response";

/// Figures of the part of one orbit inside one block, as its header keeps them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartStats {
    pub orbit: i64,
    /// [from, to): the orbit's part in the block.
    pub from: i64,
    pub to: i64,
    pub rows: usize,
    pub max_deviation_nt: f64,
    pub jumps: usize,
    pub samples: u64,
    pub eclipse_samples: u64,
}

/// The per-orbit figures of the blocks' parts, orbit by orbit.
fn merge_parts<'a>(parts: impl IntoIterator<Item = &'a PartStats>) -> Vec<OrbitTableStats> {
    let mut by: BTreeMap<i64, (usize, f64, usize, u64, u64)> = BTreeMap::new();
    for p in parts {
        let e = by.entry(p.orbit).or_default();
        e.0 += p.rows;
        e.1 = e.1.max(p.max_deviation_nt);
        e.2 += p.jumps;
        e.3 += p.samples;
        e.4 += p.eclipse_samples;
    }
    by.into_iter()
        .map(|(orbit, (rows, dev, jumps, ns, ne))| OrbitTableStats {
            orbit,
            rows,
            max_deviation_nt: dev,
            jumps,
            eclipse_fraction: if ns > 0 { ne as f64 / ns as f64 } else { 0.0 },
        })
        .collect()
}

/// A block's own fit at its edges: o(t) at the start, 1 ns before the end and at
/// the end, and whether a forced break falls at the start, at the end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FitEdges {
    pub(crate) at_start: [f64; 2],
    pub(crate) before_end: [f64; 2],
    pub(crate) at_end: [f64; 2],
    pub(crate) break_at: [bool; 2],
}

impl FitEdges {
    /// `a b; a b; a b; s e`: f64 in their shortest exact form (NaN as `NaN`).
    fn text(&self) -> String {
        let p = |v: [f64; 2]| format!("{} {}", v[0], v[1]);
        format!(
            "{}; {}; {}; {} {}",
            p(self.at_start),
            p(self.before_end),
            p(self.at_end),
            u8::from(self.break_at[0]),
            u8::from(self.break_at[1])
        )
    }

    fn parse(v: &str) -> Option<FitEdges> {
        let parts: Vec<&str> = v.split(';').map(str::trim).collect();
        let pair = |s: &str| -> Option<[f64; 2]> {
            let mut it = s.split_whitespace().map(|x| x.parse::<f64>());
            let v = [it.next()?.ok()?, it.next()?.ok()?];
            it.next().is_none().then_some(v)
        };
        let [a, b, c, d] = parts.as_slice() else {
            return None;
        };
        let flags = pair(d)?;
        Some(FitEdges {
            at_start: pair(a)?,
            before_end: pair(b)?,
            at_end: pair(c)?,
            break_at: [flags[0] != 0.0, flags[1] != 0.0],
        })
    }
}

/// The eclipses a final table's header lists (empty for tables written before the list).
pub fn eclipses_of(table: &CalTable) -> Vec<EclipseReport> {
    table
        .header_value(ECLIPSES_KEY)
        .and_then(|v| serde_json::from_str::<Vec<EclipseReport>>(v).ok())
        .unwrap_or_default()
}

/// The eclipses of every block of a final table set, in time order.
pub fn eclipses_of_set(set: &calstore::TableSet) -> Vec<EclipseReport> {
    let mut v: Vec<EclipseReport> = set
        .tables
        .iter()
        .flat_map(|t| eclipses_of(&t.table))
        .collect();
    v.sort_by_key(|e| e.start_tt2000);
    v.dedup();
    v
}

/// The jumps and per-orbit figures of a final table set, from its blocks' headers.
pub fn summary_of_set(set: &calstore::TableSet) -> (usize, Vec<OrbitTableStats>) {
    let mut parts: Vec<PartStats> = Vec::new();
    let mut jumps = 0;
    for t in &set.tables {
        jumps += match t.table.header_value("jumps") {
            None | Some("none") => 0,
            Some(v) => v.split("; ").count(),
        };
        if let Some(p) = t
            .table
            .header_value(ORBIT_STATS_KEY)
            .and_then(|v| serde_json::from_str::<Vec<PartStats>>(v).ok())
        {
            parts.extend(p);
        }
    }
    (jumps, merge_parts(&parts))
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

pub fn run_tables(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    parents: &[InputRef],
) -> Result<TablesRun, PipelineError> {
    let opts = TablesOptions {
        limit: None,
        progress: &|_, _| {},
        extra: None,
        reuse: false,
        keep_models: false,
    };
    run_tables_with(job, plan, offsets, prior, parents, &opts)
}

/// The days whose files can hold samples in [a, b) (all samples lie inside their
/// file's UTC day), with a margin of `m` ns for the aux series.
fn days_in(
    days: &BTreeMap<NaiveDate, DayFile>,
    a: i64,
    b: i64,
    m: i64,
) -> impl Iterator<Item = (&NaiveDate, &DayFile)> {
    let d0 = Tt2000(a.saturating_sub(m)).utc_date().ok();
    let d1 = Tt2000(b.saturating_add(m)).utc_date().ok();
    days.iter()
        .filter(move |(d, _)| d0.is_none_or(|x| **d >= x) && d1.is_none_or(|x| **d <= x))
}

/// The sample times (both ranges) of one day inside [a, b).
fn epochs(f: &DayFile, a: i64, b: i64) -> Result<Vec<i64>, PipelineError> {
    let (e, _) = read_epoch_range(&f.path)?;
    Ok(e.into_iter().filter(|&t| t >= a && t < b).collect())
}

/// The low-range sample times of one day inside [a, b).
fn low_epochs(f: &DayFile, a: i64, b: i64) -> Result<Vec<i64>, PipelineError> {
    let (e, r) = read_epoch_range(&f.path)?;
    Ok(e.into_iter()
        .zip(r)
        .filter(|&(t, r)| r == 0 && t >= a && t < b)
        .map(|(t, _)| t)
        .collect())
}

/// The runs of low-range samples of `span_days` inside [a, b): those the orbits'
/// offsets recorded, and, for the times no orbit with runs covers (the ends of the
/// span, products written before runs were recorded), from the L1 files.
fn low_range_runs(
    span_days: &[(&NaiveDate, &DayFile)],
    offsets: &[OrbitOffsets],
    extra: &[OrbitOffsets],
    a: i64,
    b: i64,
) -> Result<Vec<SampleRun>, PipelineError> {
    let mut runs: Vec<SampleRun> = Vec::new();
    let mut covered: Vec<(i64, i64)> = Vec::new();
    for o in offsets.iter().chain(extra) {
        if let Some(r) = &o.low_runs {
            covered.push((o.orbit_start, o.orbit_end));
            runs.extend(r.iter().filter(|r| r.first >= a && r.last < b));
        }
    }
    covered.sort_unstable();
    let inside = |t: i64| {
        let k = covered.partition_point(|c| c.0 <= t);
        k > 0 && t < covered[k - 1].1
    };
    for (d, f) in span_days {
        let (day0, day1) = day_bounds(**d);
        // A day wholly inside orbits with runs needs no read.
        let whole = {
            let k = covered.partition_point(|c| c.0 <= day0.max(a));
            k > 0 && covered[k - 1].1 >= day1.min(b)
        };
        if whole || (covered.len() > 1 && all_covered(&covered, day0.max(a), day1.min(b))) {
            continue;
        }
        let (e, r) = read_epoch_range(&f.path)?;
        let (e, r): (Vec<i64>, Vec<u8>) = e
            .into_iter()
            .zip(r)
            .filter(|&(t, _)| t >= a && t < b && !inside(t))
            .unzip();
        runs.extend(sample_runs(&e, &r, 0));
    }
    runs.sort_by_key(|r| r.first);
    Ok(runs)
}

/// Whether the union of the sorted, disjoint intervals covers [a, b).
fn all_covered(c: &[(i64, i64)], a: i64, b: i64) -> bool {
    let mut t = a;
    for &(x, y) in c {
        if x > t {
            break;
        }
        t = t.max(y);
        if t >= b {
            return true;
        }
    }
    t >= b
}

/// TT2000 of the start of a day and of the next.
fn day_bounds(d: NaiveDate) -> (i64, i64) {
    let a = Tt2000::from_date(d).map_or(i64::MIN, |t| t.0);
    let b = d
        .succ_opt()
        .and_then(|x| Tt2000::from_date(x).ok())
        .map_or(i64::MAX, |t| t.0);
    (a, b)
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

/// The blocks of a span and the orbits they are cut from ([`block_layout`]).
pub(crate) struct BlockLayout {
    /// The plan's orbits and the partial end orbits, in time order.
    orbits: Vec<Orbit>,
    spans: Vec<BlockSpan>,
    limit: Option<(i64, i64)>,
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

/// A block as [`plan_blocks`] decides it.
pub(crate) struct PlannedBlock {
    /// Its key lines ([`block_key`]).
    pub(crate) key: Vec<(String, String)>,
    /// The stored block taken instead of a fit, and what its fit gave at its edges;
    /// None: the block is fitted.
    pub(crate) stored: Option<(StoredTable, FitEdges)>,
}

/// Whether each block of `want` (indices into `layout`'s blocks) is taken as stored
/// or fitted, as [`run_tables_with`] decides for all of them and a fits task of
/// the cluster for its own: with `reuse`, the newest stored final block with the
/// block's key lines is its match; every block without a match, and its neighbours,
/// are fitted ([`decide`]). A block's decision takes the matches of the blocks up to
/// two away only, so only those are looked for.
pub(crate) fn plan_blocks(
    job: &InstrumentJob,
    layout: &BlockLayout,
    parents: &[InputRef],
    reuse: bool,
    want: std::ops::Range<usize>,
) -> Result<Vec<PlannedBlock>, PipelineError> {
    let (sc, inst, cfg) = (job.sc, job.inst, job.cfg);
    let n = layout.len();
    let want = want.start.min(n)..want.end.min(n);
    let w = want.start.saturating_sub(2)..(want.end + 2).min(n);
    let spans = &layout.spans[w.clone()];
    let keys: Vec<Vec<(String, String)>> = spans
        .iter()
        .map(|s| block_key(parents, s, &layout.orbits, layout.limit, cfg))
        .collect();
    // The stored blocks with these key lines, newest first, and their fits' edges:
    // every stored table read for all blocks (as `reprocess` always did), those of
    // the window's days only for a window.
    let stored_all = if reuse {
        let every = w == (0..n);
        let firsts: Vec<NaiveDate> = spans.iter().map(|s| s.first_day).collect();
        calstore::list_where(&calstore::cal_dir(job.out, sc, inst), sc, inst, |d| {
            every || d.is_some_and(|d| firsts.binary_search(&d).is_ok())
        })?
    } else {
        Vec::new()
    };
    // A match: the header's key lines are the block's, or a fit under the block's
    // key lines gave the stored rows (the catalogue's memo, with that fit's edges).
    let found: Vec<Option<(StoredTable, FitEdges, Option<String>)>> = spans
        .iter()
        .zip(&keys)
        .map(|(s, key)| {
            let key_sha = key_sha256(key);
            stored_all.iter().rev().find_map(|t| {
                let h = |k: &str| t.table.header_value(k);
                if t.block != Some(s.first_day) || h("kind") != Some("final") {
                    return None;
                }
                if has_key_lines(&t.table, key) {
                    let e = FitEdges::parse(h(FIT_EDGES_KEY)?)?;
                    return Some((t.clone(), e, h(EDGES_KEY).map(String::from)));
                }
                let (fe, edges) = job.known?.block_fit(job.out, &t.path, &key_sha)?;
                Some((t.clone(), FitEdges::parse(fe)?, Some(edges.to_string())))
            })
        })
        .collect();
    drop(stored_all);
    let bounds: Vec<(i64, i64)> = spans.iter().map(|s| (s.start, s.end)).collect();
    let lines: Vec<Option<(Option<&str>, FitEdges)>> = found
        .iter()
        .map(|f| f.as_ref().map(|(_, e, l)| (l.as_deref(), *e)))
        .collect();
    let refit = decide(&bounds, &lines, &cfg.compress);
    drop(lines);
    Ok(keys
        .into_iter()
        .zip(found)
        .zip(refit)
        .skip(want.start - w.start)
        .take(want.len())
        .map(|((key, stored), refit)| PlannedBlock {
            key,
            stored: if refit {
                None
            } else {
                stored.map(|(t, e, _)| (t, e))
            },
        })
        .collect())
}

/// Which blocks are fitted, given each block's stored match (its `edges` header line
/// and its fit's edges; `bounds`: each block's [start, end)): every block without a
/// match and its neighbours. A match is kept only if its edges are what its
/// neighbours' matches give now (it may have been stored beside another fit of a
/// neighbour); otherwise it is fitted too, and so are its neighbours.
///
/// A match is checked only while it and both neighbours have one, and those do not
/// change before it is dropped, so a block's decision depends on the matches of
/// the blocks up to two away: any window holding those gives it.
fn decide(
    bounds: &[(i64, i64)],
    found: &[Option<(Option<&str>, FitEdges)>],
    cc: &compress::CompressConfig,
) -> Vec<bool> {
    let n = found.len();
    let mut have: Vec<bool> = found.iter().map(Option::is_some).collect();
    loop {
        let mut refit = vec![false; n];
        for k in (0..n).filter(|&k| !have[k]) {
            for r in &mut refit[k.saturating_sub(1)..(k + 2).min(n)] {
                *r = true;
            }
        }
        let stale: Vec<usize> = (0..n)
            .filter(|&k| !refit[k])
            .filter(|&k| {
                let Some((line, own)) = &found[k] else {
                    return false;
                };
                let side = |j: Option<usize>, left: bool| -> BlockEdge {
                    let Some((j, (_, other))) = j
                        .filter(|&j| have[j])
                        .and_then(|j| found[j].as_ref().map(|x| (j, x)))
                    else {
                        return BlockEdge::Open;
                    };
                    if left {
                        join((bounds[j].1, other), (bounds[k].0, own), cc)
                    } else {
                        join((bounds[k].1, own), (bounds[j].0, other), cc)
                    }
                };
                let now = [
                    side(k.checked_sub(1), true),
                    side((k + 1 < n).then_some(k + 1), false),
                ];
                *line != Some(edges_text(&now).as_str())
            })
            .collect();
        if stale.is_empty() {
            return refit;
        }
        for k in stale {
            have[k] = false;
        }
    }
}

/// A fitted block as stored ([`store_block`]).
pub(crate) struct StoredBlock {
    pub(crate) stored: StoredTable,
    /// Written now (no stored version had its rows).
    pub(crate) new: bool,
    pub(crate) table: BlockTable,
    /// The model's eclipses starting in the block's days.
    pub(crate) eclipses: Vec<tempmodel::ModelEclipse>,
}

/// Store a fitted block compressed as `p` with `edges`: its header (the key lines,
/// how it meets its neighbours, its fit's edges, figures, jumps and eclipses in its
/// days) over its rows and the prior's high range, as the block's next version
/// unless a stored one has the same rows.
fn store_block(
    job: &InstrumentJob,
    prior: &CalTable,
    key: &[(String, String)],
    f: &BlockFit,
    p: BlockPart,
    block_edges: [BlockEdge; 2],
) -> Result<StoredBlock, PipelineError> {
    let (sc, inst, cfg) = (job.sc, job.inst, job.cfg);
    let ctx = || format!("{sc} {inst} temperature model");
    let s = &f.span;
    let own = |t: i64| t >= s.start && t < s.end;
    let jumps: Vec<Jump> = f.jumps.iter().filter(|j| own(j.t)).cloned().collect();
    let eclipses: Vec<tempmodel::ModelEclipse> = f
        .eclipses
        .iter()
        .filter(|e| own(e.shadow.start))
        .cloned()
        .collect();
    let part_stats: Vec<PartStats> = p
        .orbit_acc
        .iter()
        .map(|x| PartStats {
            orbit: x.orbit,
            from: x.from,
            to: x.to,
            rows: x.rows,
            max_deviation_nt: x.dev,
            jumps: jumps.iter().filter(|j| j.t >= x.from && j.t < x.to).count(),
            samples: x.samples,
            eclipse_samples: x.eclipse_samples,
        })
        .collect();
    let ecl: Vec<EclipseReport> = eclipses.iter().map(EclipseReport::of).collect();
    let json = |v: serde_json::Result<String>, what: &str| {
        v.map_err(|e| PipelineError::Plan(format!("{}: {what}: {e}", ctx())))
    };
    let mut key = key.to_vec();
    if key.is_empty() {
        return Err(PipelineError::Plan(format!(
            "{}: block from {}: no key lines",
            ctx(),
            s.first_day
        )));
    }
    let parents_line = key.remove(0);
    let range = calstore::format_range(s.start, s.end)
        .map_err(|e| PipelineError::Plan(format!("{}: block range: {e}", ctx())))?;
    let mut header: Vec<(String, String)> = vec![
        ("sc".into(), sc.to_string()),
        ("inst".into(), inst.to_string()),
        ("kind".into(), "final".into()),
        ("offset_interpolation".into(), "linear".into()),
        parents_line,
        ("method".into(), method_text(cfg)),
        (calstore::RANGE_KEY.into(), range),
        ("orbits".into(), crate::orbit::orbit_list(&f.orbit_numbers)),
        ("jumps".into(), jumps_text(&jumps)),
        ("max_deviation_nt".into(), format!("{:.6}", p.max_dev)),
        (
            ORBIT_STATS_KEY.into(),
            json(serde_json::to_string(&part_stats), "per-orbit figures")?,
        ),
        (
            ECLIPSES_KEY.into(),
            json(serde_json::to_string(&ecl), "eclipse list")?,
        ),
        (EDGES_KEY.into(), edges_text(&block_edges)),
        (FIT_EDGES_KEY.into(), f.edges.text()),
        (
            RESPONSE_KEY.into(),
            format!(
                "tau_s {} {}; coupling {} {} ± {} {}",
                f.tau_s[0],
                f.tau_s[1],
                f.coupling[0],
                f.coupling[1],
                f.coupling_sigma[0],
                f.coupling_sigma[1]
            ),
        ),
        (SIGMA_KEY.into(), sigma_text(cfg, &p.rows)),
    ];
    header.extend(key);
    let mut rows = p.rows.clone();
    rows.extend(prior.block_rows(FieldRange::High, Tt2000(s.start), Tt2000(s.end)));
    let (stored, new) = super::dryrun::store_table(job, s.first_day, CalTable { header, rows })?;
    let table = BlockTable {
        first_day: s.first_day,
        days: s.days,
        start: s.start,
        end: s.end,
        orbits: f.orbit_numbers.clone(),
        rows: p.rows,
        per_orbit: merge_parts(&part_stats),
        max_deviation_nt: p.max_dev,
        jumps,
        tau_s: f.tau_s,
        coupling: f.coupling,
        coupling_sigma: f.coupling_sigma,
        edges: block_edges,
    };
    Ok(StoredBlock {
        stored,
        new,
        table,
        eclipses,
    })
}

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

/// A fitted block compressed with `edges` and stored ([`compress_block`],
/// [`store_block`]): a tables task of the cluster.
pub(crate) fn compress_and_store(
    job: &InstrumentJob,
    prior: &CalTable,
    key: &[(String, String)],
    f: &BlockFit,
    runs: &[SampleRun],
    edges: [BlockEdge; 2],
) -> Result<StoredBlock, PipelineError> {
    let (sc, inst) = (job.sc, job.inst);
    let ctx = || format!("{sc} {inst} temperature model");
    let p = compress_block(f, edges, runs, prior, job.cfg, &ctx)?;
    store_block(job, prior, key, f, p, edges)
}

/// How a block meets its neighbours, as its header states it.
fn edges_text(e: &[BlockEdge; 2]) -> String {
    let one = |e: &BlockEdge| match e {
        BlockEdge::Open => "open".to_string(),
        BlockEdge::Pinned { o, seam_nt } => format!("pinned {} {} seam {}", o[0], o[1], seam_nt),
        BlockEdge::Step { seam_nt } => format!("step seam {seam_nt}"),
    };
    format!("{}; {}", one(&e[0]), one(&e[1]))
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
fn block_spans(index: &[(NaiveDate, i64, i64)], orbits: &[Orbit], cfg: &Config) -> Vec<BlockSpan> {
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
}

/// The header key stating what O1_sigma, O2_sigma hold.
pub(crate) const SIGMA_KEY: &str = "sigma";

/// The `sigma` line of a final block's header: what the columns hold, the model's
/// terms, the bound of the stored σ and the block's largest σ per axis.
fn sigma_text(cfg: &Config, rows: &[CalRow]) -> String {
    let (m, b) = (&cfg.tempmodel.sigma, &cfg.compress.sigma);
    let max = |a: usize| {
        rows.iter()
            .filter_map(|r| r.sigma.map(|s| s[a]))
            .fold(0.0f64, f64::max)
    };
    format!(
        "1-sigma of O1 O2 in nT, linear between rows like O; model: the fit's covariance x {} \
         (scaled by the residual scatter), windows' spread x {}, local misfit of the good \
         intervals (+-{} s), whole jumps inside their open time spans (>= {} s), coupling \
         sigma_kappa*|B_z| x {}; stored: an envelope >= the model's sigma and <= \
         (1 + {})*sigma + {} nT or {} nT, plus {} x the rms of the table's deviation from \
         the model over each row's two segments, in quadrature; max {:.4} {:.4} nT",
        m.stat_scale,
        m.window_spread,
        m.misfit_half_s,
        m.jump_span_min_s,
        m.coupling_scale,
        b.rel,
        b.abs_nt,
        b.free_nt,
        b.dev_scale,
        max(0),
        max(1)
    )
}

/// The `method` line of a final block's header, from the parameters it was made with.
fn method_text(cfg: &Config) -> String {
    let tm = &cfg.tempmodel;
    let hinges = if tm.cooling_hinges_degc_s.is_empty() {
        ""
    } else {
        ", the sunlit cooling hinges"
    };
    let coupling = if tm.coupling {
        " and the spin-axis coupling"
    } else {
        ""
    };
    format!(
        "temperature model: o^A(T_S) ({} degC bins) plus the lagged eclipse response \
         ({} temperature and {} cooling-rate drive terms; eclipses from the ephemeris, cut \
         at the dT_S/dt stretches){hinges}{coupling}, on {}-orbit \
         windows, jumps normalised (in-orbit ones placed to a spin), mapped through \
         T_S(t), compressed to connected linear segments within {} nT, widened where the \
         model's own sigma is large (by {}*sigma in quadrature, at most {}x); one block of {} UTC days (from \
         {BLOCK_EPOCH}), fitted on its orbits and {} more on each side, compressed alone, \
         pinned to the mean of both fits at the edges it shares",
        tm.a_bin_width,
        tm.response_terms,
        tm.response_rate_terms,
        tm.block_orbits,
        cfg.compress.tolerance_nt,
        cfg.compress.sigma.widen,
        1.0 + cfg.compress.sigma.widen_max,
        cfg.tables.block_days,
        context_orbits(cfg)
    )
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
fn fit_block(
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
    Ok(BlockFit {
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
    })
}

fn finite2(v: [f64; 2]) -> bool {
    v[0].is_finite() && v[1].is_finite()
}

/// How blocks `l` and `r` meet: pinned to the mean of both fits at the boundary,
/// unless a forced break falls there or the fits differ there by more than a pin can
/// reach from both (then the table steps there, as at a jump).
pub(crate) fn join(
    (l_end, l): (i64, &FitEdges),
    (r_start, r): (i64, &FitEdges),
    cc: &compress::CompressConfig,
) -> BlockEdge {
    if l_end != r_start {
        return BlockEdge::Open;
    }
    let (a, b) = (l.at_end, r.at_start);
    let seam_nt = (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
    if l.break_at[1] || r.break_at[0] {
        return BlockEdge::Step { seam_nt };
    }
    match (finite2(a), finite2(b)) {
        (true, true) if 0.5 * seam_nt <= cc.pin_reach() => BlockEdge::Pinned {
            o: [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])],
            seam_nt,
        },
        (true, true) => BlockEdge::Step { seam_nt },
        (true, false) => BlockEdge::Pinned { o: a, seam_nt },
        (false, true) => BlockEdge::Pinned { o: b, seam_nt },
        (false, false) => BlockEdge::Open,
    }
}

/// Figures of the part of an orbit inside one block.
struct OrbitPart {
    orbit: i64,
    /// [from, to): the orbit's part in the block.
    from: i64,
    to: i64,
    rows: usize,
    dev: f64,
    samples: u64,
    eclipse_samples: u64,
}

/// One compressed block.
pub(crate) struct BlockPart {
    pub(crate) rows: Vec<CalRow>,
    pub(crate) max_dev: f64,
    orbit_acc: Vec<OrbitPart>,
}

/// Compresses one block on its points, with its edges: a pin at a joined edge, and
/// at a stepping one the block's own o(t) there (1 ns before a right edge, which is
/// then a break too), so the rows reach the boundary either way.
pub(crate) fn compress_block(
    f: &BlockFit,
    edges: [BlockEdge; 2],
    runs: &[SampleRun],
    prior: &CalTable,
    cfg: &Config,
    ctx: &dyn Fn() -> String,
) -> Result<BlockPart, PipelineError> {
    let (start, end) = (f.span.start, f.span.end);
    let cerr = |e| PipelineError::Compress {
        context: format!("{}, block from {}", ctx(), f.span.first_day),
        source: e,
    };
    let mut pins = Vec::new();
    let mut breaks = f.breaks.clone();
    // The samples: the block's points and, at a stepping edge, its own o(t) there;
    // checked besides: its own o(t) at each pin.
    let mut smp: Vec<(i64, [f64; 2])> = Vec::with_capacity(f.pt.len() + 2);
    let mut own_at_pins: Vec<(i64, [f64; 2])> = Vec::new();
    match edges[0] {
        BlockEdge::Pinned { o, .. } => {
            pins.push(Pin { t: start, o });
            own_at_pins.push((start, f.edges.at_start));
        }
        BlockEdge::Step { .. } if finite2(f.edges.at_start) => smp.push((start, f.edges.at_start)),
        _ => {}
    }
    smp.extend(
        f.pt.iter()
            .zip(&f.o[0])
            .zip(&f.o[1])
            .map(|((&t, &a), &b)| (t, [a, b])),
    );
    match edges[1] {
        BlockEdge::Pinned { o, .. } => {
            pins.push(Pin { t: end, o });
            own_at_pins.push((end, f.edges.at_end));
        }
        BlockEdge::Step { .. } => {
            breaks.push(end);
            if finite2(f.edges.before_end) {
                smp.push((end - 1, f.edges.before_end));
            }
        }
        BlockEdge::Open => {}
    }
    let unzip = |v: &[(i64, [f64; 2])]| -> (Vec<i64>, Vec<f64>, Vec<f64>) {
        (
            v.iter().map(|x| x.0).collect(),
            v.iter().map(|x| x.1[0]).collect(),
            v.iter().map(|x| x.1[1]).collect(),
        )
    };
    let (t, o1, o2) = unzip(&smp);
    let ms = super::table_sigma::ModelSigma {
        pt: &f.pt,
        sigma: [&f.sigma[0], &f.sigma[1]],
        spans: &f.sigma_spans,
        span: (f.span.start, f.span.end),
    };
    let sr = super::table_sigma::compress_with_sigma(&ms, &t, [&o1, &o2], &breaks, &pins, cfg)
        .map_err(|e| match e {
            super::table_sigma::Fail::Compress(e) => cerr(e),
            super::table_sigma::Fail::Sigma(e) => {
                PipelineError::Plan(format!("{}, block from {}: {e}", ctx(), f.span.first_day))
            }
        })?;
    let (knots, srows) = (sr.rows.knots.clone(), sr.rows.sigma.clone());
    drop((t, o1, o2));
    smp.extend(own_at_pins);
    smp.sort_by_key(|x| x.0);
    let (ct, c1, c2) = unzip(&smp);
    // Every point within its own tolerance, and a pin's o(t) within the plain one.
    let tol: Vec<f64> = ct
        .iter()
        .map(|x| sr.tolerance_at(*x, cfg.compress.tolerance_nt))
        .collect();
    let excess = compress::max_excess(&knots, &ct, &c1, &c2, &tol);
    let max_dev = compress::max_deviation(&knots, &ct, &c1, &c2);
    if excess > 0.0 {
        return Err(cerr(compress::CompressError::Bound {
            dev: max_dev,
            tol: cfg.compress.tolerance_nt,
        }));
    }
    // Per orbit part: rows starting there, the deviation at its points (a pin at the
    // end counts in the part that reaches it), the eclipse-branch fraction of its
    // low-range samples (`TempModel::is_eclipse`: between half-light entry and exit
    // of a thermal eclipse).
    let orbit_acc = f
        .own_orbits
        .iter()
        .map(|o| {
            let (a, b) = (o.start_tt2000_ns.max(start), o.end_tt2000_ns.min(end));
            let i0 = ct.partition_point(|&x| x < a);
            let i1 = if b == end {
                ct.partition_point(|&x| x <= b)
            } else {
                ct.partition_point(|&x| x < b)
            };
            let dev = if i1 > i0 {
                compress::max_deviation(&knots, &ct[i0..i1], &c1[i0..i1], &c2[i0..i1])
            } else {
                0.0
            };
            let (mut ns, mut ne) = (0, 0);
            for r in runs.iter().filter(|r| r.last >= a && r.first < b) {
                ns += r.count_in(a, b);
                for e in f.eclipses.iter().filter(|e| e.thermal) {
                    let (e0, e1) = (e.shadow.half_light_entry(), e.shadow.half_light_exit());
                    ne += r.count_in(a.max(e0), b.min(e1));
                }
            }
            OrbitPart {
                orbit: o.number,
                from: a,
                to: b,
                rows: knots.iter().filter(|k| k.t >= a && k.t < b).count(),
                dev,
                samples: ns,
                eclipse_samples: ne,
            }
        })
        .collect();
    let base = |t: i64| {
        prior
            .row_at(FieldRange::Low, Tt2000(t))
            .or_else(|| prior.rows_of(FieldRange::Low).next())
            .map(|r| r.params)
            .unwrap_or(crate::sensor::CalParams::IDENTITY)
    };
    let rows = knots
        .iter()
        .zip(&srows)
        .map(|(k, &sg)| {
            let mut p = base(k.t);
            p.o[0] = k.o[0];
            p.o[1] = k.o[1];
            // The spin-axis coupling the block's fit found, as a correction of dTheta.
            let dth = tempmodel::dtheta_correction_deg(f.coupling, [p.g[0], p.g[1]]);
            p.dtheta[0] += dth[0];
            p.dtheta[1] += dth[1];
            CalRow {
                valid_from: Tt2000(k.t),
                range: FieldRange::Low,
                params: p,
                sigma: Some(sg),
            }
        })
        .collect();
    Ok(BlockPart {
        rows,
        max_dev,
        orbit_acc,
    })
}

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

/// The partial orbits of the span before the first and after the last whole orbit
/// of `plan`, where they hold more than an hour of samples: from the first sample of
/// the span to the first perigee, from the last perigee to the last sample.
pub fn partial_orbits(
    days: &BTreeMap<NaiveDate, DayFile>,
    plan: &OrbitPlan,
    limit: Option<(i64, i64)>,
) -> Result<Vec<Orbit>, PipelineError> {
    let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
    let span_days: Vec<(&NaiveDate, &DayFile)> = days_in(days, lim0, lim1, 0).collect();
    let (Some(first), Some(last)) = (plan.orbits.first(), plan.orbits.last()) else {
        return Ok(Vec::new());
    };
    // The span of the samples: the first sample of the first day with any and the
    // last of the last (the contract keeps every sample inside its file's day).
    let (mut t_first, mut t_last) = (i64::MAX, i64::MIN);
    for (_, f) in &span_days {
        if let Some(&a) = epochs(f, lim0, lim1)?.first() {
            t_first = a;
            break;
        }
    }
    for (_, f) in span_days.iter().rev() {
        if let Some(&b) = epochs(f, lim0, lim1)?.last() {
            t_last = b;
            break;
        }
    }
    const MIN_PARTIAL_NS: i64 = 3_600_000_000_000;
    let mut parts = Vec::new();
    if first.start_tt2000_ns.saturating_sub(t_first) > MIN_PARTIAL_NS {
        parts.push(Orbit {
            number: first.number - 1,
            start_tt2000_ns: t_first,
            end_tt2000_ns: first.start_tt2000_ns,
        });
    }
    if t_last.saturating_sub(last.end_tt2000_ns) > MIN_PARTIAL_NS {
        parts.push(Orbit {
            number: last.number + 1,
            start_tt2000_ns: last.end_tt2000_ns,
            end_tt2000_ns: t_last + 1,
        });
    }
    Ok(parts)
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

/// The plan's orbits and the partial end orbits (`given_extra`'s, or found from the
/// span's first and last samples), in time order: the orbits the blocks are cut from.
fn span_orbits(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    limit: Option<(i64, i64)>,
    given_extra: Option<&[OrbitOffsets]>,
) -> Result<Vec<Orbit>, PipelineError> {
    let mut orbits: Vec<Orbit> = plan.orbits.clone();
    match given_extra {
        Some(x) => orbits.extend(x.iter().map(|x| Orbit {
            number: x.orbit,
            start_tt2000_ns: x.orbit_start,
            end_tt2000_ns: x.orbit_end,
        })),
        None => orbits.extend(partial_orbits(job.days, plan, limit)?),
    }
    orbits.sort_by_key(|o| o.start_tt2000_ns);
    Ok(orbits)
}

/// What every fit of a span takes from the archive, read once: a block's fit takes
/// the part of its orbits. Each item is local (a sample's B_z, an orbit's spin-period
/// steps, a day's housekeeping), so a block's part is what reading it alone gives.
struct SpanInputs {
    /// The plan's orbits and the partial end orbits, in time order.
    orbits: Vec<Orbit>,
    /// Dynamic offsets of the partial orbits.
    extra: Vec<OrbitOffsets>,
    /// Candidate jump times inside each orbit of `orbits`.
    candidates: Vec<Vec<i64>>,
    /// The offset samples of each orbit (the offsets, then the partial orbits'), by
    /// orbit number, with B_z.
    samples: Vec<(i64, Vec<OffsetSample>)>,
    /// Housekeeping T_S of each day of the span (and a day around it), as load_span
    /// takes them: a neighbour's margin never interleaves a day's own.
    hk: BTreeMap<NaiveDate, (Vec<i64>, Vec<f32>)>,
    /// The eclipses along the ephemeris of the orbits.
    eclipses: Vec<crate::shadow::Eclipse>,
}

impl SpanInputs {
    /// What the fits of the orbits `need` marks (aligned with [`span_orbits`]; None:
    /// all) take; the other orbits are listed but not read.
    fn read(
        job: &InstrumentJob,
        plan: &OrbitPlan,
        offsets: &[OrbitOffsets],
        prior: &CalTable,
        limit: Option<(i64, i64)>,
        given_extra: Option<&[OrbitOffsets]>,
        need: Option<&[bool]>,
    ) -> Result<SpanInputs, PipelineError> {
        let (days, cfg) = (job.days, job.cfg);
        let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
        let orbits = span_orbits(job, plan, limit, given_extra)?;
        let needed = |i: usize| need.is_none_or(|m| m.get(i).copied().unwrap_or(false));
        let wanted: Vec<i64> = (0..orbits.len())
            .filter(|&i| needed(i))
            .map(|i| orbits[i].number)
            .collect();
        // The partial orbits before the first and after the last perigee get their
        // dynamic offsets too, so the model (and its jumps) covers the whole archive.
        let extra: Vec<OrbitOffsets> = match given_extra {
            Some(x) => x.to_vec(),
            None => partial_orbits(days, plan, limit)?
                .iter()
                .filter(|o| wanted.contains(&o.number))
                .filter_map(|o| orbit_offsets(days, prior, o, cfg, None).ok())
                .map(|run| run.offsets)
                .collect(),
        };
        // Candidate jump times inside orbits: steps of the spin period in the sun
        // pulses, read an orbit at a time.
        let mut candidates = Vec::with_capacity(orbits.len());
        for (i, o) in orbits.iter().enumerate() {
            if !needed(i) {
                candidates.push(Vec::new());
                continue;
            }
            let (a, b) = (o.start_tt2000_ns, o.end_tt2000_ns);
            let mut sun = Vec::new();
            for (_, f) in days_in(days, a, b, 0) {
                sun.extend(read_sun(&f.path)?.into_iter().filter(|&t| t >= a && t < b));
            }
            sun.sort_unstable();
            sun.dedup();
            candidates.push(
                tempmodel::spin::spin_period_steps(
                    &sun,
                    cfg.tempmodel.spin_step_half,
                    cfg.tempmodel.spin_step_min_rel,
                )
                .into_iter()
                .filter(|&t| t > a && t < b)
                .collect(),
            );
        }
        let mut all: Vec<OffsetSample> = Vec::new();
        let mut groups: Vec<(i64, usize)> = Vec::new();
        for o in offsets
            .iter()
            .chain(extra.iter())
            .filter(|o| wanted.contains(&o.orbit))
        {
            groups.push((o.orbit, o.rows.len()));
            all.extend(o.rows.iter().map(|r| OffsetSample {
                t: r.t_center,
                t_start: r.t_start,
                t_end: r.t_end,
                orbit: r.orbit,
                o: r.o,
                sigma: r.sigma,
                temp: r.temp_sensor,
                dtdt: r.dtemp_dt,
                good: r.good,
                roi: r.roi,
                bz: f64::NAN,
            }));
        }
        super::edges::fill_bz(days, prior, &mut all)?;
        let mut rest = all.into_iter();
        let samples = groups
            .into_iter()
            .map(|(n, len)| (n, rest.by_ref().take(len).collect()))
            .collect();
        const DAY_NS: i64 = 86_400_000_000_000;
        // The span of the orbits read, and a day around it for the smoothing windows.
        let (t_first, t_last) =
            (0..orbits.len())
                .filter(|&i| needed(i))
                .fold((i64::MAX, i64::MIN), |(a, b), i| {
                    (
                        a.min(orbits[i].start_tt2000_ns),
                        b.max(orbits[i].end_tt2000_ns),
                    )
                });
        let mut hk = BTreeMap::new();
        for (date, f) in days_in(
            days,
            lim0.max(t_first.saturating_sub(DAY_NS)),
            lim1.min(t_last.saturating_add(DAY_NS)),
            DAY_NS,
        ) {
            let (t, v) = read_hk(&f.path)?;
            let keep = AuxFilter::new(days, *date, 600_000_000_000);
            let (t, v): (Vec<i64>, Vec<f32>) =
                t.into_iter().zip(v).filter(|&(x, _)| keep.keep(x)).unzip();
            hk.insert(*date, (t, v));
        }
        // The eclipses of the orbits' span, 3 days wider than what a fit keeps of
        // them (fit_on), within the whole span: as a read of every orbit gives them.
        let (g0, g1) = (
            orbits.first().map_or(i64::MAX, |o| o.start_tt2000_ns),
            orbits.last().map_or(i64::MIN, |o| o.end_tt2000_ns),
        );
        let (e0, e1) = if need.is_some() {
            (
                g0.max(t_first.saturating_sub(3 * DAY_NS)),
                g1.min(t_last.saturating_add(3 * DAY_NS)),
            )
        } else {
            (g0, g1)
        };
        let eclipses = if e0 < e1 {
            super::edges::eclipses_in(days, e0, e1, cfg)?
        } else {
            Vec::new()
        };
        Ok(SpanInputs {
            orbits,
            extra,
            candidates,
            samples,
            hk,
            eclipses,
        })
    }
}

/// The model fitted on the orbits `sel` of `inputs` (all of them: the whole span; a
/// block's: its own and the context), with what went into it: housekeeping of the
/// days they reach and a day around, the eclipses of those days; in-orbit jumps
/// placed to a spin, then refitted.
fn fit_on(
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
    let placed = super::edges::place_jumps(days, prior, &model, &orbits, cfg)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    /// A block of one day from `start` whose fit is the line a + b·t (nT, t in h).
    fn block(start: i64, a: [f64; 2], b: f64) -> BlockFit {
        let end = start + 86_400 * S;
        let o = |t: i64| {
            let h = (t - start) as f64 / 3600e9;
            [a[0] + b * h, a[1] - b * h]
        };
        let pt: Vec<i64> = (0..96).map(|i| start + 60 * S + i * 900 * S).collect();
        BlockFit {
            span: BlockSpan {
                first_day: BLOCK_EPOCH,
                days: 1,
                start,
                end,
                sel: 0..0,
            },
            orbit_numbers: vec![],
            own_orbits: vec![],
            o: [
                pt.iter().map(|&t| o(t)[0]).collect(),
                pt.iter().map(|&t| o(t)[1]).collect(),
            ],
            sigma: [vec![0.005; pt.len()], vec![0.005; pt.len()]],
            pt,
            breaks: vec![],
            edges: FitEdges {
                break_at: [false, false],
                at_start: o(start),
                before_end: o(end - 1),
                at_end: o(end),
            },
            jumps: vec![],
            sigma_spans: vec![],
            eclipses: vec![],
            tau_s: [f64::NAN; 2],
            coupling: [0.0; 2],
            coupling_sigma: [0.0; 2],
            fit: None,
        }
    }

    fn both(l: &BlockFit, r: &BlockFit, cfg: &Config) -> (BlockEdge, BlockPart, BlockPart) {
        let prior = CalTable {
            header: vec![],
            rows: vec![],
        };
        let e = join(
            (l.span.end, &l.edges),
            (r.span.start, &r.edges),
            &cfg.compress,
        );
        let ctx = || "test".to_string();
        let a = compress_block(l, [BlockEdge::Open, e], &[], &prior, cfg, &ctx).unwrap();
        let b = compress_block(r, [e, BlockEdge::Open], &[], &prior, cfg, &ctx).unwrap();
        (e, a, b)
    }

    fn knots(p: &BlockPart) -> Vec<Knot> {
        p.rows
            .iter()
            .map(|r| Knot {
                t: r.valid_from.0,
                o: [r.params.o[0], r.params.o[1]],
            })
            .collect()
    }

    #[test]
    fn method_line_follows_the_parameters() {
        let mut cfg = Config::default();
        let d = method_text(&cfg);
        assert!(d.contains("(1 degC bins)"), "{d}");
        assert!(
            d.contains("3 temperature and 2 cooling-rate drive terms"),
            "{d}"
        );
        assert!(d.contains("sunlit cooling hinges and the spin-axis coupling, on 7-orbit"));
        cfg.tempmodel.a_bin_width = 2.0;
        cfg.tempmodel.response_rate_terms = 0;
        cfg.tempmodel.block_orbits = 5;
        cfg.tempmodel.cooling_hinges_degc_s.clear();
        cfg.tempmodel.coupling = false;
        let m = method_text(&cfg);
        assert!(m.contains("(2 degC bins)"), "{m}");
        assert!(
            m.contains("3 temperature and 0 cooling-rate drive terms"),
            "{m}"
        );
        assert!(m.contains("stretches), on 5-orbit windows"), "{m}");
    }

    #[test]
    fn fit_edges_read_back_exactly() {
        let e = FitEdges {
            at_start: [0.1 + 0.2, -1.0 / 3.0],
            before_end: [f64::NAN, 2.5e-17],
            at_end: [-0.0, 1e300],
            break_at: [true, false],
        };
        let back = FitEdges::parse(&e.text()).unwrap();
        assert_eq!(back.text(), e.text());
        assert_eq!(back.at_start, e.at_start);
        assert!(back.before_end[0].is_nan() && back.break_at == e.break_at);
        assert!(FitEdges::parse("1 2; 3 4; 5").is_none());
    }

    /// A block's reuse decision from a window of blocks up to two away on each side
    /// is the decision over all blocks: random stored matches (some missing, some
    /// whose edges line no longer fits their neighbours), every window.
    #[test]
    fn a_window_of_blocks_decides_as_all_of_them() {
        let cc = compress::CompressConfig::default();
        let day = 86_400 * S;
        let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut rnd = |m: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % m
        };
        let levels = [0.0, 0.004, 0.05, f64::NAN];
        let mut fitted_somewhere = 0;
        let mut reused_somewhere = 0;
        for _ in 0..300 {
            let n = 3 + rnd(10) as usize;
            // Contiguous blocks, with now and then a gap of a day.
            let mut bounds = Vec::new();
            let mut t = 0;
            for _ in 0..n {
                if rnd(8) == 0 {
                    t += day;
                }
                bounds.push((t, t + 2 * day));
                t += 2 * day;
            }
            let edges: Vec<FitEdges> = (0..n)
                .map(|_| {
                    let mut v = || [levels[rnd(4) as usize], levels[rnd(3) as usize]];
                    FitEdges {
                        at_start: v(),
                        before_end: v(),
                        at_end: v(),
                        break_at: [rnd(6) == 0, rnd(6) == 0],
                    }
                })
                .collect();
            let has: Vec<bool> = (0..n).map(|_| rnd(5) != 0).collect();
            // The edges line each stored block holds: as its neighbours' give it now,
            // or (stored beside another fit of a neighbour) another.
            let lines: Vec<String> = (0..n)
                .map(|k| {
                    let side = |j: Option<usize>, left: bool| match j {
                        Some(j) if has[j] && left => {
                            join((bounds[j].1, &edges[j]), (bounds[k].0, &edges[k]), &cc)
                        }
                        Some(j) if has[j] => {
                            join((bounds[k].1, &edges[k]), (bounds[j].0, &edges[j]), &cc)
                        }
                        _ => BlockEdge::Open,
                    };
                    let mut e = [
                        side(k.checked_sub(1), true),
                        side((k + 1 < n).then_some(k + 1), false),
                    ];
                    if rnd(4) == 0 {
                        e[rnd(2) as usize] = BlockEdge::Step { seam_nt: 0.5 };
                    }
                    edges_text(&e)
                })
                .collect();
            let found: Vec<Option<(Option<&str>, FitEdges)>> = (0..n)
                .map(|k| has[k].then(|| (Some(lines[k].as_str()), edges[k])))
                .collect();
            let all = decide(&bounds, &found, &cc);
            fitted_somewhere += all.iter().filter(|&&r| r).count();
            reused_somewhere += all.iter().filter(|&&r| !r).count();
            for a in 0..n {
                for b in a + 1..(a + 4).min(n + 1) {
                    let w = a.saturating_sub(2)..(b + 2).min(n);
                    let part = decide(&bounds[w.clone()], &found[w.clone()], &cc);
                    assert_eq!(
                        &part[a - w.start..b - w.start],
                        &all[a..b],
                        "blocks {a}..{b} of {n}: {has:?} {lines:?}"
                    );
                }
            }
        }
        assert!(fitted_somewhere > 300 && reused_somewhere > 300);
    }

    /// Fits 6 pT apart at the boundary meet on their mean; 30 pT apart (or with a
    /// break there) the table steps, each side on its own fit.
    #[test]
    fn blocks_pin_or_step_at_their_edge() {
        let cfg = Config::default();
        let l = block(0, [1.0, -1.0], 0.01);
        let tb = l.span.end;
        let near = block(tb, [1.24 + 0.006, -1.24], -0.02);
        let (e, a, b) = both(&l, &near, &cfg);
        let BlockEdge::Pinned { o, seam_nt } = e else {
            panic!("{e:?}");
        };
        assert!((seam_nt - 0.006).abs() < 1e-9, "{seam_nt}");
        let (ka, kb) = (knots(&a), knots(&b));
        assert_eq!(*ka.last().unwrap(), Knot { t: tb, o });
        assert_eq!(ka.last(), kb.first());
        assert!(a.max_dev <= cfg.compress.tolerance_nt && b.max_dev <= cfg.compress.tolerance_nt);
        assert!(
            (a.max_dev - 0.003).abs() < 1e-6,
            "{}: the pin's half seam",
            a.max_dev
        );

        let far = block(tb, [1.24 + 0.03, -1.24], -0.02);
        let (e, a, b) = both(&l, &far, &cfg);
        assert!(matches!(e, BlockEdge::Step { seam_nt } if (seam_nt - 0.03).abs() < 1e-9));
        let (ka, kb) = (knots(&a), knots(&b));
        let (x, y) = (ka.last().unwrap(), kb[0]);
        assert_eq!((x.t, y.t), (tb - 1, tb));
        assert!((x.o[0] - l.edges.before_end[0]).abs() <= cfg.compress.tolerance_nt);
        assert!((y.o[0] - far.edges.at_start[0]).abs() <= cfg.compress.tolerance_nt);
        assert!(y.o[0] - x.o[0] > 0.01, "the step is kept");

        let mut jump = block(tb, [1.24 + 0.006, -1.24], -0.02);
        jump.edges.break_at[0] = true;
        let (e, a, b) = both(&l, &jump, &cfg);
        assert!(matches!(e, BlockEdge::Step { .. }));
        assert_eq!((knots(&a).last().unwrap().t, knots(&b)[0].t), (tb - 1, tb));

        // Days missing between two blocks: each ends at its own last point.
        let apart = block(tb + 86_400 * S, [1.0, -1.0], 0.0);
        let (e, a, _) = both(&l, &apart, &cfg);
        assert_eq!(e, BlockEdge::Open);
        assert_eq!(knots(&a).last().unwrap().t, *l.pt.last().unwrap());
    }
}
