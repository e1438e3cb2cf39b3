//! One run: its shared context (`Run`: the days, the orbit design, the field and
//! its activity), the spacecraft planned and simulated in parallel, and the one
//! writer thread that all files go through.

use super::config::{validate, Phase, SimConfig, SimError, SimSummary};
use super::field::FieldModel;
use super::fluct::{self, ActivePeriod, WavePacket};
use super::orbit::{self, Orbit, OrbitDesign, Orientation};
use super::sc_day::{run_sc, ScOut};
use super::sc_plan::{manoeuvre_schedule, plan_sc, ScPlan};
use super::truth::{self, TruthDay};
use super::{sorted_unique, DAY_NS, NS};
use crate::l1::{self, L1Day};
use crate::time::Tt2000;
use chrono::NaiveDate;
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::AtomicU64;

/// Shared context of a run.
pub(super) struct Run<'a> {
    pub(super) cfg: &'a SimConfig,
    pub(super) l1_root: PathBuf,
    pub(super) truth_root: PathBuf,
    pub(super) t_start: i64,
    pub(super) t_end: i64,
    pub(super) day_t: Vec<i64>,
    pub(super) dates: Vec<NaiveDate>,
    pub(super) ut_offset: i64,
    pub(super) design: OrbitDesign,
    pub(super) field: FieldModel,
    pub(super) actives: Vec<ActivePeriod>,
    pub(super) waves: Vec<WavePacket>,
    pub(super) total: u64,
    pub(super) done: AtomicU64,
    pub(super) progress: &'a (dyn Fn(u64, u64) + Sync),
}

/// Run the simulator. `progress(done, total)` counts field samples.
pub fn simulate(
    cfg: &SimConfig,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<SimSummary, SimError> {
    validate(cfg)?;
    let scs = sorted_unique(&cfg.spacecraft);
    let insts = sorted_unique(&cfg.instruments);
    let dates: Vec<NaiveDate> = (0..=cfg.days as u64)
        .map(|d| {
            cfg.start
                .checked_add_days(chrono::Days::new(d))
                .ok_or_else(|| SimError::Config(format!("start + {d} days overflows")))
        })
        .collect::<Result<_, _>>()?;
    let day_t: Vec<i64> = dates
        .iter()
        .map(|&d| Tt2000::from_date(d).map(|t| t.0))
        .collect::<Result<_, _>>()?;
    let t_start = day_t[0];
    let t_end = day_t[cfg.days as usize];
    let unix = cfg
        .start
        .and_time(chrono::NaiveTime::MIN)
        .and_utc()
        .timestamp();
    let ut_offset = t_start - (unix - 946_728_000) * NS;
    let t_ref = t_start + 7 * DAY_NS / 2;
    let horizon = (t_start - DAY_NS, t_end.max(t_start + 8 * DAY_NS) + DAY_NS);
    let orientation = match cfg.phase {
        Phase::P1a => Orientation::Dayside,
        Phase::P1x => Orientation::Nightside,
    };
    let long = cfg.realism.long_eclipses.then(|| orbit::LongEclipses {
        apogee_after_ref_days: cfg
            .scenario
            .eclipse_peak_day
            .map_or(orbit::LONG_ECLIPSES.apogee_after_ref_days, |d| {
                d - (t_ref - t_start) as f64 / DAY_NS as f64
            }),
        ..orbit::LONG_ECLIPSES
    });
    let design =
        orbit::design_with(orientation, t_ref, horizon, long).ok_or_else(|| SimError::Design {
            phase: cfg.phase,
            start: cfg.start,
            detail:
                "no apogee direction within the 28° inclination keeps the track out of the umbra"
                    .into(),
        })?;
    let field = FieldModel::generate(cfg.seed, t_start);
    let mut actives = fluct::active_periods(cfg.seed, t_start, -1, cfg.days as i64 + 1);
    if !cfg.scenario.storms.is_empty() {
        let first = Orbit::new(
            &design,
            &orbit::tetra(sorted_unique(&cfg.spacecraft)[0].number()),
        );
        let ecl: Vec<(i64, i64)> = if cfg.realism.penumbra {
            orbit::shadow_passes(&first, t_start - DAY_NS, t_end + DAY_NS)
                .iter()
                .map(|p| (p.start, p.end))
                .collect()
        } else {
            orbit::eclipses(&first, t_start - DAY_NS, t_end + DAY_NS)
        };
        actives.extend(cfg.scenario.active_periods(&ecl, t_start, t_end));
        actives.sort_by_key(|p| p.start_tt2000);
    }
    let waves = if cfg.realism.waves {
        fluct::wave_packets(cfg.seed, &actives)
    } else {
        Vec::new()
    };
    let mut run = Run {
        cfg,
        l1_root: cfg.out.join("l1"),
        truth_root: cfg.out.join("truth"),
        t_start,
        t_end,
        day_t,
        dates,
        ut_offset,
        design,
        field,
        actives,
        waves,
        total: 0,
        done: AtomicU64::new(0),
        progress,
    };
    let manoeuvres = manoeuvre_schedule(&run);
    let plans: Vec<ScPlan> = scs
        .par_iter()
        .map(|&sc| plan_sc(&run, sc, &insts, &manoeuvres))
        .collect();
    run.total = plans
        .iter()
        .map(|p| (p.grid.len() * p.insts.len()) as u64)
        .sum();
    progress(0, run.total);
    let (tx, rx) = std::sync::mpsc::sync_channel::<WriteJob>(2);
    let (deflate, l1_format) = (cfg.deflate, cfg.l1_format);
    let (outs, written) = std::thread::scope(|scope| {
        let writer = scope.spawn(move || -> Result<(), SimError> {
            let (mut busy_l1, mut busy_truth) = (0.0, 0.0);
            for job in rx {
                let t0 = std::time::Instant::now();
                l1::write_day_as(&job.l1_path, &job.l1, deflate, l1_format)?;
                let t1 = std::time::Instant::now();
                truth::write_truth_day(&job.truth_path, &job.truth, deflate)?;
                busy_l1 += (t1 - t0).as_secs_f64();
                busy_truth += t1.elapsed().as_secs_f64();
            }
            tracing::debug!(busy_l1, busy_truth, "simulator writer");
            if std::env::var_os("FGMCAL_SIM_TIMING").is_some() {
                eprintln!("writer busy: l1 {busy_l1:.1} s, truth {busy_truth:.1} s");
            }
            Ok(())
        });
        // Leave one core to the writer (it is the bottleneck with compression on).
        let n = rayon::current_num_threads();
        let compute = || -> Result<Vec<ScOut>, SimError> {
            plans.par_iter().map(|p| run_sc(&run, p, &tx)).collect()
        };
        let outs = match rayon::ThreadPoolBuilder::new()
            .num_threads(n.saturating_sub(1).max(1))
            .build()
        {
            Ok(pool) if n > 1 => pool.install(compute),
            _ => compute(),
        };
        drop(tx);
        let written = writer
            .join()
            .unwrap_or_else(|_| Err(SimError::Invalid("the file writer panicked".into())));
        (outs, written)
    });
    // A writer error explains a compute-side "writer stopped".
    written?;
    let outs = outs?;
    let mut s = SimSummary {
        l1_files: Vec::new(),
        truth_files: Vec::new(),
        samples: 0,
        eclipses: 0,
        jumps: 0,
        active_periods: run
            .actives
            .iter()
            .filter(|a| a.end_tt2000 > t_start && a.start_tt2000 < t_end)
            .count(),
        gaps: 0,
    };
    for o in outs {
        s.l1_files.extend(o.l1_files);
        s.truth_files.extend(o.truth_files);
        s.samples += o.samples;
        s.eclipses += o.eclipses;
        s.jumps += o.jumps;
        s.gaps += o.gaps;
    }
    s.l1_files.sort();
    s.truth_files.sort();
    Ok(s)
}

/// A finished day for the writer thread. All NetCDF writing happens on that one
/// thread: libnetcdf serialises every call behind a global lock, so writing from the
/// rayon workers would stall them; this way computing the next days overlaps with
/// compressing and writing the finished ones.
pub(super) struct WriteJob {
    pub(super) l1_path: PathBuf,
    pub(super) l1: L1Day,
    pub(super) truth_path: PathBuf,
    pub(super) truth: TruthDay,
}

pub(super) type Writer = std::sync::mpsc::SyncSender<WriteJob>;

pub(super) fn writer_gone() -> SimError {
    SimError::Invalid("the file writer stopped".into())
}
