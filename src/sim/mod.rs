//! The simulator: a realistic L1 archive (L1 contract) with exact ground truth,
//! deterministic per seed. See `docs/simulator.md` for the physics and parameters.
//!
//! Layout written under `cfg.out`:
//! - `l1/<sc>/<inst>/srvy/l1/<YYYY>/<MM>/<sc>_<inst>_srvy_l1_<YYYYMMDD>_v1.0.0.nc`
//! - `l1/<sc>/<inst>/cal/<sc>_<inst>_prior_cal_v1.0.0.csv`
//! - `truth/<sc>/<inst>/<sc>_<inst>_truth_<YYYYMMDD>.nc` (`schemas/truth.json`)
//! - `truth/<sc>/<inst>/<sc>_<inst>_truth_events.json`
//!
//! Determinism: every random quantity draws from its own ChaCha8 stream keyed by the
//! seed and stable ids (spacecraft, instrument, day, chunk); parallel work only maps
//! over independent items and collects in order, so the files are byte-identical
//! whatever the number of threads.

pub mod attitude;
pub mod events;
pub mod field;
pub mod fluct;
pub mod geo;
pub mod instrument;
pub mod orbit;
pub mod realism;
mod rng;
pub mod scenario;
pub mod score;
pub mod thermal;
/// The truth files are a format (`io::truth`); the simulator writes them.
pub use crate::io::truth;

pub use events::{read_events, TruthEvents};
pub use realism::Realism;
pub use scenario::Scenario;
pub use truth::{read_truth_day, TruthDay};

use crate::io::{atomic, calcsv, IoError};
use crate::l1::{self, L1Columns, L1Day, B123_FILL};
use crate::sensor::{mat_vec, Mat3};
use crate::table::{CalRow, CalTable};
use crate::time::{TimeError, Tt2000};
use crate::types::{FieldRange, Instrument, Spacecraft, Version};
use attitude::{Attitude, Manoeuvre};
use chrono::NaiveDate;
use events::{ActiveEvent, Interval, JumpEvent, ManoeuvreEvent, PerigeeEvent, SimParameters};
use field::FieldModel;
use fluct::{ActivePeriod, FluctState, WavePacket};
use geo::{Frames, RE_KM, V3};
use instrument::{InstModel, Jump, JumpCause, JumpTable};
use orbit::{Orbit, OrbitDesign, Orientation};
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use thermal::{in_intervals, Shade, ThermalGrid};

/// Mission phase: 1a dayside apogee (no eclipses), 1x nightside apogee (eclipse season).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Phase {
    #[serde(rename = "1a")]
    P1a,
    #[serde(rename = "1x")]
    P1x,
}

impl FromStr for Phase {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "1a" => Ok(Phase::P1a),
            "1x" => Ok(Phase::P1x),
            _ => Err(format!("'{s}' is not a phase (expected 1a or 1x)")),
        }
    }
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Phase::P1a => "1a",
            Phase::P1x => "1x",
        })
    }
}

#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Writes `out/l1/` (the archive root) and `out/truth/`.
    pub out: PathBuf,
    pub phase: Phase,
    pub start: NaiveDate,
    pub days: u32,
    pub spacecraft: Vec<Spacecraft>,
    pub instruments: Vec<Instrument>,
    pub seed: u64,
    /// Hard-realism items (default: none, the easy sky).
    pub realism: Realism,
    /// S/s outside the ROI.
    pub rate_slow: f64,
    /// S/s inside the ROI (r ≥ 9 RE).
    pub rate_fast: f64,
    /// zlib level of the NetCDF files (None: uncompressed).
    pub deflate: Option<i32>,
    /// Encoding of the L1 files (contract §2 or §2a); the truth stays NetCDF-4.
    pub l1_format: l1::L1Format,
    /// Storms placed on the eclipses, and the eclipse geometry (default: none).
    pub scenario: Scenario,
}

impl SimConfig {
    /// All four spacecraft, both instruments, seed 1, 8/16 S/s, deflate 1.
    pub fn new(out: PathBuf, phase: Phase, start: NaiveDate, days: u32) -> Self {
        SimConfig {
            out,
            phase,
            start,
            days,
            spacecraft: Spacecraft::ALL.to_vec(),
            instruments: Instrument::ALL.to_vec(),
            seed: 1,
            realism: Realism::default(),
            rate_slow: 8.0,
            rate_fast: 16.0,
            deflate: Some(1),
            l1_format: l1::L1Format::Nc,
            scenario: Scenario::default(),
        }
    }
}

/// What a run wrote. Counts are over all simulated spacecraft/instruments: `eclipses`
/// sums each spacecraft's eclipses inside the run, `jumps` and `gaps` each
/// instrument's, `active_periods` counts the (shared) periods overlapping the run.
#[derive(Clone, Debug, Serialize)]
pub struct SimSummary {
    /// Daily L1 files and the priors.
    pub l1_files: Vec<PathBuf>,
    /// Daily truth files and the events files.
    pub truth_files: Vec<PathBuf>,
    /// Field samples written (all instruments).
    pub samples: u64,
    pub eclipses: usize,
    pub jumps: usize,
    pub active_periods: usize,
    pub gaps: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("invalid simulation config: {0}")]
    Config(String),
    #[error(transparent)]
    Io(#[from] IoError),
    #[error("time: {0}")]
    Time(#[from] TimeError),
    #[error("{path}: {detail}")]
    Read { path: PathBuf, detail: String },
    #[error("no orbit orientation fits phase {phase} at {start}: {detail}")]
    Design {
        phase: Phase,
        start: NaiveDate,
        detail: String,
    },
    #[error("simulator defect: the simulated day breaks the L1 contract: {0}")]
    Invalid(String),
}

/// Aux series reach this far into the neighbouring days (contract: up to 10 min).
pub const AUX_MARGIN_S: f64 = 420.0;
/// State (ephemeris/attitude) cadence, s.
pub const STATE_CADENCE_S: f64 = 30.0;
/// Thermal warm-up before the run, days.
const WARMUP_DAYS: i64 = 3;
/// Probability of a low-range offset jump at a perigee, and the longest run of
/// perigees without a jump (the next one is forced).
pub const PERIGEE_JUMP_PROB: f64 = 0.3;
pub const MAX_PERIGEES_WITHOUT_JUMP: usize = 5;
/// Hard realism: σ of the sun-pulse jitter, s, and the chance that a pulse is missing.
pub const PULSE_JITTER_S: f64 = 0.003;
pub const PULSE_MISSING_PROB: f64 = 1.0 / 2000.0;
/// Hard realism: the perigee heating's amplitude is set per instrument so that the
/// fastest cooling after perigee (adiabatic pattern included) is this fraction of the
/// −0.0005 °C/s eclipse threshold, drawn uniformly.
pub const ALBEDO_PEAK_OF_THRESHOLD: (f64, f64) = (0.85, 1.05);
/// The eclipse-branch threshold the heating is scaled against, °C/s.
pub const ECLIPSE_THRESHOLD_DEGC_S: f64 = -0.0005;
/// Samples per noise chunk (its own random stream).
const CHUNK: usize = 16_384;
pub const VERSION: Version = Version(1, 0, 0);
const NS: i64 = 1_000_000_000;
const DAY_NS: i64 = 86_400 * NS;

fn validate(cfg: &SimConfig) -> Result<(), SimError> {
    let bad = |s: String| Err(SimError::Config(s));
    if cfg.days == 0 || cfg.days > 3660 {
        return bad(format!("days = {}, expected 1 to 3660", cfg.days));
    }
    for (name, r) in [("rate_slow", cfg.rate_slow), ("rate_fast", cfg.rate_fast)] {
        if !r.is_finite() || r <= 0.0 || r > 1024.0 {
            return bad(format!("{name} = {r} S/s, expected a rate in (0, 1024]"));
        }
    }
    if cfg.spacecraft.is_empty() {
        return bad("no spacecraft selected".into());
    }
    if cfg.instruments.is_empty() {
        return bad("no instrument selected".into());
    }
    if let Some(l) = cfg.deflate {
        if !(0..=9).contains(&l) {
            return bad(format!("deflate level {l}, expected 0 to 9"));
        }
    }
    if cfg.start < NaiveDate::from_ymd_opt(1973, 1, 1).unwrap_or_default()
        || cfg.start > NaiveDate::from_ymd_opt(2199, 12, 31).unwrap_or_default()
    {
        return bad(format!("start {} outside 1973..2199", cfg.start));
    }
    Ok(())
}

/// Everything about one spacecraft that does not depend on the day.
struct ScPlan {
    sc: Spacecraft,
    orbit: Orbit,
    attitude: Attitude,
    /// Shadow passages (any shadow), and how the shadow is modelled.
    eclipses: Vec<(i64, i64)>,
    shade: Shade,
    roi: Vec<(i64, i64)>,
    grid: Vec<i64>,
    fast: Vec<bool>,
    /// Grid index range of each day.
    day_idx: Vec<(usize, usize)>,
    /// The true sun pulses (the spin phase) and the ones L1 carries (jittered, some
    /// missing with `pulse_jitter`; else the same).
    pulses: Vec<i64>,
    pulses_l1: Vec<i64>,
    missing_pulses: Vec<i64>,
    state_t: Vec<i64>,
    state_pos: Vec<V3>,
    state_axis: Vec<V3>,
    manoeuvres: Vec<(i64, Manoeuvre)>,
    insts: Vec<InstPlan>,
}

struct InstPlan {
    model: InstModel,
    thermal: ThermalGrid,
    jumps: Vec<Jump>,
    jump_table: JumpTable,
    gaps: Vec<(i64, i64)>,
    hk_t: Vec<i64>,
    hk_temp: Vec<f32>,
    hk_temp_e: Vec<f32>,
    hk_true: Vec<thermal::ThermalAt>,
    hk_o12: Vec<[f64; 2]>,
}

/// Shared context of a run.
struct Run<'a> {
    cfg: &'a SimConfig,
    l1_root: PathBuf,
    truth_root: PathBuf,
    t_start: i64,
    t_end: i64,
    day_t: Vec<i64>,
    dates: Vec<NaiveDate>,
    ut_offset: i64,
    design: OrbitDesign,
    field: FieldModel,
    actives: Vec<ActivePeriod>,
    waves: Vec<WavePacket>,
    total: u64,
    done: AtomicU64,
    progress: &'a (dyn Fn(u64, u64) + Sync),
}

fn sorted_unique<T: Ord + Copy>(v: &[T]) -> Vec<T> {
    let mut v = v.to_vec();
    v.sort();
    v.dedup();
    v
}

fn slice(t: &[i64], lo: i64, hi: i64) -> std::ops::Range<usize> {
    t.partition_point(|&x| x < lo)..t.partition_point(|&x| x < hi)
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

/// Formation manoeuvres: the first in the 3rd–5th orbit after the start, then every
/// 9–14 orbits; each 5–7 h after perigee, staggered by 20 min per spacecraft.
/// Returns (orbit, shared start offset after perigee in ns).
fn manoeuvre_schedule(run: &Run) -> Vec<(i64, i64)> {
    let o1 = Orbit::new(&run.design, &orbit::tetra(1));
    let mut r = rng::stream(run.cfg.seed, &[rng::tag::MANOEUVRE]);
    let mut k = o1.orbit_number(run.t_start) + 2 + r.gen_range(0..3);
    let mut out = Vec::new();
    loop {
        let off = ((5.0 + 2.0 * r.gen::<f64>()) * 3600.0 * 1e9) as i64;
        if o1.perigee_time(k) + off >= run.t_end {
            break;
        }
        out.push((k, off));
        k += r.gen_range(9..15);
    }
    out
}

fn plan_sc(run: &Run, sc: Spacecraft, insts: &[Instrument], sched: &[(i64, i64)]) -> ScPlan {
    let cfg = run.cfg;
    let n = sc.number();
    let tet = orbit::tetra(n);
    let orbit = Orbit::new(&run.design, &tet);
    let mut mr = rng::stream(cfg.seed, &[rng::tag::MANOEUVRE, n as u64]);
    let manoeuvres: Vec<(i64, Manoeuvre)> = sched
        .iter()
        .map(|&(k, off)| {
            let start = orbit.perigee_time(k) + off + (n as i64 - 1) * 1_200 * NS;
            let dur = (rng::uniform(&mut mr, 15.0, 40.0) * 60.0 * 1e9) as i64;
            let ang = rng::uniform(&mut mr, 0.02, 0.08).to_radians();
            let az = rng::uniform(&mut mr, 0.0, 2.0 * std::f64::consts::PI);
            (
                k,
                Manoeuvre {
                    start_tt2000: start,
                    end_tt2000: start + dur,
                    spin_period_step_s: 20.0 * rng::uniform(&mut mr, -3e-4, 3e-4),
                    axis_rotation_rad: [ang * az.cos(), ang * az.sin(), 0.0],
                },
            )
        })
        .collect();
    let attitude = Attitude::generate(
        cfg.seed,
        n,
        run.t_start,
        manoeuvres.iter().map(|m| m.1).collect(),
    );
    let margin = (AUX_MARGIN_S * 1e9) as i64;
    let warm = run.t_start - WARMUP_DAYS * DAY_NS;
    let shade = if cfg.realism.penumbra {
        Shade::Cone(orbit::shadow_passes(&orbit, warm, run.t_end + DAY_NS))
    } else {
        Shade::Sharp(orbit::eclipses(&orbit, warm, run.t_end + DAY_NS))
    };
    let eclipses = shade.spans();
    let roi = orbit.roi(run.t_start - DAY_NS, run.t_end + DAY_NS);
    // Sample grid: spacing 1/rate, the rate chosen at each sample from the ROI.
    let dt_slow = (1e9 / cfg.rate_slow).round() as i64;
    let dt_fast = (1e9 / cfg.rate_fast).round() as i64;
    let mut grid = Vec::new();
    let mut fast = Vec::new();
    let mut t = run.t_start + (n as i64) * 3_906_250 % dt_slow.min(dt_fast);
    let mut j = 0;
    while t < run.t_end {
        while j < roi.len() && roi[j].1 <= t {
            j += 1;
        }
        let f = j < roi.len() && roi[j].0 <= t;
        grid.push(t);
        fast.push(f);
        t += if f { dt_fast } else { dt_slow };
    }
    let day_idx = run
        .day_t
        .windows(2)
        .map(|w| {
            let r = slice(&grid, w[0], w[1]);
            (r.start, r.end)
        })
        .collect();
    let pulses = attitude.sun_pulses(run.t_start - margin - 60 * NS, run.t_end + margin + 60 * NS);
    let (pulses_l1, missing_pulses) = if cfg.realism.pulse_jitter {
        jitter_pulses(cfg.seed, n, &pulses)
    } else {
        (pulses.clone(), Vec::new())
    };
    let st = (STATE_CADENCE_S * 1e9) as i64;
    let state_t: Vec<i64> = (0..)
        .map(|k| run.t_start - 15 * st + k * st)
        .take_while(|&t| t <= run.t_end + 15 * st)
        .collect();
    let (state_pos, state_axis) = state_t
        .par_iter()
        .map(|&t| {
            let g = geo::GseAxes::at(geo::d_tt(t));
            (g.to_gse(orbit.pos_gei(t)), attitude.axis_gse(t, &g))
        })
        .unzip();
    let insts = insts
        .par_iter()
        .map(|&inst| plan_inst(run, sc, inst, &orbit, &shade, &manoeuvres))
        .collect();
    ScPlan {
        sc,
        orbit,
        attitude,
        eclipses,
        shade,
        roi,
        grid,
        fast,
        day_idx,
        pulses,
        pulses_l1,
        missing_pulses,
        state_t,
        state_pos,
        state_axis,
        manoeuvres,
        insts,
    }
}

fn inst_id(inst: Instrument) -> u64 {
    match inst {
        Instrument::Afg => 0,
        Instrument::Dfg => 1,
    }
}

/// Sun pulses as the spacecraft reports them: each jittered by N(0, `PULSE_JITTER_S`)
/// and missing with probability `PULSE_MISSING_PROB` (never two in a row). Returns
/// (reported pulses, the true times of the missing ones).
fn jitter_pulses(seed: u64, sc: u8, pulses: &[i64]) -> (Vec<i64>, Vec<i64>) {
    let mut r = rng::stream(seed, &[rng::tag::PULSE, sc as u64]);
    let mut out = Vec::with_capacity(pulses.len());
    let mut missing = Vec::new();
    let n = pulses.len();
    for (k, &t) in pulses.iter().enumerate() {
        let e: f64 = r.sample(StandardNormal);
        let gone = r.gen::<f64>() < PULSE_MISSING_PROB;
        let prev_gone = missing.last().is_some_and(|&m| k > 0 && m == pulses[k - 1]);
        // Keep the first and last pulses (the series must cover the span).
        if gone && !prev_gone && k > 2 && k + 3 < n {
            missing.push(t);
            continue;
        }
        out.push(t + (e * PULSE_JITTER_S * 1e9).round() as i64);
    }
    (out, missing)
}

fn plan_inst(
    run: &Run,
    sc: Spacecraft,
    inst: Instrument,
    orbit: &Orbit,
    shade: &Shade,
    manoeuvres: &[(i64, Manoeuvre)],
) -> InstPlan {
    let seed = run.cfg.seed;
    let (n, ii) = (sc.number() as u64, inst_id(inst));
    let mut model = InstModel::generate(seed, sc, inst, run.t_start);
    if run.cfg.realism.prior_errors {
        model.perturb_prior(seed);
    }
    let margin = (AUX_MARGIN_S * 1e9) as i64;
    let warm = run.t_start - WARMUP_DAYS * DAY_NS;
    if run.cfg.realism.albedo {
        let mut r = rng::stream(seed, &[rng::tag::ALBEDO, n, ii]);
        let frac = rng::uniform(
            &mut r,
            ALBEDO_PEAK_OF_THRESHOLD.0,
            ALBEDO_PEAK_OF_THRESHOLD.1,
        );
        let a = thermal::albedo_for_peak_cooling(
            &model.thermal_sensor,
            orbit,
            shade,
            warm,
            run.t_start,
            -frac * ECLIPSE_THRESHOLD_DEGC_S,
        );
        model.thermal_sensor.albedo_degc = a;
        model.thermal_electronics.albedo_degc = 0.2 * a;
    }
    let hyst = [
        model.offsets.low[0].hysteresis,
        model.offsets.low[1].hysteresis,
    ];
    let thermal = ThermalGrid::build(
        model.thermal_sensor,
        model.thermal_electronics,
        hyst,
        orbit,
        shade.clone(),
        warm,
        run.t_end + margin + 60 * NS,
    );
    // Perigee jumps: Bernoulli per orbit (stream per absolute orbit number), with at most
    // MAX_PERIGEES_WITHOUT_JUMP perigees in a row without one.
    let mut jumps = Vec::new();
    let mut without = 0;
    let last_k = (orbit.orbit_number(run.t_start)..=orbit.orbit_number(run.t_end))
        .rfind(|&k| orbit.perigee_time(k) < run.t_end);
    for k in orbit.orbit_number(run.t_start)..=orbit.orbit_number(run.t_end) {
        let tp = orbit.perigee_time(k);
        if tp < run.t_start || tp >= run.t_end {
            continue;
        }
        let mut r = rng::stream(seed, &[rng::tag::PERIGEE_JUMP, n, ii, k as u64]);
        let u: f64 = r.gen();
        let dt = (rng::uniform(&mut r, -900.0, 900.0) * 1e9) as i64;
        let d_o = instrument::draw_jump(&mut r);
        let forced = run.cfg.scenario.last_perigee_jump && Some(k) == last_k;
        if u < PERIGEE_JUMP_PROB || without >= MAX_PERIGEES_WITHOUT_JUMP || forced {
            jumps.push(Jump {
                tt2000: tp + dt,
                d_o,
                cause: JumpCause::Perigee,
                orbit: k,
            });
            without = 0;
        } else {
            without += 1;
        }
    }
    for (k, m) in manoeuvres {
        let mut r = rng::stream(seed, &[rng::tag::MANOEUVRE, n, ii, *k as u64]);
        jumps.push(Jump {
            tt2000: m.start_tt2000,
            d_o: instrument::draw_jump(&mut r),
            cause: JumpCause::Manoeuvre,
            orbit: *k,
        });
    }
    jumps.sort_by_key(|j| j.tt2000);
    let jump_table = JumpTable::new(&jumps);
    // Data gaps: per day 0 (p 0.55), 1 (p 0.35) or 2 (p 0.1), 2 min to 1 h.
    let mut gaps = Vec::new();
    for d in 0..run.cfg.days as i64 {
        let mut r = rng::stream(seed, &[rng::tag::GAPS, n, ii, d as u64]);
        let u: f64 = r.gen();
        let k = if u < 0.35 {
            1
        } else if u < 0.45 {
            2
        } else {
            0
        };
        for _ in 0..k {
            let a = run.day_t[d as usize] + (r.gen::<f64>() * 86_400.0 * 1e9) as i64;
            let dur = (rng::log_uniform(&mut r, 120.0, 3600.0) * 1e9) as i64;
            gaps.push((a, (a + dur).min(run.t_end)));
        }
    }
    gaps.sort();
    let mut merged: Vec<(i64, i64)> = Vec::new();
    for g in gaps {
        match merged.last_mut() {
            Some(l) if g.0 <= l.1 => l.1 = l.1.max(g.1),
            _ => merged.push(g),
        }
    }
    // Housekeeping: 10 s cadence with a fixed sub-second offset, noisy and quantised.
    let cad = (model.hk_cadence_s * 1e9) as i64;
    let off = (model.hk_offset_s * 1e9) as i64;
    let hk_t: Vec<i64> = (0..)
        .map(|k| run.t_start - margin - cad + off + k * cad)
        .take_while(|&t| t < run.t_end + margin + cad)
        .collect();
    let hk_true: Vec<thermal::ThermalAt> = hk_t.iter().map(|&t| thermal.at(t)).collect();
    let mut r = rng::stream(seed, &[rng::tag::HK, n, ii]);
    let mut tm = |x: f64| -> f32 {
        let e: f64 = r.sample(StandardNormal);
        let v = x + instrument::HK_NOISE_DEGC * e;
        ((v / instrument::HK_STEP_DEGC).round() * instrument::HK_STEP_DEGC) as f32
    };
    let mut hk_temp = Vec::with_capacity(hk_t.len());
    let mut hk_temp_e = Vec::with_capacity(hk_t.len());
    for h in &hk_true {
        hk_temp.push(tm(h.temp));
        hk_temp_e.push(tm(h.temp_e));
    }
    let hk_o12 = hk_t
        .iter()
        .zip(&hk_true)
        .map(|(&t, h)| {
            let a = model.offsets.low_adiabatic(h.temp, t);
            let j = jump_table.at(t);
            [a[0] + j[0], a[1] + j[1]]
        })
        .collect();
    InstPlan {
        model,
        thermal,
        jumps,
        jump_table,
        gaps: merged,
        hk_t,
        hk_temp,
        hk_temp_e,
        hk_true,
        hk_o12,
    }
}

struct ScOut {
    l1_files: Vec<PathBuf>,
    truth_files: Vec<PathBuf>,
    samples: u64,
    eclipses: usize,
    jumps: usize,
    gaps: usize,
}

/// Per-sample spacecraft-level quantities of one day.
struct ScDay {
    b_dmpa: Vec<V3>,
    bmag: Vec<f64>,
    active: Vec<bool>,
    sheath: Vec<bool>,
}

fn sc_day(run: &Run, p: &ScPlan, ts: &[i64], fl: &mut FluctState) -> ScDay {
    struct G {
        b: V3,
        s: f64,
        z: V3,
    }
    let g: Vec<G> = ts
        .par_iter()
        .map(|&t| {
            let f = Frames::at(t, run.ut_offset);
            let r = geo::scale(f.gse.to_gse(p.orbit.pos_gei(t)), 1.0 / RE_KM);
            let (b, s) = run.field.background(t, &f, r);
            G {
                b,
                s,
                z: p.attitude.axis_gse(t, &f.gse),
            }
        })
        .collect();
    let n = ts.len();
    let mut out = ScDay {
        b_dmpa: Vec::with_capacity(n),
        bmag: Vec::with_capacity(n),
        active: Vec::with_capacity(n),
        sheath: Vec::with_capacity(n),
    };
    let acts = &run.actives;
    let mut a0 = 0;
    // Packets (sorted by centre) last at most 90 min.
    const HALF_MAX: i64 = 2_700 * NS;
    let mut w0 = 0;
    for (&t, g) in ts.iter().zip(&g) {
        while w0 < run.waves.len() && run.waves[w0].centre_tt2000 + HALF_MAX < t {
            w0 += 1;
        }
        while a0 < acts.len() && acts[a0].end_tt2000 < t - DAY_NS {
            a0 += 1;
        }
        let mut env = 0.0f64;
        let mut inside = false;
        for a in &acts[a0..] {
            if a.start_tt2000 > t {
                break;
            }
            if t <= a.end_tt2000 {
                inside = true;
                env = env.max(a.envelope(t));
            }
        }
        let mut d = fl.next(t, g.b, g.s, env);
        // Compressional wave packets: along the background field.
        let w: f64 = run.waves[w0..]
            .iter()
            .take_while(|w| w.centre_tt2000 - HALF_MAX <= t)
            .filter(|w| w.start() <= t && t < w.end())
            .map(|w| w.at(t))
            .sum();
        if w != 0.0 {
            d = geo::add(d, geo::scale(geo::unit(g.b), w));
        }
        let b = geo::add(g.b, d);
        let (x, y, z) = attitude::dmpa_axes(g.z);
        out.b_dmpa
            .push([geo::dot(b, x), geo::dot(b, y), geo::dot(b, z)]);
        out.bmag.push(geo::norm(b));
        out.active.push(inside);
        out.sheath.push(g.s > 0.5);
    }
    out
}

fn run_sc(run: &Run, p: &ScPlan, tx: &Writer) -> Result<ScOut, SimError> {
    let mut fl = FluctState::new(run.cfg.seed, p.sc.number());
    let mut range_state: Vec<Option<bool>> = vec![None; p.insts.len()];
    let mut jump_range: Vec<Vec<u8>> = p.insts.iter().map(|i| vec![0; i.jumps.len()]).collect();
    let mut out = ScOut {
        l1_files: Vec::new(),
        truth_files: Vec::new(),
        samples: 0,
        eclipses: p
            .eclipses
            .iter()
            .filter(|e| e.1 > run.t_start && e.0 < run.t_end)
            .count(),
        jumps: p.insts.iter().map(|i| i.jumps.len()).sum(),
        gaps: p.insts.iter().map(|i| i.gaps.len()).sum(),
    };
    for (d, &(i0, i1)) in p.day_idx.iter().enumerate() {
        let ts = &p.grid[i0..i1];
        let day = sc_day(run, p, ts, &mut fl);
        let res: Vec<DayOut> = p
            .insts
            .par_iter()
            .zip(range_state.par_iter_mut())
            .zip(jump_range.par_iter_mut())
            .map(|((ip, rs), jr)| inst_day(run, p, ip, (d, i0, i1), &day, rs, jr, tx))
            .collect::<Result<_, _>>()?;
        for r in res {
            out.l1_files.push(r.l1);
            out.truth_files.push(r.truth);
            out.samples += r.samples;
        }
    }
    for (ip, jr) in p.insts.iter().zip(&jump_range) {
        let (l1p, evp) = write_inst_files(run, p, ip, jr)?;
        out.l1_files.push(l1p);
        out.truth_files.push(evp);
    }
    Ok(out)
}

struct DayOut {
    l1: PathBuf,
    truth: PathBuf,
    samples: u64,
}

/// A finished day for the writer thread. All NetCDF writing happens on that one
/// thread: libnetcdf serialises every call behind a global lock, so writing from the
/// rayon workers would stall them; this way computing the next days overlaps with
/// compressing and writing the finished ones.
struct WriteJob {
    l1_path: PathBuf,
    l1: L1Day,
    truth_path: PathBuf,
    truth: TruthDay,
}

type Writer = std::sync::mpsc::SyncSender<WriteJob>;

fn writer_gone() -> SimError {
    SimError::Invalid("the file writer stopped".into())
}

#[allow(clippy::too_many_arguments)]
fn inst_day(
    run: &Run,
    p: &ScPlan,
    ip: &InstPlan,
    (d, i0, i1): (usize, usize, usize),
    day: &ScDay,
    range_state: &mut Option<bool>,
    jump_range: &mut [u8],
    tx: &Writer,
) -> Result<DayOut, SimError> {
    let m = &ip.model;
    let ts = &p.grid[i0..i1];
    let fast = &p.fast[i0..i1];
    let n = ts.len();
    // Range: hysteresis on |B|, state carried across days.
    let mut high = range_state.unwrap_or(day.bmag.first().is_some_and(|&b| b > m.range_up_nt));
    let mut range = Vec::with_capacity(n);
    let mut glitch = Vec::new();
    for (k, &b) in day.bmag.iter().enumerate() {
        let was = high;
        if high && b < m.range_down_nt {
            high = false;
        } else if !high && b > m.range_up_nt {
            high = true;
        }
        if high != was {
            glitch.push(k);
        }
        range.push(high as u8);
    }
    *range_state = Some(high);
    for (j, jr) in ip.jumps.iter().zip(jump_range.iter_mut()) {
        if j.tt2000 >= run.day_t[d] && j.tt2000 < run.day_t[d + 1] {
            let k = ts
                .partition_point(|&t| t < j.tt2000)
                .min(n.saturating_sub(1));
            if let Some(&r) = range.get(k) {
                *jr = r;
            }
        }
    }
    let mats: [Mat3; 2] = [m.cal_low.matrix(), m.cal_high.matrix()];
    let alpha = m.sensor1_azimuth_deg.to_radians();
    let (sc_n, ii) = (p.sc.number() as u64, inst_id(m.instrument));
    let sig = |f: bool| {
        let fs = if f {
            run.cfg.rate_fast
        } else {
            run.cfg.rate_slow
        };
        instrument::noise_sigma(m.instrument, fs)
    };
    let (sig_slow, sig_fast) = (sig(false), sig(true));
    struct S {
        b: [f32; 3],
        o: [f32; 3],
        ecl: u8,
    }
    let chunks: Vec<(usize, usize)> = (0..n)
        .step_by(CHUNK)
        .map(|a| (a, (a + CHUNK).min(n)))
        .collect();
    let day_abs = (run.day_t[d] - run.t_start) / DAY_NS;
    let samples: Vec<Vec<S>> = chunks
        .par_iter()
        .enumerate()
        .map(|(c, &(a, b))| {
            let mut r = rng::stream(
                run.cfg.seed,
                &[rng::tag::NOISE, sc_n, ii, day_abs as u64, c as u64],
            );
            let mut kp = p.pulses.partition_point(|&x| x <= ts[a]).saturating_sub(1);
            let mut v = Vec::with_capacity(b - a);
            for k in a..b {
                let t = ts[k];
                while kp + 2 < p.pulses.len() && p.pulses[kp + 1] <= t {
                    kp += 1;
                }
                let psi = attitude::spin_phase(&p.pulses, kp, t) + alpha;
                let (s, c) = psi.sin_cos();
                let bd = day.b_dmpa[k];
                let omb = [c * bd[0] + s * bd[1], -s * bd[0] + c * bd[1], bd[2]];
                let th = ip.thermal.at(t);
                let hi = range[k] == 1;
                let o = if hi {
                    m.offsets.high(t)
                } else {
                    let a = m.offsets.low_adiabatic(th.temp, t);
                    let j = ip.jump_table.at(t);
                    [
                        a[0] + th.h[0] + j[0],
                        a[1] + th.h[1] + j[1],
                        m.offsets.o3_low_nt,
                    ]
                };
                let raw = mat_vec(&mats[hi as usize], omb);
                let sigma = if fast[k] { sig_fast } else { sig_slow };
                let lsb = if hi { m.lsb_high_nt } else { m.lsb_low_nt };
                let mut bq = [0f32; 3];
                for i in 0..3 {
                    let e: f64 = r.sample(StandardNormal);
                    let x = raw[i] + o[i] + sigma * e;
                    bq[i] = ((x / lsb).round() * lsb) as f32;
                }
                v.push(S {
                    b: bq,
                    o: [o[0] as f32, o[1] as f32, o[2] as f32],
                    ecl: th.eclipse as u8,
                });
            }
            let done = run.done.fetch_add((b - a) as u64, Ordering::Relaxed) + (b - a) as u64;
            (run.progress)(done, run.total);
            v
        })
        .collect();
    let samples: Vec<S> = samples.into_iter().flatten().collect();
    // Invalid samples: the first sample after each range change and a few at random.
    let mut invalid = vec![false; n];
    for k in glitch {
        invalid[k] = true;
    }
    let mut r = rng::stream(run.cfg.seed, &[rng::tag::FILL, sc_n, ii, day_abs as u64]);
    if n > 0 {
        for _ in 0..r.gen_range(2..7) {
            invalid[r.gen_range(0..n)] = true;
        }
    }
    // Keep the samples outside the gaps.
    let keep: Vec<usize> = (0..n).filter(|&k| !in_intervals(&ip.gaps, ts[k])).collect();
    let margin = (AUX_MARGIN_S * 1e9) as i64;
    let (lo, hi) = (run.day_t[d] - margin, run.day_t[d + 1] + margin);
    let hk = slice(&ip.hk_t, lo, hi);
    let sun = slice(&p.pulses_l1, lo, hi);
    let st = slice(&p.state_t, lo, hi);
    let date = run.dates[d];
    let l1day = L1Day {
        spacecraft: p.sc,
        instrument: m.instrument,
        date,
        version: VERSION,
        sensor1_azimuth_deg: m.sensor1_azimuth_deg,
        source: format!(
            "fgmcal simulator {} (phase {}, seed {})",
            env!("CARGO_PKG_VERSION"),
            run.cfg.phase,
            run.cfg.seed
        ),
        columns: L1Columns {
            epoch: keep.iter().map(|&k| ts[k]).collect(),
            b_123: keep
                .iter()
                .map(|&k| {
                    if invalid[k] {
                        [B123_FILL; 3]
                    } else {
                        samples[k].b
                    }
                })
                .collect(),
            range: keep.iter().map(|&k| range[k]).collect(),
            hk_epoch: ip.hk_t[hk.clone()].to_vec(),
            temp_sensor: ip.hk_temp[hk.clone()].to_vec(),
            temp_electronics: ip.hk_temp_e[hk.clone()].to_vec(),
            sun_epoch: p.pulses_l1[sun].to_vec(),
            state_epoch: p.state_t[st.clone()].to_vec(),
            pos_gse: p.state_pos[st.clone()].to_vec(),
            spin_axis_gse: p.state_axis[st].to_vec(),
        },
    };
    let l1_path = l1day.archive_path_as(&run.l1_root, run.cfg.l1_format);
    if let Err(errs) = l1::validate_day(&l1_path, &l1day) {
        let msg: Vec<String> = errs.iter().map(|e| e.to_string()).collect();
        return Err(SimError::Invalid(msg.join("; ")));
    }
    let hk_true = &ip.hk_true[hk.clone()];
    let tday = TruthDay {
        spacecraft: p.sc.to_string(),
        instrument: m.instrument.to_string(),
        date: date.format("%Y-%m-%d").to_string(),
        seed: run.cfg.seed.to_string(),
        phase: run.cfg.phase.to_string(),
        epoch: l1day.epoch.clone(),
        b_dmpa: keep
            .iter()
            .map(|&k| {
                let b = day.b_dmpa[k];
                [b[0] as f32, b[1] as f32, b[2] as f32]
            })
            .collect(),
        offsets: keep.iter().map(|&k| samples[k].o).collect(),
        range: l1day.range.clone(),
        active: keep.iter().map(|&k| day.active[k] as u8).collect(),
        eclipse: keep.iter().map(|&k| samples[k].ecl).collect(),
        sheath: keep.iter().map(|&k| day.sheath[k] as u8).collect(),
        invalid: keep.iter().map(|&k| invalid[k] as u8).collect(),
        hk_epoch: l1day.hk_epoch.clone(),
        temp_sensor_true: hk_true.iter().map(|h| h.temp).collect(),
        dtemp_dt_true: hk_true.iter().map(|h| h.dtemp_dt).collect(),
        temp_electronics_true: hk_true.iter().map(|h| h.temp_e).collect(),
        hk_eclipse: hk_true.iter().map(|h| h.eclipse as u8).collect(),
        o12_low: hk_true
            .iter()
            .zip(&ip.hk_o12[hk.clone()])
            .map(|(h, o)| [o[0] + h.h[0], o[1] + h.h[1]])
            .collect(),
        o12_adiabatic: ip.hk_o12[hk].to_vec(),
    };
    let truth_path = truth::truth_path(&run.truth_root, p.sc, m.instrument, date);
    let n_kept = keep.len() as u64;
    tx.send(WriteJob {
        l1_path: l1_path.clone(),
        l1: l1day,
        truth_path: truth_path.clone(),
        truth: tday,
    })
    .map_err(|_| writer_gone())?;
    Ok(DayOut {
        l1: l1_path,
        truth: truth_path,
        samples: n_kept,
    })
}

fn prior_path(root: &Path, sc: Spacecraft, inst: Instrument) -> PathBuf {
    root.join(sc.to_string())
        .join(inst.as_str())
        .join("cal")
        .join(format!("{sc}_{inst}_prior_cal_v{VERSION}.csv"))
}

fn write_inst_files(
    run: &Run,
    p: &ScPlan,
    ip: &InstPlan,
    jump_range: &[u8],
) -> Result<(PathBuf, PathBuf), SimError> {
    let m = &ip.model;
    let (sc, inst) = (p.sc, m.instrument);
    // Prior calibration.
    let valid_from = Tt2000(run.t_start);
    let table = CalTable {
        header: vec![
            ("sc".into(), sc.to_string()),
            ("inst".into(), inst.to_string()),
            ("version".into(), VERSION.to_string()),
            ("kind".into(), "prior".into()),
            (
                "software".into(),
                format!(
                    "fgmcal simulator {} seed {}",
                    env!("CARGO_PKG_VERSION"),
                    run.cfg.seed
                ),
            ),
        ],
        rows: vec![
            CalRow {
                valid_from,
                range: FieldRange::Low,
                params: m.prior_params(false),
                sigma: None,
            },
            CalRow {
                valid_from,
                range: FieldRange::High,
                params: m.prior_params(true),
                sigma: None,
            },
        ],
    };
    let csv = calcsv::format(&table)?;
    let pp = prior_path(&run.l1_root, sc, inst);
    atomic::write_bytes(&pp, csv.as_bytes())?;
    // Events.
    let (lo, hi) = (run.t_start, run.t_end);
    let overl = |a: i64, b: i64| b > lo && a < hi;
    let ev = TruthEvents {
        schema: events::EVENTS_SCHEMA.into(),
        version: events::EVENTS_VERSION.into(),
        spacecraft: sc.to_string(),
        instrument: inst.to_string(),
        phase: run.cfg.phase.to_string(),
        seed: run.cfg.seed,
        parameters: SimParameters {
            seed: run.cfg.seed,
            phase: run.cfg.phase.to_string(),
            start: run.cfg.start.format("%Y-%m-%d").to_string(),
            days: run.cfg.days,
            rate_slow: run.cfg.rate_slow,
            rate_fast: run.cfg.rate_fast,
            deflate: run.cfg.deflate,
            realism: run.cfg.realism,
            software: format!("fgmcal {}", env!("CARGO_PKG_VERSION")),
            orbit: run.design,
            tetra: orbit::tetra(sc.number()),
            attitude: p.attitude.clone(),
            field: run.field.clone(),
        },
        instrument_model: m.clone(),
        jumps: ip
            .jumps
            .iter()
            .zip(jump_range)
            .map(|(j, &r)| JumpEvent {
                time: Tt2000(j.tt2000).to_string(),
                tt2000: j.tt2000,
                d_o1: j.d_o[0],
                d_o2: j.d_o[1],
                cause: j.cause,
                orbit: j.orbit,
                range: r,
            })
            .collect(),
        eclipses: p
            .eclipses
            .iter()
            .filter(|e| overl(e.0, e.1))
            .map(|e| Interval::new(e.0, e.1))
            .collect(),
        umbrae: match &p.shade {
            Shade::Sharp(v) => v
                .iter()
                .filter(|e| overl(e.0, e.1))
                .map(|e| Some(Interval::new(e.0, e.1)))
                .collect(),
            Shade::Cone(v) => v
                .iter()
                .filter(|e| overl(e.start, e.end))
                .map(|e| e.umbra.map(|u| Interval::new(u.0, u.1)))
                .collect(),
        },
        manoeuvres: p
            .manoeuvres
            .iter()
            .map(|(k, mv)| ManoeuvreEvent {
                interval: Interval::new(mv.start_tt2000, mv.end_tt2000),
                orbit: *k,
                spin_period_step_s: mv.spin_period_step_s,
                axis_change_deg: geo::norm(mv.axis_rotation_rad).to_degrees(),
            })
            .collect(),
        perigees: (p.orbit.orbit_number(lo)..=p.orbit.orbit_number(hi))
            .map(|k| (k, p.orbit.perigee_time(k)))
            .filter(|&(_, t)| t >= lo && t < hi)
            .map(|(k, t)| PerigeeEvent {
                time: Tt2000(t).to_string(),
                tt2000: t,
                orbit: k,
            })
            .collect(),
        active_periods: run
            .actives
            .iter()
            .filter(|a| overl(a.start_tt2000, a.end_tt2000))
            .map(|a| ActiveEvent {
                interval: Interval::new(a.start_tt2000, a.end_tt2000),
                intensity: a.intensity,
            })
            .collect(),
        gaps: ip.gaps.iter().map(|g| Interval::new(g.0, g.1)).collect(),
        roi: p
            .roi
            .iter()
            .filter(|r| overl(r.0, r.1))
            .map(|r| Interval::new(r.0, r.1))
            .collect(),
        missing_pulses: p
            .missing_pulses
            .iter()
            .copied()
            .filter(|&t| t >= lo && t < hi)
            .collect(),
        waves: run
            .waves
            .iter()
            .filter(|w| overl(w.start(), w.end()))
            .copied()
            .collect(),
    };
    let json = serde_json::to_vec_pretty(&ev).map_err(|e| SimError::Invalid(e.to_string()))?;
    let evp = truth::events_path(&run.truth_root, sc, inst);
    atomic::write_bytes(&evp, &json)?;
    Ok((pp, evp))
}
