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
mod config;
mod context;
pub mod drift;
pub mod events;
pub mod field;
pub mod fluct;
pub mod geo;
mod inst_day;
mod inst_files;
mod inst_plan;
pub mod instrument;
pub mod orbit;
pub mod realism;
mod rng;
mod run;
mod sc_day;
mod sc_plan;
pub mod scenario;
pub mod score;
pub mod thermal;
mod writer;

pub use crate::io::truth;

pub use config::{Phase, SimConfig, SimError, SimSummary};
pub use events::{read_events, TruthEvents};
pub use realism::Realism;
pub use run::simulate;
pub use scenario::Scenario;
pub use truth::{read_truth_day, TruthDay};

use crate::types::{Instrument, Version};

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

fn sorted_unique<T: Ord + Copy>(v: &[T]) -> Vec<T> {
    let mut v = v.to_vec();
    v.sort();
    v.dedup();
    v
}

fn slice(t: &[i64], lo: i64, hi: i64) -> std::ops::Range<usize> {
    t.partition_point(|&x| x < lo)..t.partition_point(|&x| x < hi)
}

fn inst_id(inst: Instrument) -> u64 {
    match inst {
        Instrument::Afg => 0,
        Instrument::Dfg => 1,
    }
}
