//! `fgmcal simulate`: a simulated L1 archive with ground truth.

use chrono::NaiveDate;
use fgmcal::sim::{simulate, Phase, Realism, SimConfig};
use fgmcal::types::{Instrument, Spacecraft};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder: the archive goes to OUT/l1, the truth to OUT/truth.
    #[arg(long)]
    out: PathBuf,
    /// Mission phase: 1a (dayside apogee, no eclipses) or 1x (nightside, eclipses).
    #[arg(long, default_value = "1x")]
    phase: Phase,
    /// First UTC day, YYYY-MM-DD.
    #[arg(long, default_value = "2016-07-01")]
    start: NaiveDate,
    /// Number of days.
    #[arg(long, default_value_t = 7)]
    days: u32,
    /// Spacecraft, comma-separated (default all four).
    #[arg(long, value_delimiter = ',')]
    spacecraft: Vec<Spacecraft>,
    /// Instruments, comma-separated (default afg,dfg).
    #[arg(long, value_delimiter = ',')]
    instruments: Vec<Instrument>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// How hard the simulated sky is: easy (default), hard (every item), or a
    /// comma-separated list of prior_errors, pulse_jitter, penumbra, albedo, waves,
    /// long_eclipses, param_drift (docs/simulator.md). The easy sky's shadow has no
    /// penumbra, and the temperature model takes its eclipse edges from the
    /// ephemeris: judge accuracy in and after eclipses on `hard` (or at least
    /// `penumbra`).
    #[arg(long, default_value = "easy")]
    realism: Realism,
    /// Samples per second outside the ROI.
    #[arg(long, default_value_t = 8.0)]
    rate_slow: f64,
    /// Samples per second inside the ROI.
    #[arg(long, default_value_t = 16.0)]
    rate_fast: f64,
    /// zlib level of the NetCDF files (0: uncompressed).
    #[arg(long, default_value_t = 1)]
    deflate: i32,
    /// Encoding of the L1 files: nc (NetCDF-4) or cdf (contract §2a, GZIP at --deflate).
    #[arg(long, default_value = "nc")]
    l1_format: fgmcal::l1::L1Format,
    /// Storms placed on the run's eclipses where the temperature model is hardest to
    /// constrain: none (default) or thin-ends (the archive ends a few hours after its
    /// longest eclipse, under storms; storms after the first exit; one eclipse with no
    /// good interval; docs/simulator.md, "Thin data").
    #[arg(long, default_value = "none")]
    scenario: String,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> i32 {
    let mut cfg = SimConfig::new(a.out.clone(), a.phase, a.start, a.days);
    if !a.spacecraft.is_empty() {
        cfg.spacecraft = a.spacecraft;
    }
    if !a.instruments.is_empty() {
        cfg.instruments = a.instruments;
    }
    cfg.seed = a.seed;
    cfg.realism = a.realism;
    cfg.rate_slow = a.rate_slow;
    cfg.rate_fast = a.rate_fast;
    cfg.deflate = (a.deflate > 0).then_some(a.deflate);
    cfg.l1_format = a.l1_format;
    cfg.scenario = match fgmcal::sim::Scenario::named(&a.scenario, a.days) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: --scenario {e}");
            return 2;
        }
    };
    let pb = crate::cli::progress(1, "simulate");
    let t = std::time::Instant::now();
    let r = simulate(&cfg, &|done, total| {
        pb.set_length(total.max(1));
        pb.set_position(done);
    });
    pb.finish_and_clear();
    match r {
        Ok(s) => {
            if a.json {
                if let Err(rc) = crate::cli::print_json(&s) {
                    return rc;
                }
            } else {
                println!(
                    "simulated {} L1 files ({} samples) and {} truth files in {:.1} s under {}",
                    s.l1_files.len(),
                    s.samples,
                    s.truth_files.len(),
                    t.elapsed().as_secs_f64(),
                    a.out.display()
                );
                println!(
                    "truth: {} eclipses, {} offset jumps, {} active periods, {} data gaps",
                    s.eclipses, s.jumps, s.active_periods, s.gaps
                );
            }
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
}
