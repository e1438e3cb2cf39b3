//! Stages 3–4 for one instrument: the temperature model fitted to the dynamic
//! offsets, mapped to every low-range sample, compressed into the final table.

use super::offsets_orbit::orbit_offsets;
use super::plan::OrbitPlan;
use super::{Config, InstrumentJob, PipelineError};
use crate::io::calstore::{self, StoredTable};
use crate::l1::{read_epoch_range, read_hk, read_sun, AuxFilter, DayFile};
use crate::orbit::Orbit;
use crate::products::dynoff::OrbitOffsets;
use crate::provenance::InputRef;
use crate::table::compress::{self, Knot};
use crate::table::coverage::{sample_runs, SampleRun};
use crate::table::{CalRow, CalTable};
use crate::tempmodel::{self, Jump, OffsetSample};
use crate::time::Tt2000;
use crate::types::{FieldRange, Instrument, Spacecraft};
use chrono::NaiveDate;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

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

pub struct TablesRun {
    pub table: StoredTable,
    /// A new table was written (false: an identical one was already stored).
    pub written: bool,
    pub model: tempmodel::TempModel,
    pub knots: Vec<Knot>,
    pub per_orbit: Vec<OrbitTableStats>,
    pub max_deviation_nt: f64,
    /// Every eclipse along the ephemeris of the span, in time order.
    pub eclipses: Vec<EclipseReport>,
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

/// Header keys whose values decide a final table: its inputs (the prior and the
/// dynamic offsets products, whose own records carry the L1 hashes), the
/// parameters, the software, and the span modelled. Equal values give an equal
/// table, which [`reuse`] then takes instead of fitting again.
fn key_lines(
    parents: &[InputRef],
    plan: &OrbitPlan,
    limit: Option<(i64, i64)>,
    cfg: &Config,
) -> Vec<(String, String)> {
    let parents_text: Vec<String> = parents
        .iter()
        .map(|p| format!("{} sha256:{}", p.path, p.sha256))
        .collect();
    let orbits = match (plan.orbits.first(), plan.orbits.last()) {
        (Some(a), Some(b)) => format!("orbits {}-{}", a.number, b.number),
        _ => "no orbits".into(),
    };
    let span = match limit {
        Some((a, b)) => format!("{orbits}, samples in [{}, {})", Tt2000(a), Tt2000(b)),
        None => format!("{orbits}, the whole archive"),
    };
    vec![
        ("parents".into(), parents_text.join(" ")),
        (
            "parameters".into(),
            serde_json::json!({"tempmodel": cfg.tempmodel, "compress": cfg.compress}).to_string(),
        ),
        ("span".into(), span),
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

/// Header key of the per-orbit figures (JSON), read back by [`reuse`].
const ORBIT_STATS_KEY: &str = "orbit_stats";

/// A stored final table that [`run_tables_with`] would write again unchanged.
pub struct ReusedTable {
    pub table: StoredTable,
    pub jumps: usize,
    pub per_orbit: Vec<OrbitTableStats>,
    /// The eclipses its header lists (empty for tables written before the list).
    pub eclipses: Vec<EclipseReport>,
}

/// The newest stored final table whose key lines ([`key_lines`]) equal this run's,
/// if any: the fit is deterministic, so fitting again would store the same table.
pub fn reuse(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    plan: &OrbitPlan,
    parents: &[InputRef],
    cfg: &Config,
    limit: Option<(i64, i64)>,
) -> Result<Option<ReusedTable>, PipelineError> {
    let key = key_lines(parents, plan, limit, cfg);
    let mut found: Vec<StoredTable> = calstore::list(&calstore::cal_dir(out, sc, inst), sc, inst)?
        .into_iter()
        .filter(|s| {
            s.table.header_value("kind") == Some("final")
                && key
                    .iter()
                    .all(|(k, v)| s.table.header_value(k) == Some(v.as_str()))
        })
        .collect();
    found.sort_by_key(|s| s.version);
    let Some(table) = found.pop() else {
        return Ok(None);
    };
    let Some(per_orbit) = table
        .table
        .header_value(ORBIT_STATS_KEY)
        .and_then(|v| serde_json::from_str::<Vec<OrbitTableStats>>(v).ok())
    else {
        return Ok(None);
    };
    let jumps = match table.table.header_value("jumps") {
        None | Some("none") => 0,
        Some(v) => v.split("; ").count(),
    };
    let eclipses = eclipses_of(&table.table);
    Ok(Some(ReusedTable {
        table,
        jumps,
        per_orbit,
        eclipses,
    }))
}

/// The eclipses a final table's header lists (empty for tables written before the list).
pub fn eclipses_of(table: &CalTable) -> Vec<EclipseReport> {
    table
        .header_value(ECLIPSES_KEY)
        .and_then(|v| serde_json::from_str::<Vec<EclipseReport>>(v).ok())
        .unwrap_or_default()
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

/// Like [`run_tables`], restricted to `opts.limit`. Memory is bounded by one day of
/// sample times: the archive is read a day at a time, twice (compression, then the
/// deviation check and per-orbit figures); only the housekeeping T_S (10 s cadence)
/// and the dynamic offsets of the span are held whole.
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
    let ModelFit {
        model,
        orbits,
        extra,
        ..
    } = fit_model_in(job, plan, offsets, prior, opts.limit, opts.extra)?;
    // Forced breaks: every jump; a branch switch only where o(t) really steps there
    // (the onset and recovery terms make it nearly continuous; a step the tolerance
    // can absorb costs fewer rows than a break's two).
    let jt: Vec<i64> = model.jumps.iter().map(|j| j.t).collect();
    let breaks: Vec<i64> = model
        .breaks()
        .into_iter()
        .filter(|&tb| {
            if jt.contains(&tb) {
                return true;
            }
            let [a, b] = model.eval(&[tb - 1, tb]);
            let step = (a[1] - a[0]).abs().max((b[1] - b[0]).abs());
            step.is_nan() || step > 0.5 * cfg.compress.tolerance_nt
        })
        .collect();
    let cerr = |e| PipelineError::Compress {
        context: ctx(),
        source: e,
    };
    // Where the table must hold: the runs of low-range samples of the span, from
    // the offsets of each orbit, read from L1 only where no orbit recorded them.
    let runs = low_range_runs(&span_days, offsets, &extra, lim0, lim1)?;
    (opts.progress)(1, 3);
    // The points: every node of o(t) inside a run and the run's ends. o(t) is
    // linear between consecutive nodes, and the table between consecutive points,
    // so the bound at the points holds at every time of every run (tempmodel::grid).
    let mut pt: Vec<i64> = Vec::with_capacity(model.grid.t.len() + 2 * runs.len());
    for r in &runs {
        pt.push(r.first);
        let k = model.grid.range(r.first, r.last);
        pt.extend(
            model.grid.t[k]
                .iter()
                .filter(|&&t| t > r.first && t < r.last),
        );
        if r.last > r.first {
            pt.push(r.last);
        }
    }
    let [o1, o2] = model.eval(&pt);
    let mut comp = compress::Compressor::new(&breaks, &cfg.compress).map_err(cerr)?;
    comp.push(&pt, &o1, &o2).map_err(cerr)?;
    let (knots, _) = comp.finish();
    (opts.progress)(2, 3);
    // The deviation of the table at the points, overall and per orbit, and the
    // eclipse-branch fraction of the low-range samples per orbit.
    let max_dev = compress::max_deviation(&knots, &pt, &o1, &o2);
    // (samples, eclipse samples, max deviation) per orbit.
    let acc: Vec<(u64, u64, f64)> = orbits
        .iter()
        .map(|o| {
            let (a, b) = (o.start_tt2000_ns, o.end_tt2000_ns);
            let i0 = pt.partition_point(|&t| t < a);
            let i1 = pt.partition_point(|&t| t < b);
            let dev = if i1 > i0 {
                compress::max_deviation(&knots, &pt[i0..i1], &o1[i0..i1], &o2[i0..i1])
            } else {
                0.0
            };
            let mut ns = 0;
            let mut ne = 0;
            for r in runs.iter().filter(|r| r.last >= a && r.first < b) {
                ns += r.count_in(a, b);
                // The eclipse branch: between half-light entry and exit of a thermal
                // eclipse (`TempModel::is_eclipse`).
                for e in model.eclipses.iter().filter(|e| e.thermal) {
                    let (e0, e1) = (e.shadow.half_light_entry(), e.shadow.half_light_exit());
                    ne += r.count_in(a.max(e0), b.min(e1));
                }
            }
            (ns, ne, dev)
        })
        .collect();
    (opts.progress)(3, 3);
    if max_dev > cfg.compress.tolerance_nt {
        return Err(cerr(compress::CompressError::Bound {
            dev: max_dev,
            tol: cfg.compress.tolerance_nt,
        }));
    }
    let base = |t: i64| {
        prior
            .row_at(FieldRange::Low, Tt2000(t))
            .or_else(|| prior.rows_of(FieldRange::Low).next())
            .map(|r| r.params)
            .unwrap_or(crate::sensor::CalParams::IDENTITY)
    };
    let mut rows: Vec<CalRow> = knots
        .iter()
        .map(|k| {
            let mut p = base(k.t);
            p.o[0] = k.o[0];
            p.o[1] = k.o[1];
            // The spin-axis coupling the model found, as a correction of dTheta.
            let dth = model.dtheta_correction_deg([p.g[0], p.g[1]]);
            p.dtheta[0] += dth[0];
            p.dtheta[1] += dth[1];
            CalRow {
                valid_from: Tt2000(k.t),
                range: FieldRange::Low,
                params: p,
            }
        })
        .collect();
    rows.extend(prior.rows_of(FieldRange::High).cloned());
    let first = orbits.first().map_or(0, |o| o.number);
    let last = orbits.last().map_or(0, |o| o.number);
    // Per-orbit figures: rows starting in the orbit, the deviation at its samples.
    let per_orbit: Vec<OrbitTableStats> = orbits
        .iter()
        .zip(&acc)
        .map(|(o, &(ns, ne, dev))| OrbitTableStats {
            orbit: o.number,
            rows: knots.iter().filter(|k| o.contains(k.t)).count(),
            max_deviation_nt: dev,
            jumps: model.jumps.iter().filter(|j| o.contains(j.t)).count(),
            eclipse_fraction: if ns > 0 { ne as f64 / ns as f64 } else { 0.0 },
        })
        .collect();
    let stats = serde_json::to_string(&per_orbit)
        .map_err(|e| PipelineError::Plan(format!("{}: per-orbit figures: {e}", ctx())))?;
    let eclipses: Vec<EclipseReport> = model.eclipses.iter().map(EclipseReport::of).collect();
    let ecl_json = serde_json::to_string(&eclipses)
        .map_err(|e| PipelineError::Plan(format!("{}: eclipse list: {e}", ctx())))?;
    // parents, parameters, span, software: the lines that decide reuse; parents
    // where the contract's example has it.
    let mut key = key_lines(parents, plan, opts.limit, cfg);
    let parents_line = key.remove(0);
    let mut header: Vec<(String, String)> = vec![
        ("sc".into(), sc.to_string()),
        ("inst".into(), inst.to_string()),
        ("kind".into(), "final".into()),
        ("offset_interpolation".into(), "linear".into()),
        parents_line,
        (
            "method".into(),
            "temperature model: o^A(T_S) (1 degC bins) plus the lagged eclipse response (eclipses from the ephemeris, cut at the dT_S/dt stretches) and spin-axis coupling on 7-orbit windows, jumps normalised (in-orbit ones placed to a spin), mapped through T_S(t), compressed to connected linear segments".into(),
        ),
        ("orbits".into(), format!("{first}-{last}")),
        ("jumps".into(), jumps_text(&model.jumps)),
        ("max_deviation_nt".into(), format!("{:.6}", max_dev)),
        (ORBIT_STATS_KEY.into(), stats),
        (ECLIPSES_KEY.into(), ecl_json),
    ];
    header.extend(key);
    let (stored, written) = super::dryrun::store_table(job, CalTable { header, rows })?;
    Ok(TablesRun {
        table: stored,
        written,
        model,
        knots,
        per_orbit,
        max_deviation_nt: max_dev,
        eclipses,
    })
}

/// The temperature model of one instrument as the tables stage fits it, with what
/// went into it; [`run_tables_with`] compresses and stores it, `fgmcal plot` draws it.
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

/// Fit the temperature model of the whole archive (stage 3), with its low-range
/// sample times, for the figures.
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
/// end orbits).
fn fit_model_in(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    limit: Option<(i64, i64)>,
    given_extra: Option<&[OrbitOffsets]>,
) -> Result<ModelFit, PipelineError> {
    let (days, sc, inst, cfg) = (job.days, job.sc, job.inst, job.cfg);
    let ctx = || format!("{sc} {inst} temperature model");
    let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
    const DAY_NS: i64 = 86_400_000_000_000;
    // The partial orbits before the first and after the last perigee get their
    // dynamic offsets too, so the model (and its jumps) covers the whole archive.
    let mut all_orbits: Vec<Orbit> = plan.orbits.clone();
    let extra: Vec<OrbitOffsets> = match given_extra {
        Some(x) => x.to_vec(),
        None => partial_orbits(days, plan, limit)?
            .iter()
            .filter_map(|o| orbit_offsets(days, prior, o, cfg, None).ok())
            .map(|run| run.offsets)
            .collect(),
    };
    all_orbits.extend(extra.iter().map(|x| Orbit {
        number: x.orbit,
        start_tt2000_ns: x.orbit_start,
        end_tt2000_ns: x.orbit_end,
    }));
    all_orbits.sort_by_key(|o| o.start_tt2000_ns);
    // Candidate jump times inside orbits: steps of the spin period in the sun pulses,
    // read an orbit at a time.
    let mut candidates = Vec::new();
    for o in &all_orbits {
        let (a, b) = (o.start_tt2000_ns, o.end_tt2000_ns);
        let mut sun = Vec::new();
        for (_, f) in days_in(days, a, b, 0) {
            sun.extend(read_sun(&f.path)?.into_iter().filter(|&t| t >= a && t < b));
        }
        sun.sort_unstable();
        sun.dedup();
        candidates.extend(
            tempmodel::spin::spin_period_steps(
                &sun,
                cfg.tempmodel.spin_step_half,
                cfg.tempmodel.spin_step_min_rel,
            )
            .into_iter()
            .filter(|&t| t > a && t < b),
        );
    }
    let mut samples: Vec<OffsetSample> = offsets
        .iter()
        .chain(extra.iter())
        .flat_map(|o| o.rows.iter())
        .map(|r| OffsetSample {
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
        })
        .collect();
    super::edges::fill_bz(days, prior, &mut samples)?;
    // Housekeeping of the span (and a day around it for the smoothing windows), one
    // sample per time: 10 s cadence, small beside the samples.
    let (mut hk_t, mut hk_v) = (Vec::new(), Vec::new());
    for (date, f) in days_in(days, lim0, lim1, DAY_NS) {
        let (t, v) = read_hk(&f.path)?;
        // As load_span takes them: a neighbour's margin never interleaves a day's own.
        let keep = AuxFilter::new(days, *date, 600_000_000_000);
        for (x, y) in t.into_iter().zip(v) {
            if keep.keep(x) {
                hk_t.push(x);
                hk_v.push(y);
            }
        }
    }
    let mut idx: Vec<usize> = (0..hk_t.len()).collect();
    idx.sort_by_key(|&i| hk_t[i]);
    idx.dedup_by_key(|i| hk_t[*i]);
    let hk_t: Vec<i64> = idx.iter().map(|&i| hk_t[i]).collect();
    let hk_v: Vec<f32> = idx.iter().map(|&i| hk_v[i]).collect();
    drop(idx);
    let orbits = all_orbits;
    // Eclipse edges from the ephemeris; in-orbit jumps placed to a spin, then refitted.
    let (t_first, t_last) = (
        orbits.first().map_or(i64::MAX, |o| o.start_tt2000_ns),
        orbits.last().map_or(i64::MIN, |o| o.end_tt2000_ns),
    );
    let eclipses = super::edges::eclipses_in(days, t_first, t_last, cfg)?;
    let mut inputs = tempmodel::FitInputs {
        candidates: &candidates,
        eclipses: Some(&eclipses),
        placed_jumps: &[],
        tau_s: None,
    };
    let fit = |inputs: &tempmodel::FitInputs| {
        tempmodel::fit_auto(&samples, &hk_t, &hk_v, &orbits, inputs, &cfg.tempmodel).map_err(|e| {
            PipelineError::TempModel {
                context: ctx(),
                source: e,
            }
        })
    };
    let mut model = fit(&inputs)?;
    let placed = super::edges::place_jumps(days, prior, &model, &orbits, cfg)?;
    if !placed.is_empty() {
        inputs.placed_jumps = &placed;
        inputs.tau_s = Some(model.tau_s);
        model = fit(&inputs)?;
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
