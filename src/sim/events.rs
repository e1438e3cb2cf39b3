//! `<sc>_<inst>_truth_events.json`: the discrete truth of a run for one instrument.

use super::attitude::Attitude;
use super::field::FieldModel;
use super::fluct::WavePacket;
use super::instrument::{InstModel, JumpCause};
use super::orbit::{OrbitDesign, Tetra};
use super::realism::Realism;
use super::SimError;
use crate::time::Tt2000;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const EVENTS_SCHEMA: &str = "fgmcal/sim-events";
pub const EVENTS_VERSION: &str = "1.1.0";

/// A time interval [start, end), TT2000 ns with ISO 8601 UTC for reading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub start: String,
    pub end: String,
    pub start_tt2000: i64,
    pub end_tt2000: i64,
    pub duration_s: f64,
}

impl Interval {
    pub fn new(a: i64, b: i64) -> Self {
        Interval {
            start: Tt2000(a).to_string(),
            end: Tt2000(b).to_string(),
            start_tt2000: a,
            end_tt2000: b,
            duration_s: (b - a) as f64 * 1e-9,
        }
    }
    pub fn contains(&self, t: i64) -> bool {
        t >= self.start_tt2000 && t < self.end_tt2000
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JumpEvent {
    pub time: String,
    pub tt2000: i64,
    /// Step of the low-range O1 and O2, nT.
    pub d_o1: f64,
    pub d_o2: f64,
    pub cause: JumpCause,
    pub orbit: i64,
    /// Field range of the instrument at the jump (0 low, 1 high).
    pub range: u8,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManoeuvreEvent {
    #[serde(flatten)]
    pub interval: Interval,
    pub orbit: i64,
    pub spin_period_step_s: f64,
    pub axis_change_deg: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerigeeEvent {
    pub time: String,
    pub tt2000: i64,
    /// The orbit that starts at this perigee.
    pub orbit: i64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActiveEvent {
    #[serde(flatten)]
    pub interval: Interval,
    pub intensity: f64,
}

/// The run's parameters, enough to regenerate it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SimParameters {
    pub seed: u64,
    pub phase: String,
    pub start: String,
    pub days: u32,
    pub rate_slow: f64,
    pub rate_fast: f64,
    pub deflate: Option<i32>,
    /// Hard-realism items of the run (absent before 1.1.0: none).
    #[serde(default)]
    pub realism: Realism,
    pub software: String,
    pub orbit: OrbitDesign,
    pub tetra: Tetra,
    pub attitude: Attitude,
    pub field: FieldModel,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TruthEvents {
    pub schema: String,
    pub version: String,
    pub spacecraft: String,
    pub instrument: String,
    pub phase: String,
    pub seed: u64,
    pub parameters: SimParameters,
    /// The instrument: true sensor-model parameters, offset model, thermal model,
    /// noise, quantisation, ranging, prior.
    pub instrument_model: InstModel,
    pub jumps: Vec<JumpEvent>,
    /// Shadow passages, first loss of sunlight to full sunlight (with the sharp umbra,
    /// the umbra itself).
    pub eclipses: Vec<Interval>,
    /// The umbra inside each passage, in the same order (None: a penumbral eclipse).
    #[serde(default)]
    pub umbrae: Vec<Option<Interval>>,
    pub manoeuvres: Vec<ManoeuvreEvent>,
    pub perigees: Vec<PerigeeEvent>,
    pub active_periods: Vec<ActiveEvent>,
    /// Intervals without samples of this instrument.
    pub gaps: Vec<Interval>,
    /// Fast-survey intervals (r ≥ 9 RE).
    pub roi: Vec<Interval>,
    /// True times of the sun pulses missing from L1 (`pulse_jitter`), TT2000 ns.
    #[serde(default)]
    pub missing_pulses: Vec<i64>,
    /// Compressional wave packets overlapping the run (`waves`).
    #[serde(default)]
    pub waves: Vec<WavePacket>,
}

/// Read an events file.
pub fn read_events(path: &Path) -> Result<TruthEvents, SimError> {
    let text = std::fs::read_to_string(path).map_err(|e| SimError::Read {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    let ev: TruthEvents = serde_json::from_str(&text).map_err(|e| SimError::Read {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    if ev.schema != EVENTS_SCHEMA {
        return Err(SimError::Read {
            path: path.to_path_buf(),
            detail: format!("schema '{}', expected '{EVENTS_SCHEMA}'", ev.schema),
        });
    }
    Ok(ev)
}
