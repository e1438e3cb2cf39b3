//! Screening before a run, and the sample accounting after it.
//!
//! Every chosen L1 file of an instrument is validated once before the stages
//! start. A file that breaks a rule is left out — its day becomes a gap — and
//! reported with its errors, so that one bad day never stops the rest of an
//! archive (nor the neighbours that would read its aux margins).

use super::products_day::DayProduct;
use crate::calibrate::FlagCounts;
use crate::l1::{read_day, read_epoch_range, Archive, L1Error, L1Warning};
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// An L1 file left out of the run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RejectedFile {
    pub path: PathBuf,
    pub date: NaiveDate,
    /// Samples in its `epoch`, where that much could still be read.
    pub samples: Option<usize>,
    pub errors: Vec<L1Error>,
}

/// What screening found for one instrument.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct InputCheck {
    pub files_checked: usize,
    pub files_accepted: usize,
    pub rejected: Vec<RejectedFile>,
    /// Warnings of the accepted files (their products flag what they name).
    pub warnings: Vec<L1Warning>,
    /// Field samples of each accepted day's file.
    pub samples: BTreeMap<NaiveDate, usize>,
}

impl InputCheck {
    /// Add the warnings that only whole spans show, once each.
    pub fn add_span_warnings(&mut self, products: &[DayProduct]) {
        for w in products.iter().flat_map(|p| &p.warnings) {
            if !self.warnings.contains(w) {
                self.warnings.push(w.clone());
            }
        }
    }
}

/// Validate every day of (sc, inst); return the archive without the refused days.
pub fn screen(archive: &Archive, sc: Spacecraft, inst: Instrument) -> (Archive, InputCheck) {
    let mut out = archive.clone();
    let mut check = InputCheck::default();
    let Some(days) = out.days.get_mut(&(sc, inst)) else {
        return (out, check);
    };
    let files: Vec<(NaiveDate, PathBuf)> = days.iter().map(|(d, f)| (*d, f.path.clone())).collect();
    // Each decoded day is reduced to its count and warnings at once: holding the
    // days would make memory grow with the archive.
    let results: Vec<_> = files
        .par_iter()
        .map(|(d, p)| {
            let r = read_day(p).map(|r| (r.day.epoch.len(), r.warnings));
            (*d, p.clone(), r)
        })
        .collect();
    check.files_checked = results.len();
    for (date, path, r) in results {
        match r {
            Ok((n, warnings)) => {
                check.files_accepted += 1;
                check.samples.insert(date, n);
                check.warnings.extend(warnings);
            }
            Err(e) => {
                days.remove(&date);
                let samples = read_epoch_range(&path).ok().map(|(t, _)| t.len());
                check.rejected.push(RejectedFile {
                    path,
                    date,
                    samples,
                    errors: e.0,
                });
            }
        }
    }
    (out, check)
}

/// Where the samples of one product level went. Every sample read from L1 is
/// written, still in an up-to-date product, or dropped with its reason:
/// `samples_read == samples_written + samples_unchanged + Σ dropped`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SampleAccounting {
    pub level: String,
    pub days_written: usize,
    pub days_unchanged: usize,
    pub samples_read: usize,
    pub samples_written: usize,
    /// In products that were up to date and not rewritten.
    pub samples_unchanged: usize,
    /// Reason → samples: `rejected_file` (its file broke a rule), `outside_day`.
    pub dropped: BTreeMap<String, usize>,
    /// Files refused whose sample count could not be read at all.
    pub rejected_files_uncounted: usize,
    /// Flag reason → written samples carrying it (a sample may carry several).
    pub flagged: BTreeMap<String, usize>,
    /// Written samples with any flag.
    pub flagged_any: usize,
    pub balanced: bool,
}

impl SampleAccounting {
    pub fn of(level: &str, input: &InputCheck, products: &[DayProduct]) -> SampleAccounting {
        let mut a = SampleAccounting {
            level: level.to_string(),
            ..Default::default()
        };
        let mut flags = FlagCounts::default();
        for p in products {
            if p.skipped {
                a.days_unchanged += 1;
                let n = input.samples.get(&p.date).copied().unwrap_or(0);
                a.samples_read += n;
                a.samples_unchanged += n;
            } else {
                a.days_written += 1;
                a.samples_read += p.read;
                a.samples_written += p.samples;
                *a.dropped.entry("outside_day".into()).or_default() += p.dropped_outside;
                a.flagged_any += p.flagged;
                flags = flags.add(&p.flags);
            }
        }
        a.dropped.entry("outside_day".into()).or_default();
        let rejected = a.dropped.entry("rejected_file".into()).or_default();
        for r in &input.rejected {
            match r.samples {
                Some(n) => {
                    *rejected += n;
                    a.samples_read += n;
                }
                None => a.rejected_files_uncounted += 1,
            }
        }
        for (k, v) in [
            ("fill", flags.fill),
            ("saturated_b1", flags.saturated[0]),
            ("saturated_b2", flags.saturated[1]),
            ("saturated_b3", flags.saturated[2]),
            ("range_change", flags.range_change),
            ("no_calibration", flags.no_calibration),
            ("no_spin_phase", flags.no_spin_phase),
            ("no_attitude", flags.no_attitude),
        ] {
            a.flagged.insert(k.into(), v);
        }
        a.balanced = a.samples_read
            == a.samples_written + a.samples_unchanged + a.dropped.values().sum::<usize>();
        a
    }
}
