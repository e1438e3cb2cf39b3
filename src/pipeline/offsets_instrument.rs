//! Stages 1 and 2 for one instrument: dynamic offsets of every orbit (parallel
//! over orbits) and the preliminary, orbit-constant table.

use super::offsets_orbit::{orbit_offsets, reason_name};
use super::plan::{plan_orbits, OrbitPlan};
use super::{Config, InstrumentJob, PipelineError};
use crate::io::calstore::{StoredTable, TableSet};
use crate::l1::{read_prior, Archive, DayCache};
use crate::prelim;
use crate::products::dynoff::{self, OrbitOffsets};
use crate::provenance::{self, InputRef};
use crate::table::CalTable;
use crate::time::Tt2000;
use crate::types::{FieldRange, Instrument, Spacecraft, TableKind, Version};
use chrono::NaiveDate;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Version of the dynamic-offset product format.
/// The first version of a dynamic-offsets product; a changed one gets the next Z.
pub const OFFSETS_VERSION: Version = Version(1, 0, 0);

/// The final table's parents: the prior, then every orbit's dynamic-offsets
/// product in plan order. `reprocess` and the cluster's tables task both take this
/// list, so their tables record the same inputs.
pub fn table_parents(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    prior_ref: &InputRef,
    orbits: impl IntoIterator<Item = i64>,
) -> Result<Vec<InputRef>, PipelineError> {
    table_parents_planned(out, sc, inst, prior_ref, orbits, None)
}

/// [`table_parents`], where a dry run has planned new versions of some orbits'
/// products: those are named by their planned path, without a hash.
pub fn table_parents_planned(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    prior_ref: &InputRef,
    orbits: impl IntoIterator<Item = i64>,
    dry: Option<&super::dryrun::DryRun>,
) -> Result<Vec<InputRef>, PipelineError> {
    let mut parents = vec![prior_ref.clone()];
    for orbit in orbits {
        if let Some(p) = dry.and_then(|d| d.offsets_of(&format!("{sc}_{inst}"), orbit)) {
            let v = dynoff::version_of(&p).unwrap_or(OFFSETS_VERSION);
            parents.push(super::dryrun::pending_ref(out, &p, &v.to_string()));
            continue;
        }
        let slot = dynoff::slot(out, sc, inst, orbit);
        let (v, p) = slot.newest_live().ok_or_else(|| {
            PipelineError::Plan(format!(
                "{sc} {inst} orbit {orbit}: no dynamic-offsets product {} under {}; run the offsets stage first",
                slot.name(OFFSETS_VERSION),
                slot.dir.display()
            ))
        })?;
        parents.push(
            provenance::input_ref(out, &p, &v.to_string())
                .map_err(|e| crate::io::IoError::io(&p, e))?,
        );
    }
    Ok(parents)
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct OffsetsSummary {
    pub spacecraft: String,
    pub instrument: String,
    pub orbits: usize,
    pub intervals: usize,
    pub good: usize,
    /// Rejected intervals per reason.
    pub rejected: BTreeMap<String, usize>,
    pub files: Vec<PathBuf>,
    /// The preliminary table's blocks used (written now or stored before).
    pub preliminary_tables: Vec<PathBuf>,
    /// Orbit products already up to date (not recomputed).
    pub skipped: usize,
    pub notes: Vec<String>,
}

pub struct OffsetsRun {
    pub plan: OrbitPlan,
    pub orbits: Vec<OrbitOffsets>,
    /// Dynamic offsets of the partial orbits at the span's ends, where
    /// [`OffsetsOptions::partial`] asked for them (no product is written for them;
    /// the tables stage models them).
    pub partial: Vec<OrbitOffsets>,
    pub prior: CalTable,
    pub prior_ref: InputRef,
    pub preliminary: TableSet,
    /// Blocks of the preliminary table written now.
    pub preliminary_written: usize,
    pub prelim_values: Vec<prelim::OrbitConstant>,
    pub summary: OffsetsSummary,
}

/// Options of [`run_offsets_with`].
pub struct OffsetsOptions<'a> {
    /// Keep only the listed orbits.
    pub orbit_filter: Option<&'a [i64]>,
    /// Also the partial orbits at the ends of the span with this sample limit (as
    /// `tables::TablesOptions::limit`), from the same read of L1.
    pub partial: Option<Option<(i64, i64)>>,
    /// (orbits done, orbits total).
    pub progress: &'a (dyn Fn(u64, u64) + Sync),
    /// Plan only (`reprocess --dry-run`).
    pub dry_run: Option<&'a super::dryrun::DryRun>,
    /// The orbit plan of the archive's days, where the caller has it already.
    pub plan: Option<&'a OrbitPlan>,
    /// What the offsets products record of the run (None: this process,
    /// [`crate::provenance::RunContext::of_process`]).
    pub run: Option<&'a crate::provenance::RunContext>,
}

/// Run stages 1–2 for (sc, inst). `orbit_filter` keeps only the listed orbits.
pub fn run_offsets(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
    out: &Path,
    cfg: &Config,
    orbit_filter: Option<&[i64]>,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<OffsetsRun, PipelineError> {
    let opts = OffsetsOptions {
        orbit_filter,
        partial: None,
        progress,
        dry_run: None,
        plan: None,
        run: None,
    };
    run_offsets_with(archive, sc, inst, out, cfg, &opts)
}

/// [`run_offsets`] with [`OffsetsOptions`].
pub fn run_offsets_with(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
    out: &Path,
    cfg: &Config,
    opts: &OffsetsOptions,
) -> Result<OffsetsRun, PipelineError> {
    let (orbit_filter, progress) = (opts.orbit_filter, opts.progress);
    let days = archive.days.get(&(sc, inst)).ok_or_else(|| {
        PipelineError::Plan(format!(
            "no L1 files for {sc} {inst} under {}",
            archive.root.display()
        ))
    })?;
    let (prior, prior_ref) = load_prior(archive, sc, inst)?;
    let mut plan = match opts.plan {
        Some(p) => p.clone(),
        None => plan_orbits(days, cfg)?,
    };
    if let Some(f) = orbit_filter {
        plan.orbits.retain(|o| f.contains(&o.number));
    }
    let parts = match opts.partial {
        Some(limit) => super::tables::partial_orbits(days, &plan, limit)?,
        None => Vec::new(),
    };
    let job = InstrumentJob {
        dry_run: opts.dry_run,
        ..InstrumentJob::new(archive, sc, inst, out, cfg)
    };
    let job = match opts.run {
        Some(run) => job.with_run(run),
        None => job,
    };
    let (orbits, partial, skipped) =
        orbit_offsets_of(&job, &plan.orbits, &parts, &prior, &prior_ref, progress)?;
    let rows: Vec<_> = orbits.iter().flat_map(|o| o.rows.iter().cloned()).collect();
    // A `--from/--to` run stores the blocks of its own days only: the others would
    // get new versions holding the selected orbits' values.
    let limit = opts.partial.flatten();
    let (stored, values, preliminary_written) =
        preliminary_table(&job, &plan, &orbits, &prior, &prior_ref, limit)?;
    let mut summary = OffsetsSummary {
        spacecraft: sc.to_string(),
        instrument: inst.to_string(),
        orbits: orbits.len(),
        intervals: rows.len(),
        good: rows.iter().filter(|r| r.good).count(),
        files: orbits
            .iter()
            .filter_map(|o| dynoff::live_path(out, sc, inst, o.orbit))
            .collect(),
        preliminary_tables: stored.tables.iter().map(|t| t.path.clone()).collect(),
        notes: plan.notes.clone(),
        skipped,
        ..Default::default()
    };
    for r in rows.iter().filter(|r| !r.good) {
        *summary
            .rejected
            .entry(reason_name(r.reason).to_string())
            .or_default() += 1;
    }
    Ok(OffsetsRun {
        plan,
        orbits,
        partial,
        prior,
        prior_ref,
        preliminary: stored,
        preliminary_written,
        prelim_values: values,
        summary,
    })
}

/// The dynamic offsets of the whole orbits `whole` (each written as its product,
/// or read back where that is up to date) and of the partial orbits `parts` (kept
/// in memory), orbits in parallel. Each orbit is independent of the others: an
/// offsets task of `fgmcal plan` runs this on its block of orbits. Returns the
/// whole orbits' offsets in orbit order, the partial ones, and how many products
/// were up to date.
pub fn orbit_offsets_of(
    job: &InstrumentJob,
    whole: &[crate::orbit::Orbit],
    parts: &[crate::orbit::Orbit],
    prior: &CalTable,
    prior_ref: &InputRef,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<(Vec<OrbitOffsets>, Vec<OrbitOffsets>, usize), PipelineError> {
    let (archive, days, sc, inst, out, cfg) =
        (job.archive, job.days, job.sc, job.inst, job.out, job.cfg);
    // Whole orbits (written) and partial ones (kept in memory), in time order so
    // that consecutive ones share their boundary day through the cache.
    let mut jobs: Vec<(&crate::orbit::Orbit, bool)> = whole
        .iter()
        .map(|o| (o, true))
        .chain(parts.iter().map(|o| (o, false)))
        .collect();
    jobs.sort_by_key(|(o, _)| o.start_tt2000_ns);
    let n = jobs.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    let software = provenance::Software::of_run(job.run);
    let parameters = cfg.recorded_parameters();
    // Consecutive orbits share a boundary day: one day per thread, and one more.
    let cache = DayCache::new(rayon::current_num_threads() + 1);
    // (offsets, up to date already, whole orbit); None: a partial orbit that could
    // not be estimated, left out as the tables stage does.
    type Done = Option<(OrbitOffsets, bool, bool)>;
    // One listing of the products' directory for all orbits (each orbit's check
    // looks at its own slot only, which nothing else writes meanwhile).
    let listing = jobs
        .first()
        .map(|(o, _)| crate::io::versions::names_in(&dynoff::slot(out, sc, inst, o.number).dir))
        .unwrap_or_default();
    let results: Vec<Result<Done, PipelineError>> = jobs
        .par_iter()
        .map(|&(o, whole)| {
            let slot = dynoff::slot(out, sc, inst, o.number);
            let r = (|| -> Result<Done, PipelineError> {
                if !whole {
                    return Ok(orbit_offsets(days, prior, o, cfg, Some(&cache))
                        .ok()
                        .map(|run| (run.offsets, false, false)));
                }
                // The L1 files the orbit reads, hashed once.
                let m = 600_000_000_000i64;
                let (Ok(d0), Ok(d1)) = (
                    crate::time::Tt2000(o.start_tt2000_ns - m).utc_date(),
                    crate::time::Tt2000(o.end_tt2000_ns + m).utc_date(),
                ) else {
                    return Err(PipelineError::Plan(format!(
                        "orbit {}: outside the time table",
                        o.number
                    )));
                };
                let inputs: Vec<InputRef> = days
                    .range(d0..=d1)
                    .map(|(_, f)| {
                        provenance::input_ref(&archive.root, &f.path, &f.version.to_string())
                            .map_err(|e| crate::io::IoError::io(&f.path, e))
                    })
                    .collect::<Result<_, _>>()?;
                // What of the prior the orbit uses: its rows over the orbit and margins.
                let prior_rows = crate::io::calcsv::rows_sha256(
                    prior,
                    crate::time::Tt2000(o.start_tt2000_ns - m),
                    crate::time::Tt2000(o.end_tt2000_ns + m),
                )
                .map_err(|e| PipelineError::Plan(format!("orbit {}: prior rows: {e}", o.number)))?;
                let record = serde_json::json!({
                    "schema": provenance::RECORD_SCHEMA,
                    "software": &software,
                    "parameters": &parameters,
                    "inputs": inputs,
                    "prior": &prior_ref,
                    "prior_rows_sha256": prior_rows,
                    "orbits": [o.number],
                });
                // Up to date: the newest live version has the same inputs, prior rows,
                // parameters and software.
                let mut reasons = vec!["no product of this orbit yet".to_string()];
                if let Some((_, live)) = slot.newest_live_in(&listing) {
                    reasons = vec![format!("{} is unreadable", live.display())];
                    if let Ok(old) = dynoff::read(&live) {
                        if let Ok(v) = serde_json::from_str::<serde_json::Value>(&old.provenance) {
                            reasons = super::dryrun::offsets_differences(&v, &record);
                            if reasons.is_empty() {
                                return Ok(Some((old, true, true)));
                            }
                        }
                    }
                }
                let mut off = orbit_offsets(days, prior, o, cfg, Some(&cache))?.offsets;
                off.provenance = record.to_string();
                // A changed product is a new version; the old one moves to superseded/.
                let v = crate::io::versions::next_version(
                    [&slot],
                    OFFSETS_VERSION.0,
                    OFFSETS_VERSION.1,
                );
                if let Some(dry) = job.dry_run {
                    dry.add_offsets(
                        out,
                        &format!("{sc}_{inst}"),
                        o.number,
                        &slot.path(v),
                        reasons,
                    );
                    return Ok(Some((off, false, true)));
                }
                dynoff::write(&slot.path(v), &off)?;
                slot.supersede_all_but(v)?;
                Ok(Some((off, false, true)))
            })();
            progress(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                n,
            );
            r
        })
        .collect();
    let mut orbits = Vec::with_capacity(results.len());
    let mut partial = Vec::new();
    let mut skipped = 0;
    for r in results {
        let Some((o, skip, whole)) = r? else {
            continue;
        };
        if !whole {
            partial.push(o);
            continue;
        }
        skipped += usize::from(skip);
        orbits.push(o);
    }
    Ok((orbits, partial, skipped))
}

/// The prior calibration of (sc, inst) and its reference for provenance.
pub fn load_prior(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
) -> Result<(CalTable, InputRef), PipelineError> {
    let prior_file = archive.priors.get(&(sc, inst)).ok_or_else(|| {
        PipelineError::Plan(format!(
            "no prior calibration for {sc} {inst}: expected {}/{sc}/{inst}/cal/{sc}_{inst}_prior_cal_v<X>.<Y>.<Z>.csv",
            archive.root.display()
        ))
    })?;
    let prior = read_prior(&prior_file.path)?;
    let prior_ref = provenance::input_ref(
        &archive.root,
        &prior_file.path,
        &prior_file.version.to_string(),
    )
    .map_err(|e| crate::io::IoError::io(&prior_file.path, e))?;
    Ok((prior, prior_ref))
}

/// Store the preliminary (orbit-constant) table of the orbits of `plan` from their
/// dynamic offsets `orbits` (in orbit order), in the final table's blocks of days
/// (`tables::block_of`), each block its own file and versions. The same
/// table whether the offsets are in memory (`reprocess`) or read back from their
/// products (the tables tasks of `fgmcal plan`, a block each: [`preliminary_block`]).
/// With `limit` (a `--from/--to` run), only the blocks of the days it reaches, as
/// the final table's (`tables::table_blocks`).
pub fn preliminary_table(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    orbits: &[OrbitOffsets],
    prior: &CalTable,
    prior_ref: &InputRef,
    limit: Option<(i64, i64)>,
) -> Result<(TableSet, Vec<prelim::OrbitConstant>, usize), PipelineError> {
    let (days, cfg) = (job.days, job.cfg);
    let rows: Vec<_> = orbits.iter().flat_map(|o| o.rows.iter().cloned()).collect();
    let values = prelim::orbit_constant(
        &prelim_starts(job, plan),
        &rows,
        prior_o(prior),
        &cfg.prelim,
    );
    let whole = prelim::table(prior, &values, prelim_header(job, prior_ref, &values));
    let blocks = super::tables::table_blocks(days.keys(), limit, cfg)?;
    let mut tables = Vec::with_capacity(blocks.len());
    let mut written = 0;
    for block in blocks {
        let (stored, new) = store_preliminary_block(job, &whole, &values, block)?;
        written += usize::from(new);
        tables.push(stored);
    }
    Ok((TableSet { tables }, values, written))
}

/// One block of the preliminary table (its first day and [start, end), as
/// `tables::table_blocks` gives it), stored alone: the file
/// [`preliminary_table`] stores for it. An orbit's
/// value takes the orbits before it only back to the last with a mean of its own
/// (`prelim::orbit_constant`), so the offsets read (`offsets_of`, by orbit) are those
/// of the orbits whose values the block holds and of the orbits before them back
/// to that one.
pub fn preliminary_block(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    offsets_of: &dyn Fn(i64) -> Result<OrbitOffsets, PipelineError>,
    prior: &CalTable,
    prior_ref: &InputRef,
    block: (NaiveDate, i64, i64),
) -> Result<(StoredTable, bool), PipelineError> {
    let cfg = job.cfg;
    let (_, start, end) = block;
    let starts = prelim_starts(job, plan);
    let po = prior_o(prior);
    let held: Vec<usize> = (0..starts.len())
        .filter(|&i| {
            let next = starts.get(i + 1).map_or(i64::MAX, |w| w.1);
            starts[i].1 < end && next > start
        })
        .collect();
    let values = match (held.first(), held.last()) {
        (Some(&a), Some(&z)) => {
            let mut read = Vec::new();
            let mut j0 = a;
            loop {
                let o = offsets_of(starts[j0].0)?;
                let own = prelim::orbit_constant(&starts[j0..=j0], &o.rows, po, &cfg.prelim)
                    .first()
                    .is_some_and(|v| v.source == prelim::Source::Own);
                read.push(o);
                if own || j0 == 0 {
                    break;
                }
                j0 -= 1;
            }
            read.reverse();
            for &(orbit, _) in &starts[a + 1..=z] {
                read.push(offsets_of(orbit)?);
            }
            let rows: Vec<_> = read.iter().flat_map(|o| o.rows.iter().cloned()).collect();
            prelim::orbit_constant(&starts[j0..=z], &rows, po, &cfg.prelim)
        }
        _ => Vec::new(),
    };
    let whole = prelim::table(prior, &values, prelim_header(job, prior_ref, &values));
    store_preliminary_block(job, &whole, &values, block)
}

/// Each orbit of `plan` with its start; the first holds from the start of the
/// archive's data, before the first perigee.
fn prelim_starts(job: &InstrumentJob, plan: &OrbitPlan) -> Vec<(i64, i64)> {
    let mut starts: Vec<(i64, i64)> = plan
        .orbits
        .iter()
        .map(|o| (o.number, o.start_tt2000_ns))
        .collect();
    if let (Some(first), Some(d)) = (starts.first_mut(), job.days.keys().next()) {
        if let Ok(t) = crate::time::Tt2000::from_date(*d) {
            first.1 = first.1.min(t.0);
        }
    }
    starts
}

/// The prior's offsets, which orbits without a value of their own take.
fn prior_o(prior: &CalTable) -> [f64; 2] {
    prior
        .rows_of(crate::types::FieldRange::Low)
        .next()
        .map_or([0.0; 2], |r| [r.params.o[0], r.params.o[1]])
}

/// The header of the preliminary table of `values`.
fn prelim_header(
    job: &InstrumentJob,
    prior_ref: &InputRef,
    values: &[prelim::OrbitConstant],
) -> Vec<(String, String)> {
    let (sc, inst, cfg) = (job.sc, job.inst, job.cfg);
    vec![
        ("sc".into(), sc.to_string()),
        ("inst".into(), inst.to_string()),
        ("kind".into(), TableKind::Preliminary.as_str().into()),
        ("offset_interpolation".into(), "step".into()),
        ("parents".into(), format!("{} sha256:{}", prior_ref.path, prior_ref.sha256)),
        (
            "method".into(),
            "orbit-constant: mean of the good dynamic offsets in the ROI, previous orbit where fewer than min_intervals".into(),
        ),
        ("parameters".into(), serde_json::json!({ "prelim": cfg.prelim, "roi_min_re": cfg.orbit.roi_min_re }).to_string()),
        ("orbits".into(), crate::orbit::orbit_list(&values.iter().map(|v| v.orbit).collect::<Vec<_>>())),
        ("software".into(), format!("fgmcal {} {}", env!("CARGO_PKG_VERSION"), env!("FGMCAL_SOURCE_REVISION"))),
    ]
}

/// Store one block of `whole`, the preliminary table of `values` (consecutive
/// orbits, holding every one whose value the block holds): its rows and the orbits
/// they hold.
fn store_preliminary_block(
    job: &InstrumentJob,
    whole: &CalTable,
    values: &[prelim::OrbitConstant],
    (first_day, start, end): (NaiveDate, i64, i64),
) -> Result<(StoredTable, bool), PipelineError> {
    let (sc, inst) = (job.sc, job.inst);
    let (t0, t1) = (Tt2000(start), Tt2000(end));
    let mut rows = whole.block_rows(FieldRange::Low, t0, t1);
    rows.extend(whole.block_rows(FieldRange::High, t0, t1));
    // The orbits whose values the block's rows hold.
    let held: Vec<i64> = values
        .iter()
        .enumerate()
        .filter(|(i, v)| {
            let next = values.get(i + 1).map_or(i64::MAX, |w| w.start);
            v.start < end && next > start
        })
        .map(|(_, v)| v.orbit)
        .collect();
    let mut header = whole.header.clone();
    for (k, v) in &mut header {
        if k == "orbits" {
            *v = crate::orbit::orbit_list(&held);
        }
    }
    let range = crate::io::calstore::format_range(start, end)
        .map_err(|e| PipelineError::Plan(format!("{sc} {inst} preliminary table: {e}")))?;
    let at = header
        .iter()
        .position(|(k, _)| k == "method")
        .map_or(header.len(), |i| i + 1);
    header.insert(at, (crate::io::calstore::RANGE_KEY.into(), range));
    super::dryrun::store_table(job, first_day, CalTable { header, rows })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::l1::DayFile;
    use crate::offsets::IntervalRow;
    use crate::sensor::CalParams;
    use crate::table::CalRow;

    const H: i64 = 3_600_000_000_000;

    fn offsets(orbit: i64, start: i64, good: usize, o: f64) -> OrbitOffsets {
        let row = |i: usize| IntervalRow {
            t_center: start + i as i64 * H,
            t_start: start + i as i64 * H,
            t_end: start + i as i64 * H + H / 2,
            o: [o + i as f64 * 1e-3, -o],
            sigma: [0.01; 2],
            good: true,
            reason: 0,
            temp_sensor: 20.0,
            dtemp_dt: 0.0,
            orbit,
            roi: true,
            range: 0,
            n_samples: 100,
            n_spins: 10,
            harmonics: None,
        };
        OrbitOffsets {
            spacecraft: Spacecraft::ALL[0],
            instrument: Instrument::Afg,
            orbit,
            orbit_start: start,
            orbit_end: start + 20 * H,
            reason_codes: String::new(),
            provenance: String::new(),
            rows: (0..good).map(row).collect(),
            low_runs: None,
        }
    }

    fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
        std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .map(|e| {
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect()
    }

    /// Each block of the preliminary table stored alone is the file the whole table
    /// stores for it, where orbits without a mean of their own take a value from
    /// before the block; only the orbits back to the last own mean are read.
    #[test]
    fn a_preliminary_block_alone_is_the_whole_tables_block() {
        let (sc, inst) = (Spacecraft::ALL[0], Instrument::Afg);
        let d0 = NaiveDate::from_ymd_opt(2016, 7, 1).unwrap();
        let mut archive = Archive::default();
        let days: BTreeMap<NaiveDate, DayFile> = (0..7)
            .map(|i| {
                let d = d0 + chrono::Days::new(i);
                let f = DayFile {
                    path: PathBuf::from(format!("unused_{i}.nc")),
                    version: Version(1, 0, 0),
                };
                (d, f)
            })
            .collect();
        archive.days.insert((sc, inst), days);
        let t0 = Tt2000::from_date(d0).unwrap().0;
        // Orbits of 20 h from 06:00; orbits 3, 4 and 5 have too few good intervals.
        let good = [8, 6, 7, 1, 0, 2, 9, 6];
        let plan = OrbitPlan {
            orbits: (0..good.len() as i64)
                .map(|i| crate::types::Orbit {
                    number: 100 + i,
                    start_tt2000_ns: t0 + 6 * H + i * 20 * H,
                    end_tt2000_ns: t0 + 6 * H + (i + 1) * 20 * H,
                })
                .collect(),
            perigees: Vec::new(),
            notes: Vec::new(),
        };
        let offs: Vec<OrbitOffsets> = plan
            .orbits
            .iter()
            .zip(good)
            .map(|(o, g)| offsets(o.number, o.start_tt2000_ns, g, 0.1 * o.number as f64))
            .collect();
        let prior = CalTable {
            header: vec![],
            rows: vec![
                CalRow {
                    valid_from: Tt2000(t0 - 86_400 * 1_000_000_000),
                    range: FieldRange::Low,
                    params: CalParams::IDENTITY,
                    sigma: None,
                },
                CalRow {
                    valid_from: Tt2000(t0 - 86_400 * 1_000_000_000),
                    range: FieldRange::High,
                    params: CalParams::IDENTITY,
                    sigma: None,
                },
            ],
        };
        let prior_ref = InputRef {
            path: "mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv".into(),
            size: 1,
            sha256: "ab".into(),
            data_version: "1.0.0".into(),
        };
        let cfg = Config::default();
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let job = |out| InstrumentJob::new(&archive, sc, inst, out, &cfg);
        let (set, values, written) =
            preliminary_table(&job(a.path()), &plan, &offs, &prior, &prior_ref, None).unwrap();
        assert_eq!(written, 4);
        assert_eq!(set.tables.len(), 4);
        assert!(values[3..6]
            .iter()
            .all(|v| v.source == prelim::Source::PreviousOrbit && v.o == values[2].o));
        let read = std::sync::Mutex::new(Vec::new());
        let of = |n: i64| {
            read.lock().unwrap().push(n);
            Ok(offs[(n - 100) as usize].clone())
        };
        let blocks =
            crate::pipeline::tables::table_blocks(job(b.path()).days.keys(), None, &cfg).unwrap();
        for (k, block) in blocks.iter().enumerate() {
            read.lock().unwrap().clear();
            let (t, new) =
                preliminary_block(&job(b.path()), &plan, &of, &prior, &prior_ref, *block).unwrap();
            assert!(new);
            assert_eq!(t.path.file_name(), set.tables[k].path.file_name());
            let mut r = read.lock().unwrap().clone();
            r.sort_unstable();
            if block.0 == NaiveDate::from_ymd_opt(2016, 7, 4).unwrap() {
                // Orbits 103-105 are in force there: read back to 102, the last own mean.
                assert_eq!(r, vec![102, 103, 104, 105]);
            }
        }
        let dir = |p: &Path| crate::io::calstore::cal_dir(p, sc, inst);
        let (fa, fb) = (files(&dir(a.path())), files(&dir(b.path())));
        assert_eq!(fa.len(), 4);
        assert_eq!(fa, fb);
    }
}
