//! The one thread that writes the files: all NetCDF writing happens there.

use super::config::SimError;
use super::truth::{self, TruthDay};
use crate::l1::{self, L1Day, L1Format};
use std::path::PathBuf;
use std::sync::mpsc::Receiver;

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

/// Writes every day received until the senders are gone.
pub(super) fn write_days(
    rx: Receiver<WriteJob>,
    deflate: Option<i32>,
    l1_format: L1Format,
) -> Result<(), SimError> {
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
}
