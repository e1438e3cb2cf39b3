//! What a run is asked for and what it reports: the mission phase, the
//! configuration and its check, the summary and the errors.

use super::realism::Realism;
use super::scenario::Scenario;
use crate::io::IoError;
use crate::l1;
use crate::time::TimeError;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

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

pub(super) fn validate(cfg: &SimConfig) -> Result<(), SimError> {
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
