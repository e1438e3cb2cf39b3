//! The whole chain for every spacecraft and instrument of an archive, skipping
//! what is up to date, under a lock on the output tree.

use super::plan::OrbitPlan;
use super::products_instrument::{run_levels, LevelJob};
use super::tables::{run_tables_with, TablesOptions};
use super::{Config, PipelineError};
use crate::l1::Archive;
use crate::products::Level;
use crate::time::Tt2000;
use crate::types::{Instrument, Spacecraft};
use chrono::{Datelike, NaiveDate};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

use crate::io::calstore::TableSet;
use crate::io::lock::OutLock;
use crate::provenance::InputRef;

/// Wall time of each stage of one instrument, s.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct StageTimes {
    /// Dynamic offsets and the preliminary table.
    pub offsets_s: f64,
    /// Temperature model and the final table.
    pub tables_s: f64,
    /// The products pass: L2pre and, for the survey instrument, L2 of each day
    /// from one read of its L1.
    pub products_s: f64,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct InstrumentReport {
    pub spacecraft: String,
    pub instrument: String,
    /// Orbits processed (whole orbits; the partial ones at the archive ends are
    /// fitted in the tables stage but have no offsets product).
    pub orbits: usize,
    /// Days whose products were made or checked.
    pub days: usize,
    pub intervals: usize,
    pub good_fraction: f64,
    pub rows_per_orbit_mean: f64,
    pub rows_per_orbit_max: usize,
    pub jumps: usize,
    /// L1 vectors calibrated into the L2pre products written (0 when all skipped).
    pub vectors: usize,
    pub products_written: usize,
    pub products_skipped: usize,
    pub offsets_written: usize,
    pub offsets_skipped: usize,
    /// Table blocks newly stored, preliminary and final (a block whose rows equal a
    /// stored version's is not written again).
    pub tables_written: usize,
    /// Every final block was taken from the store without fitting again: each has
    /// a stored version with this run's inputs, parameters, software and span.
    #[serde(default)]
    pub tables_reused: bool,
    /// The orbit plan was the catalogue's (the same files and settings as a run
    /// before), not read again from every day's ephemeris.
    #[serde(default)]
    pub orbit_plan_remembered: bool,
    /// Final blocks fitted in this run, and taken as stored.
    #[serde(default)]
    pub blocks_fitted: usize,
    #[serde(default)]
    pub blocks_reused: usize,
    /// The blocks of the preliminary and of the final table, in time order.
    #[serde(default)]
    pub preliminary_tables: Vec<String>,
    #[serde(default)]
    pub final_tables: Vec<String>,
    /// Every eclipse of the span (from the final table's fit or its header).
    #[serde(default)]
    pub eclipses: Vec<super::tables::EclipseReport>,
    /// The in-flight parameters' change from the prior (the final table's headers).
    #[serde(default)]
    pub in_flight: Vec<super::tables::ParamChange>,
    pub times: StageTimes,
    pub notes: Vec<String>,
    /// The L1 files checked before the run: refused ones, warnings.
    pub inputs: super::screen::InputCheck,
    /// Per product level, where every L1 sample went.
    pub accounting: Vec<super::screen::SampleAccounting>,
    /// Days written with samples flagged uncertain (bit 12), per level.
    #[serde(default)]
    pub uncertain_days: Vec<UncertainDay>,
    /// Per level and day written, its samples per orbit, flagged and uncertain
    /// (the run report's orbit table).
    #[serde(default)]
    pub orbit_flags: Vec<DayOrbitFlags>,
}

/// A day product's flag counts per orbit.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct DayOrbitFlags {
    pub level: String,
    pub date: NaiveDate,
    /// The names of the files written (one per format).
    pub files: Vec<String>,
    pub orbits: Vec<crate::products::quicklook::OrbitFlags>,
}

/// A day written with samples whose calibration σ is above `calibrate.sigma_flag_nt`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct UncertainDay {
    pub level: String,
    pub date: NaiveDate,
    pub samples: usize,
    pub uncertain: usize,
    /// `calibrate.sigma_flag_nt` of the run.
    pub threshold_nt: f64,
    /// Every sample of a whole ROI pass (≥ 1 h of it in the day) is uncertain.
    pub whole_roi_pass: bool,
}

impl UncertainDay {
    pub(crate) fn of(
        level: Level,
        v: &[super::products_day::DayProduct],
        threshold_nt: f64,
    ) -> Vec<UncertainDay> {
        v.iter()
            .filter(|p| !p.skipped && p.flags.uncertain > 0)
            .map(|p| UncertainDay {
                level: level.as_str().to_string(),
                date: p.date,
                samples: p.samples,
                uncertain: p.flags.uncertain,
                threshold_nt,
                whole_roi_pass: p.uncertain_roi_pass,
            })
            .collect()
    }
}

impl DayOrbitFlags {
    /// The counts of the days of `v` written (not those up to date).
    pub(crate) fn of(level: Level, v: &[super::products_day::DayProduct]) -> Vec<DayOrbitFlags> {
        v.iter()
            .filter(|p| !p.skipped)
            .map(|p| DayOrbitFlags {
                level: level.as_str().to_string(),
                date: p.date,
                files: p
                    .files
                    .iter()
                    .filter_map(|f| f.file_name())
                    .map(|n| n.to_string_lossy().into_owned())
                    .collect(),
                orbits: p.orbit_flags.clone(),
            })
            .collect()
    }
}

impl InstrumentReport {
    /// Files this instrument's run wrote.
    pub fn written(&self) -> usize {
        self.products_written + self.offsets_written + self.tables_written
    }
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Report {
    /// The requested days, inclusive (`None`: the archive's first or last).
    pub from: Option<NaiveDate>,
    pub to: Option<NaiveDate>,
    pub instruments: Vec<InstrumentReport>,
    /// Temporary files of an interrupted run, removed before this one started.
    pub removed_temp_files: Vec<String>,
    /// Nothing was written: everything was up to date.
    pub nothing_to_do: bool,
    /// A dry run: every file the run would write, with the reasons, by path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned: Option<Vec<super::dryrun::Planned>>,
    pub threads: usize,
    pub total_s: f64,
    pub errors: Vec<String>,
}

impl Report {
    /// Close the report once its instruments, errors and removed files are in:
    /// whether the run had nothing to do, and its time since `start`. `reprocess`,
    /// its worker pool and the cluster's fold all end here.
    pub fn finish(&mut self, start: Instant) {
        self.nothing_to_do = self.errors.is_empty()
            && self.removed_temp_files.is_empty()
            && self.instruments.iter().all(|i| i.written() == 0);
        self.total_s = start.elapsed().as_secs_f64();
    }
}

/// Which part of the archive a run covers.
pub struct Options<'a> {
    pub select: &'a dyn Fn(Spacecraft, Instrument) -> bool,
    /// First and last UTC day to make products for, inclusive. The orbits
    /// overlapping these days are processed whole (see docs/reprocess.md).
    pub from: Option<NaiveDate>,
    pub to: Option<NaiveDate>,
    /// Run as a worker of this process, which holds the lock on `<out>` and has
    /// swept it: take no lock, remove no temporary file (other workers' are live).
    pub worker_of: Option<u32>,
    /// Plan only: compute what the run computes, write nothing, and list in
    /// [`Report::planned`] every file the run would write, with the reasons.
    pub dry_run: bool,
    /// Read and check every file again, as a first run does: take nothing the
    /// catalogue remembers of unchanged files (screenings, hashes, records, fits).
    pub reread: bool,
    /// Called once per instrument after its products pass, in the process that ran
    /// it, with the models of the blocks it fitted (the run report's figures).
    pub on_instrument: Option<&'a (dyn Fn(&InstrumentDone) + Sync)>,
    /// What every product records of the run (command line, generation time).
    pub run: crate::provenance::RunContext,
}

/// One instrument's run as [`Options::on_instrument`] sees it.
pub struct InstrumentDone<'a> {
    /// The archive as screened (the files that broke a rule left out).
    pub archive: &'a Archive,
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    /// The models of the final table's blocks fitted in this run, in time order
    /// (none of the blocks taken as stored).
    pub models: &'a super::BlockModels,
    /// |B| of the L2pre days written, by day.
    pub envelopes: &'a std::collections::BTreeMap<NaiveDate, Envelope>,
    pub report: &'a InstrumentReport,
}

/// A day's |B| envelope ([`crate::products::quicklook::BEnvelope`]).
pub type Envelope = std::sync::Arc<crate::products::quicklook::BEnvelope>;

impl<'a> Options<'a> {
    /// A writing run over the whole archive of the selected instruments, taking what
    /// the catalogue remembers; set the other fields with struct update syntax.
    pub fn new(select: &'a dyn Fn(Spacecraft, Instrument) -> bool) -> Self {
        Options {
            select,
            from: None,
            to: None,
            worker_of: None,
            dry_run: false,
            reread: false,
            on_instrument: None,
            run: crate::provenance::RunContext::of_process(),
        }
    }
}

/// One progress event: `done` of `total` work items of a stage.
pub struct Progress<'a> {
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    /// `offsets`, `tables` or `products`.
    pub stage: &'a str,
    pub done: u64,
    pub total: u64,
}

/// Run offsets → L2pre → tables → L2 for the selected instruments.
pub fn reprocess(
    archive: &Archive,
    out: &Path,
    select: &dyn Fn(Spacecraft, Instrument) -> bool,
    cfg: &Config,
    progress: &(dyn Fn(&str, u64, u64) + Sync),
) -> Result<Report, PipelineError> {
    reprocess_with(archive, out, &Options::new(select), cfg, &|p| {
        progress(p.stage, p.done, p.total)
    })
}

/// Remove every temporary file under `out` (call it holding the lock: they are then
/// a killed run's leftovers); their paths relative to `out`.
pub fn sweep_temp_files(out: &Path) -> Result<Vec<String>, PipelineError> {
    let mut removed = Vec::new();
    for p in crate::io::atomic::temp_files_under(out) {
        std::fs::remove_file(&p).map_err(|e| crate::io::IoError::io(&p, e))?;
        removed.push(p.strip_prefix(out).unwrap_or(&p).display().to_string());
    }
    Ok(removed)
}

/// The orbits of `plan` a run over the days [from, to] processes: those overlapping
/// the days, plus the first (last) whole orbit where the days reach into the partial
/// orbit before the first (after the last) perigee. Also the limit of the samples
/// the tables stage models. `data`: start of the archive's first day, end of its last.
pub(crate) fn select_orbits(
    plan: &OrbitPlan,
    data: (i64, i64),
    from: Option<NaiveDate>,
    to: Option<NaiveDate>,
) -> Result<(Vec<i64>, (i64, i64)), PipelineError> {
    let r0 = from.map_or(i64::MIN, day_start);
    let r1 = to.map_or(i64::MAX, |d| day_start(d.succ_opt().unwrap_or(d)));
    let (Some(first), Some(last)) = (plan.orbits.first(), plan.orbits.last()) else {
        return Ok((Vec::new(), (i64::MIN, i64::MAX)));
    };
    let head = r0 < first.start_tt2000_ns && r1 > data.0;
    let tail = r1 > last.end_tt2000_ns && r0 < data.1;
    let n = plan.orbits.len();
    let sel: Vec<&crate::orbit::Orbit> = plan
        .orbits
        .iter()
        .enumerate()
        .filter(|&(i, o)| {
            (o.start_tt2000_ns < r1 && o.end_tt2000_ns > r0)
                || (head && i == 0)
                || (tail && i + 1 == n)
        })
        .map(|(_, o)| o)
        .collect();
    let (Some(a), Some(b)) = (sel.first(), sel.last()) else {
        return Err(PipelineError::Plan(format!(
            "--from {} --to {}: no orbit of the archive overlaps these days (orbits {}..{} cover {} to {}); widen the range",
            from.map_or("-".into(), |d| d.to_string()),
            to.map_or("-".into(), |d| d.to_string()),
            first.number,
            last.number,
            Tt2000(first.start_tt2000_ns),
            Tt2000(last.end_tt2000_ns)
        )));
    };
    let lim0 = if head { i64::MIN } else { a.start_tt2000_ns };
    let lim1 = if tail { i64::MAX } else { b.end_tt2000_ns };
    Ok((sel.iter().map(|o| o.number).collect(), (lim0, lim1)))
}

/// Start of the first day of `days`, end of the last.
pub(crate) fn data_span(
    days: &std::collections::BTreeMap<NaiveDate, crate::l1::DayFile>,
) -> (i64, i64) {
    (
        days.keys().next().map_or(i64::MIN, |&d| day_start(d)),
        days.keys()
            .next_back()
            .map_or(i64::MAX, |&d| day_start(d.succ_opt().unwrap_or(d))),
    )
}

/// TT2000 of 00:00 UTC of a day (the ends of the time table saturate).
fn day_start(d: NaiveDate) -> i64 {
    match Tt2000::from_date(d) {
        Ok(t) => t.0,
        Err(_) if d.year() < 2000 => i64::MIN,
        Err(_) => i64::MAX,
    }
}

/// Run offsets → L2pre → tables → L2 for the selected instruments and days.
pub fn reprocess_with(
    archive: &Archive,
    out: &Path,
    opts: &Options,
    cfg: &Config,
    progress: &(dyn Fn(&Progress) + Sync),
) -> Result<Report, PipelineError> {
    let t_run = Instant::now();
    if let (Some(a), Some(b)) = (opts.from, opts.to) {
        if b < a {
            return Err(PipelineError::Plan(format!(
                "--from {a} is after --to {b}: give the first day first"
            )));
        }
    }
    let mut report = Report {
        from: opts.from,
        to: opts.to,
        threads: rayon::current_num_threads(),
        ..Default::default()
    };
    let dry = opts.dry_run.then(super::dryrun::DryRun::default);
    // A dry run writes nothing: no lock, no sweep, no catalogue session.
    let _lock = match opts.worker_of {
        _ if dry.is_some() => None,
        Some(pid) => {
            OutLock::check_held_by(out, pid)?;
            None
        }
        None => {
            let l = OutLock::take(out)?;
            // We hold the lock, so every temporary file is a killed run's leftover.
            report.removed_temp_files = sweep_temp_files(out)?;
            Some(l)
        }
    };
    let catalogue_session = catalogue_session(archive, out, opts, cfg, dry.is_some())?;
    let ranged = opts.from.is_some() || opts.to.is_some();
    let dates = ranged.then(|| {
        (
            opts.from.unwrap_or(NaiveDate::MIN),
            opts.to.unwrap_or(NaiveDate::MAX),
        )
    });
    // What the catalogue vouches for: files unchanged since a run read them are
    // not read again (screenings and hashes, product records, orbit plans, fits).
    let known = match &catalogue_session {
        _ if opts.reread => Default::default(),
        Some(c) => c.catalogue().known().unwrap_or_else(|e| {
            tracing::warn!("{e}: every file is read again");
            Default::default()
        }),
        None => crate::catalogue::Known::read_only(out),
    };
    let run = Run {
        out,
        opts,
        cfg,
        dry: dry.as_ref(),
        session: catalogue_session.as_ref(),
        known: &known,
        ranged,
        dates,
        progress,
    };
    for (&(sc, inst), days) in &archive.days {
        if !(opts.select)(sc, inst) {
            continue;
        }
        let r = run.instrument(archive, (sc, inst), days, &mut report.errors);
        report.instruments.push(r);
    }
    if let Some(d) = dry {
        report.planned = Some(d.take());
    }
    report.finish(t_run);
    Ok(report)
}

/// The run's catalogue session (None in a dry run): the parent reconciles the
/// catalogue with the tree; every process then records each file it writes in the
/// transaction of its rename.
fn catalogue_session(
    archive: &Archive,
    out: &Path,
    opts: &Options,
    cfg: &Config,
    dry: bool,
) -> Result<Option<crate::catalogue::Session>, PipelineError> {
    let params = Some(cfg.recorded_parameters());
    if dry {
        return Ok(None);
    }
    // A worker joins the session its parent started.
    let open = if opts.worker_of.is_some() {
        crate::catalogue::Session::join
    } else {
        crate::catalogue::Session::start
    };
    Ok(Some(open(
        out,
        Some(&archive.root),
        params.as_ref(),
        "reprocess",
    )?))
}

/// What every instrument of a run shares.
struct Run<'a> {
    out: &'a Path,
    opts: &'a Options<'a>,
    cfg: &'a Config,
    dry: Option<&'a super::dryrun::DryRun>,
    session: Option<&'a crate::catalogue::Session>,
    known: &'a crate::catalogue::Known,
    /// `--from`/`--to` given, and the days they select.
    ranged: bool,
    dates: Option<(NaiveDate, NaiveDate)>,
    progress: &'a (dyn Fn(&Progress) + Sync),
}

/// One instrument's run as it goes: its job, its report, the accounting of its
/// inputs and what the run report's figures take from it.
struct InstrumentRun<'a> {
    job: super::InstrumentJob<'a>,
    r: InstrumentReport,
    input: super::screen::InputCheck,
    models: super::BlockModels,
    envelopes: std::collections::BTreeMap<NaiveDate, Envelope>,
}

/// The offsets stage's results the later stages take.
struct OffsetsDone {
    off: super::offsets_instrument::OffsetsRun,
    orbit_plan: OrbitPlan,
    /// The samples modelled (a `--from/--to` run).
    limit: Option<(i64, i64)>,
}

/// The progress of `stage` of one instrument, (done, total).
fn teller<'a>(
    progress: &'a (dyn Fn(&Progress) + Sync),
    sc: Spacecraft,
    inst: Instrument,
) -> impl Fn(&str, u64, u64) + Sync + 'a {
    move |stage: &str, done: u64, total: u64| {
        progress(&Progress {
            spacecraft: sc,
            instrument: inst,
            stage,
            done,
            total,
        })
    }
}

impl Run<'_> {
    /// One instrument screened, then its stages; their errors end in `errors`.
    fn instrument(
        &self,
        archive: &Archive,
        (sc, inst): (Spacecraft, Instrument),
        days: &std::collections::BTreeMap<NaiveDate, crate::l1::DayFile>,
        errors: &mut Vec<String>,
    ) -> InstrumentReport {
        let r = InstrumentReport {
            spacecraft: sc.to_string(),
            instrument: inst.to_string(),
            ..Default::default()
        };
        // A file that breaks a rule is left out and reported; its day is a gap.
        let s = super::screen::screen(archive, sc, inst, Some(self.known));
        if let Some(c) = self.session {
            // A cache: a run that cannot store it only screens again next time.
            if let Err(e) = c.catalogue().put_screened(&s.new_rows) {
                tracing::warn!("{e}: screenings not kept");
            }
        }
        let (screened, input) = (s.archive, s.check);
        let (archive, days) = (&screened, screened.days.get(&(sc, inst)).unwrap_or(days));
        // What the run report's figures take from the run (models, |B| envelopes).
        let for_figures = self.opts.on_instrument.is_some() && self.dry.is_none();
        let job = super::InstrumentJob {
            archive,
            days,
            sc,
            inst,
            out: self.out,
            cfg: self.cfg,
            dry_run: self.dry,
            known: Some(self.known),
            envelopes: for_figures,
            run: &self.opts.run,
        };
        for f in &input.rejected {
            errors.extend(f.errors.iter().map(|e| format!("{sc} {inst}: {e}")));
        }
        let mut ir = InstrumentRun {
            job,
            r,
            input,
            models: super::BlockModels(Vec::new()),
            envelopes: std::collections::BTreeMap::new(),
        };
        let res = self.stages(&mut ir, errors);
        let ok = res.is_ok();
        if let Err(e) = res {
            errors.push(format!("{sc} {inst}: {e}"));
        }
        ir.r.inputs = ir.input;
        if let (true, Some(f), None) = (ok, self.opts.on_instrument, self.dry) {
            f(&InstrumentDone {
                archive,
                spacecraft: sc,
                instrument: inst,
                models: &ir.models,
                envelopes: &ir.envelopes,
                report: &ir.r,
            });
        }
        ir.r
    }

    /// The stages in turn: offsets and the preliminary table, the final table, the
    /// products.
    fn stages(
        &self,
        ir: &mut InstrumentRun,
        errors: &mut Vec<String>,
    ) -> Result<(), PipelineError> {
        if ir.job.days.is_empty() {
            return Err(PipelineError::Plan(
                "no L1 file passed validation: nothing to process".into(),
            ));
        }
        let done = self.offsets_stage(ir)?;
        let (final_table, parents) = self.tables_stage(ir, &done, errors)?;
        self.products_stage(ir, &done, final_table.as_ref(), &parents)
    }

    /// The orbits (planned once per run, from the catalogue where an earlier run
    /// planned the same files with the same settings), their dynamic offsets and the
    /// preliminary table.
    fn offsets_stage(&self, ir: &mut InstrumentRun) -> Result<OffsetsDone, PipelineError> {
        let (job, r, cfg) = (&ir.job, &mut ir.r, self.cfg);
        let (sc, inst, days) = (job.sc, job.inst, job.days);
        let tell = teller(self.progress, sc, inst);
        tell("offsets", 0, 1);
        let t = Instant::now();
        let who = format!("{sc}_{inst}");
        let (orbit_plan, new_plan) =
            super::plan::plan_orbits_known(days, cfg, Some(self.known), &who)?;
        r.orbit_plan_remembered = new_plan.is_none();
        if let (Some(c), Some((key, text))) = (self.session, &new_plan) {
            if let Err(e) = c.catalogue().put_orbit_plan(&who, key, text) {
                tracing::warn!("{e}: orbit plan not kept");
            }
        }
        let (filter, limit) = if self.ranged {
            let data = data_span(days);
            let (f, l) = select_orbits(&orbit_plan, data, self.opts.from, self.opts.to)?;
            (Some(f), Some(l))
        } else {
            (None, None)
        };
        let oopts = super::offsets_instrument::OffsetsOptions {
            orbit_filter: filter.as_deref(),
            partial: Some(limit),
            progress: &|d, n| tell("offsets", d, n),
            dry_run: self.dry,
            plan: Some(&orbit_plan),
            run: Some(job.run),
        };
        let off = super::offsets_instrument::run_offsets_with(
            job.archive,
            sc,
            inst,
            self.out,
            cfg,
            &oopts,
        )?;
        r.times.offsets_s = t.elapsed().as_secs_f64();
        r.orbits = off.summary.orbits;
        r.intervals = off.summary.intervals;
        r.good_fraction = off.summary.good as f64 / off.summary.intervals.max(1) as f64;
        r.offsets_skipped = off.summary.skipped;
        r.offsets_written = off.summary.orbits - off.summary.skipped;
        r.notes = off.summary.notes.clone();
        r.preliminary_tables = paths_of(&off.preliminary);
        r.tables_written += off.preliminary_written;
        Ok(OffsetsDone {
            off,
            orbit_plan,
            limit,
        })
    }

    /// The final table: a stored block with this run's inputs, parameters, software
    /// and span (and neighbours that are) is what the fit would give again, so it is
    /// taken. A table that cannot be made leaves L2pre alone to the products pass,
    /// and the error reported (None). With the table's parents.
    fn tables_stage(
        &self,
        ir: &mut InstrumentRun,
        done: &OffsetsDone,
        errors: &mut Vec<String>,
    ) -> Result<(Option<TableSet>, Vec<InputRef>), PipelineError> {
        let (job, r, off) = (&ir.job, &mut ir.r, &done.off);
        let (sc, inst) = (job.sc, job.inst);
        let tell = teller(self.progress, sc, inst);
        tell("tables", 0, 1);
        let t = Instant::now();
        let parents = super::offsets_instrument::table_parents_planned(
            self.out,
            sc,
            inst,
            &off.prior_ref,
            off.orbits.iter().map(|o| o.orbit),
            self.dry,
        )?;
        let plan = if off.plan.orbits.is_empty() {
            done.orbit_plan.clone()
        } else {
            off.plan.clone()
        };
        let topts = TablesOptions {
            limit: done.limit,
            progress: &|d, n| tell("tables", d, n),
            extra: Some(&off.partial),
            reuse: true,
            keep_models: job.envelopes,
        };
        let fitted = run_tables_with(job, &plan, &off.orbits, &off.prior, &parents, &topts);
        r.times.tables_s = t.elapsed().as_secs_f64();
        let table = match fitted {
            Ok(mut tab) => {
                ir.models = std::mem::replace(&mut tab.models, super::BlockModels(Vec::new()));
                if let Some(c) = self.session {
                    if let Err(e) = c.catalogue().put_block_fits(self.out, &tab.memos) {
                        tracing::warn!("{e}: fits not remembered");
                    }
                }
                r.tables_written += tab.written;
                r.blocks_fitted = tab.tables.tables.len() - tab.reused;
                r.blocks_reused = tab.reused;
                r.tables_reused = r.blocks_fitted == 0;
                r.eclipses = tab.eclipses;
                r.final_tables = paths_of(&tab.tables);
                r.in_flight = super::tables::in_flight_summary_of_set(&tab.tables);
                let (jumps, per_orbit) = super::tables::summary_of_set(&tab.tables);
                r.jumps = jumps;
                let table = tab.tables;
                let rows: Vec<usize> = per_orbit.iter().map(|o| o.rows).collect();
                r.rows_per_orbit_mean =
                    rows.iter().sum::<usize>() as f64 / rows.len().max(1) as f64;
                r.rows_per_orbit_max = rows.iter().copied().max().unwrap_or(0);
                Some(table)
            }
            Err(e) => {
                errors.push(format!(
                    "{sc} {inst}: final table: {e} (L2pre is made; L2 is not)"
                ));
                None
            }
        };
        Ok((table, parents))
    }

    /// One products pass: L2pre with the preliminary table and, for the survey
    /// instrument, L2 with the final one; their counts, accounting and flags.
    fn products_stage(
        &self,
        ir: &mut InstrumentRun,
        done: &OffsetsDone,
        final_table: Option<&TableSet>,
        parents: &[InputRef],
    ) -> Result<(), PipelineError> {
        let (job, r, input, cfg, off) = (&ir.job, &mut ir.r, &mut ir.input, self.cfg, &done.off);
        let tell = teller(self.progress, job.sc, job.inst);
        tell("products", 0, 1);
        let t = Instant::now();
        let pre_parents = vec![off.prior_ref.clone()];
        let mut jobs = vec![LevelJob {
            level: Level::L2pre,
            table: &off.preliminary,
            table_parents: &pre_parents,
        }];
        if job.inst == cfg.products.survey_instrument {
            if let Some(table) = final_table {
                jobs.push(LevelJob {
                    level: Level::L2,
                    table,
                    table_parents: parents,
                });
            }
        }
        let orbits = &off.plan.orbits;
        let per_level = run_levels(job, &jobs, orbits, self.dates, &|d, n| {
            tell("products", d, n)
        })?;
        r.times.products_s = t.elapsed().as_secs_f64();
        for (lj, v) in jobs.iter().zip(&per_level) {
            count(r, v);
            if lj.level == Level::L2pre {
                r.days = v.len();
                r.vectors = v.iter().map(|p| p.samples).sum();
                input.add_span_warnings(v);
            }
            r.accounting
                .push(super::screen::SampleAccounting::of(lj.level, input, v));
            r.uncertain_days
                .extend(UncertainDay::of(lj.level, v, cfg.calibrate.sigma_flag_nt));
            r.orbit_flags.extend(DayOrbitFlags::of(lj.level, v));
            for p in v {
                if let Some(b) = &p.bmag {
                    ir.envelopes.insert(p.date, b.clone());
                }
            }
        }
        Ok(())
    }
}

fn paths_of(set: &TableSet) -> Vec<String> {
    set.tables
        .iter()
        .map(|t| t.path.display().to_string())
        .collect()
}

fn count(r: &mut InstrumentReport, v: &[super::products_day::DayProduct]) {
    for p in v {
        if p.skipped {
            r.products_skipped += p.files.len();
        } else {
            r.products_written += p.files.len();
        }
    }
}
