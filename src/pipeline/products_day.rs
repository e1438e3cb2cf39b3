//! Products: one UTC day of one instrument calibrated with a table, written as
//! L2pre or L2 in every configured format, with its provenance embedded.

use super::{Config, InstrumentJob, PipelineError};
use crate::calibrate::{self, CalibrateInput};
use crate::io::calcsv;
use crate::io::calstore::StoredTable;
use crate::io::dataset::{self, Format};
use crate::io::versions::{self, Slot};
use crate::l1::{load_span, L1Span};
use crate::products::{self, quicklook, DayData, Level, ProductId, ProductMeta};
use crate::provenance::{self, InputRef, Record, TableRef};
use crate::table::TableEval;
use crate::tempmodel::thermal;
use crate::time::Tt2000;
use crate::types::Version;
use chrono::NaiveDate;
use std::path::{Path, PathBuf};

/// X of the products' X.Y.Z: the product format generation.
pub const PRODUCT_FORMAT: u32 = 1;

/// What a product was made from, beyond the L1 days.
pub struct ProductInputs<'a> {
    pub l1_root: &'a Path,
    pub table: &'a StoredTable,
    /// The table's own parents (the prior, the dynamic-offset products).
    pub table_parents: Vec<InputRef>,
    /// Orbits overlapping the day.
    pub orbits: Vec<i64>,
    /// Their (number, start, end), in time order: the flag counts per orbit.
    pub orbit_spans: Vec<(i64, i64, i64)>,
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DayProduct {
    pub date: NaiveDate,
    pub files: Vec<PathBuf>,
    /// Up to date already: nothing was written.
    pub skipped: bool,
    /// Records written.
    pub samples: usize,
    pub flagged: usize,
    /// Field samples in the day's L1 file, and those of them left out (outside the day).
    pub read: usize,
    pub dropped_outside: usize,
    pub flags: crate::calibrate::FlagCounts,
    /// A whole ROI pass of the day (at least an hour of it) has every sample with data
    /// flagged uncertain (bit 12): the day is written, but its calibration there is not
    /// final quality.
    #[serde(default)]
    pub uncertain_roi_pass: bool,
    /// What only the whole span shows (files that disagree at a day boundary).
    pub warnings: Vec<crate::l1::L1Warning>,
    pub record: Record,
    /// The samples written per orbit, flagged and uncertain (the run report).
    #[serde(default)]
    pub orbit_flags: Vec<crate::products::quicklook::OrbitFlags>,
    /// |B| of an L2pre day written, for the run report's figures (in the process
    /// that wrote it, where [`super::InstrumentJob::envelopes`] asks for it).
    #[serde(skip)]
    pub bmag: Option<std::sync::Arc<crate::products::quicklook::BEnvelope>>,
}

impl DayProduct {
    /// A day's product that this run does not write: up to date (skipped), or
    /// planned by a dry run.
    fn unwritten(date: NaiveDate, plan: &LevelPlan, record: Record) -> DayProduct {
        DayProduct {
            date,
            files: plan.targets.clone(),
            skipped: plan.up_to_date.is_some(),
            samples: 0,
            flagged: 0,
            read: 0,
            dropped_outside: 0,
            flags: Default::default(),
            uncertain_roi_pass: false,
            warnings: vec![],
            record,
            orbit_flags: Vec::new(),
            bmag: None,
        }
    }
}

/// Interpolate a series linearly onto `t` (NaN outside or across a gap > max_gap).
fn interp(ts: &[i64], v: &[f32], t: &[i64], max_gap: i64) -> Vec<f32> {
    let mut k = 0usize;
    t.iter()
        .map(|&x| {
            while k + 1 < ts.len() && ts[k + 1] <= x {
                k += 1;
            }
            if ts.is_empty() || x < ts[0] || k + 1 >= ts.len() {
                return if ts.last() == Some(&x) {
                    v[ts.len() - 1]
                } else {
                    f32::NAN
                };
            }
            let (a, b) = (ts[k], ts[k + 1]);
            if b - a > max_gap {
                return f32::NAN;
            }
            let w = (x - a) as f64 / (b - a) as f64;
            (v[k] as f64 * (1.0 - w) + v[k + 1] as f64 * w) as f32
        })
        .collect()
}

/// Sample rate in force at each sample (the actual cadence, 8 or 16 S/s in survey).
fn mode_of(epoch: &[i64]) -> Vec<f32> {
    let n = epoch.len();
    (0..n)
        .map(|i| {
            // The shorter spacing to a neighbour: a gap does not lower the rate.
            let before = (i > 0).then(|| epoch[i] - epoch[i - 1]);
            let after = (i + 1 < n).then(|| epoch[i + 1] - epoch[i]);
            match (before, after) {
                (Some(a), Some(b)) => 1e9 / a.min(b) as f64,
                (Some(a), None) | (None, Some(a)) => 1e9 / a as f64,
                (None, None) => f64::NAN,
            }
        })
        .map(|r| ((r * 1000.0).round() / 1000.0) as f32)
        .collect()
}

fn fill_nan(v: &mut [[f32; 4]]) {
    for x in v.iter_mut().flatten() {
        if !x.is_finite() {
            *x = -1e31;
        }
    }
}

/// Calibrate one day and write its product in every format of `cfg`.
pub fn day_product(
    job: &InstrumentJob,
    date: NaiveDate,
    level: Level,
    inputs: &ProductInputs,
) -> Result<Option<DayProduct>, PipelineError> {
    let mut v = day_products(job, date, &[(level, inputs)])?;
    Ok(v.pop().flatten())
}

/// What one level of one day needs: its id, its L1 inputs, its target files and,
/// where they are all up to date, their record.
struct LevelPlan {
    id: ProductId,
    targets: Vec<PathBuf>,
    up_to_date: Option<Record>,
    /// The formats to write (those of `targets` not yet there at this version).
    todo: Vec<Format>,
    /// SHA-256 of the table rows that cover the day.
    rows_sha256: String,
    /// Why the files are made (dry runs only).
    reasons: Vec<String>,
}

/// The version slots of one product, one per format of `cfg`.
fn slots(out: &Path, cfg: &Config, id: &ProductId) -> Vec<(Format, Slot)> {
    cfg.products
        .formats
        .iter()
        .map(|f| (*f, Slot::new(out, &id.dir(out), &id.stem(), f.ext())))
        .collect()
}

/// Which version of one product a run writes, and in which formats. The newest
/// live version whose files say they are up to date is kept, and a format missing
/// at it (a killed run, a format newly asked for) is added at that version. Anything
/// else gets the next free version: a version once written is never changed.
#[allow(clippy::too_many_arguments)]
fn plan_level(
    job: &InstrumentJob,
    (level, date): (Level, NaiveDate),
    inputs: &ProductInputs,
    (t0, t1): (Tt2000, Tt2000),
    l1_inputs: &[InputRef],
    parameters: &serde_json::Value,
    software: &provenance::Software,
) -> Result<LevelPlan, PipelineError> {
    let (out, cfg, sc, inst) = (job.out, job.cfg, job.sc, job.inst);
    let dry = job.dry_run.is_some();
    let table = inputs.table;
    let rows_sha256 = calcsv::rows_sha256(&table.table, t0, t1)
        .map_err(|e| PipelineError::Plan(format!("{sc} {inst} {date}: table rows: {e}")))?;
    let mut id = ProductId {
        spacecraft: sc,
        instrument: inst,
        level,
        date,
        version: Version(PRODUCT_FORMAT, table.version.1, 0),
    };
    let slots = slots(out, cfg, &id);
    let key = super::dryrun::ProductKey {
        inputs: l1_inputs,
        parameters,
        software,
        orbits: &inputs.orbits,
        rows_sha256: &rows_sha256,
        table_version: table.version.to_string(),
    };
    let record_of = |p: &Path| -> Option<Record> {
        serde_json::from_str(&dataset::read_global_text(p, "fgmcal_provenance")?).ok()
    };
    // Up to date: the same inputs, the same rows for the day, parameters, software
    // and orbits. A damaged file (CDF checksum) is never up to date. A file that
    // this software wrote and that has not changed since is whole: its record is
    // the catalogue's, and neither decoded nor checksummed again.
    let current = |p: &Path| -> Option<Record> {
        let r = match job.known.and_then(|k| k.record(out, p)) {
            Some(text) => serde_json::from_str(text).ok()?,
            None => {
                if !p.exists() || !dataset::intact(p) {
                    return None;
                }
                record_of(p)?
            }
        };
        key.differences(&r).is_empty().then_some(r)
    };
    let mut live: Vec<Version> = slots
        .iter()
        .flat_map(|(_, s)| s.live().into_iter().map(|(v, _)| v))
        .collect();
    live.sort_unstable_by(|a, b| b.cmp(a));
    live.dedup();
    // Only the newest live version can be kept: an older one was superseded.
    let mut keep: Option<(Version, Record, Vec<Format>)> = None;
    if let Some(v) = live.into_iter().find(|v| v.0 == PRODUCT_FORMAT) {
        let mut rec = None;
        let mut missing = Vec::new();
        let mut bad = false;
        for (f, s) in &slots {
            let p = s.path(v);
            match current(&p) {
                Some(r) => rec = rec.or(Some(r)),
                None if p.exists() => bad = true,
                None => missing.push(*f),
            }
        }
        if let (Some(r), false) = (rec, bad) {
            keep = Some((v, r, missing));
        }
    }
    let keep_version = keep.is_some();
    let (up_to_date, todo) = match keep {
        Some((v, r, missing)) => {
            id.version = v;
            (missing.is_empty().then_some(r), missing)
        }
        None => {
            id.version = versions::next_version(
                slots.iter().map(|(_, s)| s),
                PRODUCT_FORMAT,
                table.version.1,
            );
            (None, slots.iter().map(|(f, _)| *f).collect())
        }
    };
    let targets = slots.iter().map(|(_, s)| s.path(id.version)).collect();
    let mut reasons = Vec::new();
    if dry && up_to_date.is_none() {
        reasons = if keep_version {
            vec![format!("format missing at v{}", id.version)]
        } else {
            // The newest live version's record, of whichever format has one.
            let old = slots
                .iter()
                .filter_map(|(_, s)| s.newest_live())
                .max_by_key(|(v, _)| *v)
                .and_then(|(_, p)| record_of(&p));
            key.reasons(old.as_ref())
        };
    }
    Ok(LevelPlan {
        id,
        targets,
        up_to_date,
        todo,
        rows_sha256,
        reasons,
    })
}

/// The products of one day at several levels (L2pre and L2) from one read of the
/// L1 span: the despin, attitude and frame rotations are computed once and each
/// level differs only in its table (`calibrate::calibrate_many`). Each level's
/// files equal those [`day_product`] writes for it alone. None where the day has
/// no L1 file.
pub fn day_products(
    job: &InstrumentJob,
    date: NaiveDate,
    levels: &[(Level, &ProductInputs)],
) -> Result<Vec<Option<DayProduct>>, PipelineError> {
    let (days, sc, inst, cfg) = (job.days, job.sc, job.inst, job.cfg);
    let ctx = || format!("{sc} {inst} {date}");
    let (Ok(t0), Some(Ok(t1))) = (
        Tt2000::from_date(date),
        date.succ_opt().map(Tt2000::from_date),
    ) else {
        return Err(PipelineError::Plan(format!(
            "{}: date outside the time table",
            ctx()
        )));
    };
    if !days.contains_key(&date) {
        return Ok(levels.iter().map(|_| None).collect());
    }
    // The L1 files the day reads (its neighbours lend their aux margins), hashed once.
    let margin = 600_000_000_000i64;
    let (d0, d1) = (
        Tt2000(t0.0 - margin).utc_date().unwrap_or(date),
        Tt2000(t1.0 + margin).utc_date().unwrap_or(date),
    );
    let Some(l1_root) = levels.first().map(|l| l.1.l1_root) else {
        return Ok(Vec::new());
    };
    let l1_inputs: Vec<InputRef> = days
        .range(d0..=d1)
        .map(|(_, f)| {
            provenance::input_ref(l1_root, &f.path, &f.version.to_string())
                .map_err(|e| crate::io::IoError::io(&f.path, e))
        })
        .collect::<Result<_, _>>()?;
    let parameters = cfg.recorded_parameters();
    let software = provenance::Software::of_run(job.run);
    let plans: Vec<LevelPlan> = levels
        .iter()
        .map(|&(level, inputs)| {
            plan_level(
                job,
                (level, date),
                inputs,
                (t0, t1),
                &l1_inputs,
                &parameters,
                &software,
            )
        })
        .collect::<Result<_, _>>()?;
    let day = DayInputs {
        job,
        date,
        l1_inputs,
        parameters,
        software,
    };
    // A dry run stops at the plan: the files each level would write, and why.
    if let Some(dry) = job.dry_run {
        return Ok(day.dry_run(dry, &plans));
    }
    let mut result: Vec<Option<DayProduct>> = plans
        .iter()
        .map(|p| {
            p.up_to_date
                .as_ref()
                .map(|r| DayProduct::unwritten(date, p, r.clone()))
        })
        .collect();
    let todo: Vec<usize> = (0..plans.len())
        .filter(|&k| plans[k].up_to_date.is_none())
        .collect();
    if todo.is_empty() {
        return Ok(result);
    }
    let span: L1Span = load_span(days, t0, t1, 600.0)?;
    let evals: Vec<TableEval> = todo
        .iter()
        .map(|&k| {
            TableEval::new(&levels[k].1.table.table).map_err(|e| PipelineError::Table {
                context: format!("{} {}", ctx(), levels[k].0.as_str()),
                source: e,
            })
        })
        .collect::<Result<_, _>>()?;
    let eval_refs: Vec<&TableEval> = evals.iter().collect();
    let frames = calibrate::calibrate_many(&calibrate_input(&span), &eval_refs, &cfg.calibrate)
        .map_err(|e| PipelineError::Plan(format!("{}: calibration: {e}", ctx())))?;
    drop(evals);
    let (shared, roi) = shared_data(&span, (t0, t1), cfg, &ctx)?;
    let mut shared = Some(shared);
    let n_todo = todo.len();
    for (j, (k, f)) in todo.into_iter().zip(frames).enumerate() {
        // The last level takes the shared arrays, the others a copy.
        let base = if j + 1 == n_todo {
            shared.take().unwrap_or_default()
        } else {
            shared.clone().unwrap_or_default()
        };
        let level = day
            .level_product(&plans[k], levels[k], f, base, &span, &roi)
            .map_err(|e| match e {
                PipelineError::Plan(m) => {
                    PipelineError::Plan(format!("{} {}: {m}", ctx(), levels[k].0.as_str()))
                }
                e => e,
            })?;
        result[k] = Some(level);
    }
    Ok(result)
}

/// What every level of one day's products records: the day, its L1 inputs, the
/// parameters and the software.
struct DayInputs<'a> {
    job: &'a InstrumentJob<'a>,
    date: NaiveDate,
    l1_inputs: Vec<InputRef>,
    parameters: serde_json::Value,
    software: provenance::Software,
}

impl DayInputs<'_> {
    /// A dry run's products: each level's files handed to the plan with its reasons,
    /// none written.
    fn dry_run(&self, dry: &super::dryrun::DryRun, plans: &[LevelPlan]) -> Vec<Option<DayProduct>> {
        let out = self.job.out;
        plans
            .iter()
            .map(|p| {
                if p.up_to_date.is_none() {
                    for f in &p.todo {
                        let path = p.id.path(out, f.ext());
                        dry.add(out, &path, p.id.level.as_str(), p.reasons.clone());
                    }
                }
                Some(DayProduct::unwritten(
                    self.date,
                    p,
                    p.up_to_date.clone().unwrap_or_else(|| Record {
                        schema: provenance::RECORD_SCHEMA.into(),
                        software: self.software.clone(),
                        parameters: self.parameters.clone(),
                        inputs: self.l1_inputs.clone(),
                        tables: vec![],
                        prior: None,
                        orbits: vec![],
                        generation_time: String::new(),
                        data_sha256: String::new(),
                    }),
                ))
            })
            .collect()
    }

    /// One level's product written from its frames `f` over the shared arrays
    /// `base`, with its flag counts and (L2pre, where asked) its |B| envelope.
    fn level_product(
        &self,
        plan: &LevelPlan,
        (level, inputs): (Level, &ProductInputs),
        mut f: calibrate::Frames,
        base: DayData,
        span: &L1Span,
        roi: &[bool],
    ) -> Result<DayProduct, PipelineError> {
        let job = self.job;
        for v in [&mut f.bcs, &mut f.dmpa, &mut f.gse, &mut f.gsm] {
            fill_nan(v);
        }
        let samples = span.epoch.len();
        let flagged = f.flags.iter().filter(|&&x| x != 0).count();
        let flags = f.counts;
        let uncertain_roi_pass =
            flags.uncertain > 0 && roi_pass_uncertain(&span.epoch, &f.flags, roi);
        let orbit_flags = quicklook::orbit_flags(
            &span.epoch,
            &f.flags,
            &inputs.orbit_spans,
            calibrate::flag::UNCERTAIN,
        );
        let bmag = (level == Level::L2pre && job.envelopes).then(|| {
            let mut e = quicklook::BEnvelope::of(
                &span.epoch,
                f.dmpa.iter().map(|v| v[3]),
                &span.range,
                &f.flags,
                calibrate::flag::FILL,
            );
            e.table_version = Some(inputs.table.version.to_string());
            std::sync::Arc::new(e)
        });
        let data = DayData {
            b_gse: f.gse,
            b_gsm: f.gsm,
            b_dmpa: f.dmpa,
            b_bcs: f.bcs,
            flag: f.flags,
            ..base
        };
        let record = write_level(
            plan,
            data,
            inputs,
            &self.l1_inputs,
            &self.parameters,
            (&self.software, job.run),
            job.out,
            job.cfg,
        )?;
        Ok(DayProduct {
            date: self.date,
            files: plan.targets.clone(),
            skipped: false,
            samples,
            flagged,
            read: span.own_samples,
            dropped_outside: span.dropped_outside,
            flags,
            uncertain_roi_pass,
            warnings: span
                .warnings
                .iter()
                .filter(|w| w.rule == crate::l1::WarnRule::NeighbourMismatch)
                .cloned()
                .collect(),
            record,
            orbit_flags,
            bmag,
        })
    }
}

/// What every level of a day shares: the ephemeris records of the day itself, the
/// temperatures, the sample rate; and per sample whether it lies in the ROI.
fn shared_data(
    span: &L1Span,
    (t0, t1): (Tt2000, Tt2000),
    cfg: &Config,
    ctx: &dyn Fn() -> String,
) -> Result<(DayData, Vec<bool>), PipelineError> {
    let s0 = span.state_epoch.partition_point(|&t| t < t0.0);
    let s1 = span.state_epoch.partition_point(|&t| t < t1.0);
    let pos = calibrate::positions(&span.state_epoch[s0..s1], &span.pos_gse[s0..s1])
        .map_err(|e| PipelineError::Plan(format!("{}: positions: {e}", ctx())))?;
    let therm = thermal::smooth(&span.hk_epoch, &span.temp_sensor, &cfg.tempmodel.thermal)
        .map_err(|e| PipelineError::Thermal {
            context: ctx(),
            source: e,
        })?;
    let stemp: Vec<f32> = therm
        .eval(&span.epoch)
        .0
        .iter()
        .map(|&x| x as f32)
        .map(|x| if x.is_finite() { x } else { -1e31 })
        .collect();
    let etemp: Vec<f32> = interp(
        &span.hk_epoch,
        &span.temp_electronics,
        &span.epoch,
        (cfg.tempmodel.thermal.max_gap_s * 1e9) as i64,
    )
    .into_iter()
    .map(|x| if x.is_finite() { x } else { -1e31 })
    .collect();
    let mode = mode_of(&span.epoch);
    let state_epoch = span.state_epoch[s0..s1].to_vec();
    let roi = roi_of(&span.epoch, &state_epoch, &pos.r_gse, cfg.orbit.roi_min_re);
    let rdelta = {
        let mut d: Vec<i64> = state_epoch.windows(2).map(|w| w[1] - w[0]).collect();
        d.sort_unstable();
        d.get(d.len() / 2).map_or(15.0, |&x| x as f32 * 0.5e-9)
    };
    let shared = DayData {
        hirange: span.range.clone(),
        bdeltahalf: mode
            .iter()
            .map(|&m| if m > 0.0 { 0.5 / m } else { -1e31 })
            .collect(),
        stemp,
        etemp,
        mode,
        r_gse: pos.r_gse,
        r_gsm: pos.r_gsm,
        rdeltahalf: vec![rdelta; state_epoch.len()],
        epoch_state: state_epoch,
        epoch: span.epoch.clone(),
        ..Default::default()
    };
    Ok((shared, roi))
}

/// Per sample, whether it lies in the ROI (r ≥ `roi_min_re`, from the last ephemeris
/// record at or before it; |r| in km is the positions' last column).
fn roi_of(epoch: &[i64], state_epoch: &[i64], r: &[[f32; 4]], roi_min_re: f64) -> Vec<bool> {
    epoch
        .iter()
        .map(|&t| {
            let k = state_epoch.partition_point(|&x| x <= t).saturating_sub(1);
            r.get(k)
                .is_some_and(|p| f64::from(p[3]) / crate::orbit::EARTH_RADIUS_KM >= roi_min_re)
        })
        .collect()
}

/// Whether an ROI pass of the day (a run of ROI samples at least an hour long within
/// the day) has every sample that holds data flagged uncertain, and some do.
fn roi_pass_uncertain(epoch: &[i64], flags: &[u32], roi: &[bool]) -> bool {
    const MIN_PASS_NS: i64 = 3_600_000_000_000;
    let whole = |r: (i64, i64, bool, bool)| r.2 && r.3 && r.1 - r.0 >= MIN_PASS_NS;
    // (start, end, every data sample uncertain, any is) of the current ROI run.
    let mut run: Option<(i64, i64, bool, bool)> = None;
    for ((&t, &f), &inside) in epoch.iter().zip(flags).zip(roi) {
        if inside {
            let r = run.get_or_insert((t, t, true, false));
            r.1 = t;
            if f & calibrate::flag::FILL == 0 {
                let unc = f & calibrate::flag::UNCERTAIN != 0;
                r.2 &= unc;
                r.3 |= unc;
            }
        } else if let Some(r) = run.take() {
            if whole(r) {
                return true;
            }
        }
    }
    run.is_some_and(whole)
}

/// Build the product of one level from its data, attach its provenance and write
/// it in every format of `cfg`; its record.
#[allow(clippy::too_many_arguments)]
fn write_level(
    plan: &LevelPlan,
    data: DayData,
    inputs: &ProductInputs,
    l1_inputs: &[InputRef],
    parameters: &serde_json::Value,
    run: (&provenance::Software, &provenance::RunContext),
    out: &Path,
    cfg: &Config,
) -> Result<Record, PipelineError> {
    let (software, run) = run;
    let (id, table) = (&plan.id, inputs.table);
    // Provenance: every input with its hash, the table with its parents.
    let table_ref = TableRef {
        id: table.id(),
        version: table.version.to_string(),
        kind: table.table.header_value("kind").unwrap_or("").to_string(),
        path: table
            .path
            .strip_prefix(out)
            .unwrap_or(&table.path)
            .to_string_lossy()
            .into_owned(),
        sha256: table.sha256.clone(),
        parents: inputs.table_parents.clone(),
        rows_sha256: Some(plan.rows_sha256.clone()),
    };
    let gen = run.generation_time();
    let mut record = Record {
        schema: provenance::RECORD_SCHEMA.into(),
        software: software.clone(),
        parameters: parameters.clone(),
        inputs: l1_inputs.to_vec(),
        tables: vec![table_ref],
        prior: None,
        orbits: inputs.orbits.clone(),
        generation_time: gen.format("%Y-%m-%dT%H:%M:%SZ").to_string(),
        data_sha256: String::new(),
    };
    let stem = |p: &str| {
        Path::new(p)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let mut parents: Vec<String> = record
        .inputs
        .iter()
        .map(|i| format!("NC>{}", stem(&i.path)))
        .collect();
    parents.push(format!("CSV>{}", stem(&record.tables[0].path)));
    // The data hash is computed on the product model before the record is attached.
    let meta0 = ProductMeta {
        generation_date: gen.format("%Y%m%d").to_string(),
        parents,
        extra: vec![],
    };
    let p0 = products::build(id, data, &meta0).map_err(|e| PipelineError::Plan(e.to_string()))?;
    record.data_sha256 = provenance::data_hash(&p0);
    let mut p = p0;
    let extra = provenance::global_attributes(&record);
    for (k, v) in extra {
        p.globals
            .push((k, vec![crate::io::cdf::CdfValues::text(&v)]));
    }
    for (fmt, slot) in slots(out, cfg, id) {
        if !plan.todo.contains(&fmt) {
            continue;
        }
        let path = slot.path(id.version);
        if path.exists() {
            return Err(PipelineError::Plan(format!(
                "{}: exists; a version is never rewritten (planned as missing)",
                path.display()
            )));
        }
        dataset::write(&path, &p, fmt, &cfg.products.write)?;
        // Older versions move to `<out>/superseded/`, so that the live tree holds one
        // version per day (OUTPUT contract §1).
        slot.supersede_all_but(id.version)?;
    }
    Ok(record)
}

/// The arrays of a span that calibration reads.
pub fn calibrate_input(s: &L1Span) -> CalibrateInput<'_> {
    CalibrateInput {
        epoch: &s.epoch,
        b_123: &s.b_123,
        range: &s.range,
        sun_epoch: &s.sun_epoch,
        state_epoch: &s.state_epoch,
        spin_axis_gse: &s.spin_axis_gse,
        sensor1_azimuth_deg: s.sensor1_azimuth_deg,
    }
}

#[cfg(test)]
mod tests {
    use super::{roi_of, roi_pass_uncertain};
    use crate::calibrate::flag::{FILL, UNCERTAIN};

    const MIN: i64 = 60_000_000_000;

    #[test]
    fn a_whole_roi_pass_uncertain_is_seen_and_a_partial_one_is_not() {
        // 3 h at one sample a minute; the ROI from 0:30 to 2:30 (r = 12 R_E there).
        let t: Vec<i64> = (0..180).map(|i| i * MIN).collect();
        let state: Vec<i64> = (0..=6).map(|i| i * 30 * MIN).collect();
        let r_km = |re: f32| [0.0, 0.0, 0.0, re * crate::orbit::EARTH_RADIUS_KM as f32];
        let r: Vec<[f32; 4]> = [5.0, 12.0, 12.0, 12.0, 12.0, 5.0, 5.0].map(r_km).to_vec();
        let roi = roi_of(&t, &state, &r, 9.0);
        assert_eq!(roi.iter().filter(|&&x| x).count(), 120);
        let mut f = vec![0u32; t.len()];
        // Uncertain over the whole pass, one sample of it fill: seen.
        for (k, x) in f.iter_mut().enumerate() {
            if roi[k] {
                *x = UNCERTAIN;
            }
        }
        f[60] = FILL;
        assert!(roi_pass_uncertain(&t, &f, &roi));
        // One certain sample in the pass: not.
        f[100] = 0;
        assert!(!roi_pass_uncertain(&t, &f, &roi));
        // All fill: no data, not uncertain.
        let fill: Vec<u32> = roi.iter().map(|&x| if x { FILL } else { 0 }).collect();
        assert!(!roi_pass_uncertain(&t, &fill, &roi));
        // A pass shorter than an hour inside the day: not a whole pass.
        let short: Vec<bool> = (0..180).map(|k| (30..80).contains(&k)).collect();
        let unc = vec![UNCERTAIN; t.len()];
        assert!(!roi_pass_uncertain(&t, &unc, &short));
    }
}
