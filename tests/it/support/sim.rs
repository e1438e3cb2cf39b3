//! Helpers shared by the simulator tests.

use fgmcal::sim::{simulate, Phase, SimConfig, SimSummary};
use fgmcal::types::{Instrument, Spacecraft};
use std::path::{Path, PathBuf};

pub fn cfg(
    out: &Path,
    phase: Phase,
    start: &str,
    days: u32,
    sc: &[u8],
    inst: &[Instrument],
) -> SimConfig {
    let start = chrono::NaiveDate::parse_from_str(start, "%Y-%m-%d").unwrap();
    let mut c = SimConfig::new(out.to_path_buf(), phase, start, days);
    c.spacecraft = sc.iter().map(|&n| Spacecraft::new(n).unwrap()).collect();
    c.instruments = inst.to_vec();
    c.rate_slow = 1.0;
    c.rate_fast = 2.0;
    c
}

pub fn run(c: &SimConfig) -> SimSummary {
    simulate(c, &|_, _| {}).unwrap()
}

pub fn nc_files(s: &SimSummary) -> Vec<PathBuf> {
    s.l1_files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "nc"))
        .cloned()
        .collect()
}

/// Spin phase at t from sun pulses (linear between pulses, contract §3).
pub fn spin_phase(pulses: &[i64], t: i64) -> f64 {
    let k = pulses.partition_point(|&p| p <= t) - 1;
    2.0 * std::f64::consts::PI * (t - pulses[k]) as f64 / (pulses[k + 1] - pulses[k]) as f64
}
