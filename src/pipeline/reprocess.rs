//! The whole chain for every spacecraft and instrument of an archive, skipping
//! what is up to date, under a lock on the output tree.

use super::plan::plan_orbits;
use super::run_offsets::run_offsets;
use super::run_products::run_products;
use super::tables_stage::run_tables;
use super::{Config, PipelineError};
use crate::l1::Archive;
use crate::products::Level;
use crate::provenance::InputRef;
use crate::types::{Instrument, Spacecraft};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Holds `<out>/.fgmcal.lock` while a run writes into `<out>`.
pub struct OutLock {
    path: PathBuf,
}

impl OutLock {
    pub fn take(out: &Path) -> Result<OutLock, PipelineError> {
        std::fs::create_dir_all(out).map_err(|e| crate::io::IoError::io(out, e))?;
        let path = out.join(".fgmcal.lock");
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(mut f) => {
                use std::io::Write;
                let _ = writeln!(f, "{}", std::process::id());
                Ok(OutLock { path })
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let pid = std::fs::read_to_string(&path).unwrap_or_default();
                let pid = pid.trim();
                // A lock left by a run that was killed: its process is gone.
                if !pid.is_empty() && !Path::new(&format!("/proc/{pid}")).exists() {
                    std::fs::remove_file(&path).map_err(|e| crate::io::IoError::io(&path, e))?;
                    return Self::take(out);
                }
                Err(PipelineError::Plan(format!(
                    "{} is locked by process {pid}: another run writes into this output tree (remove the lock if that process is gone)",
                    path.display()
                )))
            }
            Err(e) => Err(crate::io::IoError::io(&path, e).into()),
        }
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct StageTimes {
    pub offsets_s: f64,
    pub l2pre_s: f64,
    pub tables_s: f64,
    pub l2_s: f64,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct InstrumentReport {
    pub spacecraft: String,
    pub instrument: String,
    pub orbits: usize,
    pub intervals: usize,
    pub good_fraction: f64,
    pub rows_per_orbit_mean: f64,
    pub rows_per_orbit_max: usize,
    pub jumps: usize,
    pub products_written: usize,
    pub products_skipped: usize,
    pub offsets_skipped: usize,
    pub preliminary_table: String,
    pub final_table: String,
    pub times: StageTimes,
    pub notes: Vec<String>,
    /// The L1 files checked before the run: refused ones, warnings.
    pub inputs: super::screen::InputCheck,
    /// Per product level, where every L1 sample went.
    pub accounting: Vec<super::screen::SampleAccounting>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Report {
    pub instruments: Vec<InstrumentReport>,
    pub errors: Vec<String>,
}

/// Run offsets → L2pre → tables → L2 for the selected instruments.
pub fn reprocess(
    archive: &Archive,
    out: &Path,
    select: &dyn Fn(Spacecraft, Instrument) -> bool,
    cfg: &Config,
    progress: &(dyn Fn(&str, u64, u64) + Sync),
) -> Result<Report, PipelineError> {
    let _lock = OutLock::take(out)?;
    let mut report = Report::default();
    for (&(sc, inst), days) in &archive.days {
        if !select(sc, inst) {
            continue;
        }
        let mut r = InstrumentReport {
            spacecraft: sc.to_string(),
            instrument: inst.to_string(),
            ..Default::default()
        };
        // A file that breaks a rule is left out and reported; its day is a gap.
        let (screened, mut input) = super::screen::screen(archive, sc, inst);
        let (archive, days) = (&screened, screened.days.get(&(sc, inst)).unwrap_or(days));
        for f in &input.rejected {
            report
                .errors
                .extend(f.errors.iter().map(|e| format!("{sc} {inst}: {e}")));
        }
        let res = (|| -> Result<(), PipelineError> {
            if days.is_empty() {
                return Err(PipelineError::Plan(
                    "no L1 file passed validation: nothing to process".into(),
                ));
            }
            let t = Instant::now();
            let off = run_offsets(archive, sc, inst, out, cfg, None, &|d, n| {
                progress("offsets", d, n)
            })?;
            r.times.offsets_s = t.elapsed().as_secs_f64();
            r.orbits = off.summary.orbits;
            r.intervals = off.summary.intervals;
            r.good_fraction = off.summary.good as f64 / off.summary.intervals.max(1) as f64;
            r.offsets_skipped = off.summary.skipped;
            r.notes = off.summary.notes.clone();
            r.preliminary_table = off.preliminary.path.display().to_string();
            let orbits: Vec<_> = off
                .plan
                .orbits
                .iter()
                .map(|o| (o.number, o.start_tt2000_ns, o.end_tt2000_ns))
                .collect();
            let t = Instant::now();
            let pre_parents = vec![off.prior_ref.clone()];
            let v = run_products(
                archive,
                sc,
                inst,
                Level::L2pre,
                &off.preliminary,
                &pre_parents,
                &orbits,
                out,
                cfg,
                &|d, n| progress("l2pre", d, n),
            )?;
            r.times.l2pre_s = t.elapsed().as_secs_f64();
            count(&mut r, &v);
            input.add_span_warnings(&v);
            r.accounting
                .push(super::screen::SampleAccounting::of("l2pre", &input, &v));
            let t = Instant::now();
            let mut parents: Vec<InputRef> = vec![off.prior_ref.clone()];
            for o in &off.orbits {
                let p = crate::products::dynoff::dir(out, sc, inst)
                    .join(o.file_name(super::run_offsets::OFFSETS_VERSION));
                parents.push(
                    crate::provenance::input_ref(out, &p, super::run_offsets::OFFSETS_VERSION)
                        .map_err(|e| crate::io::IoError::io(&p, e))?,
                );
            }
            let plan = if off.plan.orbits.is_empty() {
                plan_orbits(days, cfg)?
            } else {
                off.plan.clone()
            };
            let tab = run_tables(
                days,
                sc,
                inst,
                out,
                &plan,
                &off.orbits,
                &off.prior,
                &parents,
                cfg,
            )?;
            r.times.tables_s = t.elapsed().as_secs_f64();
            r.final_table = tab.table.path.display().to_string();
            r.jumps = tab.model.jumps.len();
            let rows: Vec<usize> = tab.per_orbit.iter().map(|o| o.rows).collect();
            r.rows_per_orbit_mean = rows.iter().sum::<usize>() as f64 / rows.len().max(1) as f64;
            r.rows_per_orbit_max = rows.iter().copied().max().unwrap_or(0);
            if inst == cfg.products.survey_instrument {
                let t = Instant::now();
                let v = run_products(
                    archive,
                    sc,
                    inst,
                    Level::L2,
                    &tab.table,
                    &parents,
                    &orbits,
                    out,
                    cfg,
                    &|d, n| progress("l2", d, n),
                )?;
                r.times.l2_s = t.elapsed().as_secs_f64();
                count(&mut r, &v);
                r.accounting
                    .push(super::screen::SampleAccounting::of("l2", &input, &v));
            }
            Ok(())
        })();
        if let Err(e) = res {
            report.errors.push(format!("{sc} {inst}: {e}"));
        }
        r.inputs = input;
        report.instruments.push(r);
    }
    Ok(report)
}

fn count(r: &mut InstrumentReport, v: &[super::products_stage::DayProduct]) {
    for p in v {
        if p.skipped {
            r.products_skipped += p.files.len();
        } else {
            r.products_written += p.files.len();
        }
    }
}
