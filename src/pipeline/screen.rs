//! Screening before a run, and the sample accounting after it.
//!
//! Every chosen L1 file of an instrument is validated once before the stages
//! start. A file that breaks a rule is left out — its day becomes a gap — and
//! reported with its errors, so that one bad day never stops the rest of an
//! archive (nor the neighbours that would read its aux margins).

use super::products_day::DayProduct;
use crate::calibrate::FlagCounts;
use crate::catalogue::{Known, Screened};
use crate::io::stamp::{read_stable, stamp};
use crate::l1::{
    check_unambiguous, read_day, read_epoch_range, Archive, L1Error, L1Rule, L1Warning,
};
use crate::products::Level;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    /// Of those, files unchanged since a run screened them: their outcome is the
    /// catalogue's (`--reread` screens every file again).
    #[serde(default)]
    pub files_remembered: usize,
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

/// What screening found of one file, as the catalogue keeps it.
#[derive(Clone, Debug, Serialize, Deserialize)]
enum Outcome {
    Accepted {
        samples: usize,
        warnings: Vec<L1Warning>,
    },
    Rejected {
        samples: Option<usize>,
        errors: Vec<L1Error>,
    },
}

/// The rules' identity: another build may judge a file otherwise.
fn rules() -> String {
    let s = crate::provenance::Software::this();
    format!("{} {}", s.version, s.revision)
}

/// Screen one file: decode it with the contract's checks and hash it, under one
/// stamp (a row is kept only where the file did not change while read).
fn screen_file(path: &Path, rules: &str) -> (Outcome, Option<Screened>) {
    let read = || -> Result<_, std::convert::Infallible> {
        let outcome = match read_day(path) {
            Ok(r) => Outcome::Accepted {
                samples: r.day.epoch.len(),
                warnings: r.warnings,
            },
            Err(e) => Outcome::Rejected {
                samples: read_epoch_range(path).ok().map(|(t, _)| t.len()),
                errors: e.0,
            },
        };
        // An ambiguous file was not decoded at all: nothing to remember.
        let ambiguous = matches!(&outcome, Outcome::Rejected { errors, .. }
            if errors.iter().any(|e| e.rule == L1Rule::AmbiguousVersion));
        let hashed = (!ambiguous)
            .then(|| crate::provenance::hash_file(path).ok())
            .flatten();
        Ok((outcome, hashed))
    };
    let ((outcome, hashed), st) = match read_stable(path, read) {
        Ok(x) => x,
        Err(never) => match never {},
    };
    let row = (|| {
        let (st, (sha256, size)) = (st?, hashed?);
        crate::provenance::remember_input_hash(path, st, &sha256, size);
        Some(Screened {
            path: std::path::absolute(path)
                .ok()?
                .to_string_lossy()
                .into_owned(),
            stamp: st,
            software: rules.to_string(),
            sha256,
            size,
            outcome: serde_json::to_string(&outcome).ok()?,
        })
    })();
    (outcome, row)
}

/// The remembered outcome of `path`, where its stamp and the rules are those it
/// was screened under. The one rule that looks beside the file is checked again;
/// where it fails, the file is screened anew (which reports it).
fn remembered(path: &Path, known: &Known, rules: &str) -> Option<Outcome> {
    let st = stamp(path)?;
    let abs = std::path::absolute(path).ok()?;
    let row = known.screened(&abs.to_string_lossy(), &st, rules)?;
    check_unambiguous(path).ok()?;
    let outcome: Outcome = serde_json::from_str(&row.outcome).ok()?;
    crate::provenance::remember_input_hash(path, st, &row.sha256, row.size);
    Some(outcome)
}

/// Whether the screening of the L1 file at `path` is in `known` under its present
/// stamp and this build's rules (the plan then takes it without reading the file).
pub fn is_remembered(path: &Path, known: &Known) -> bool {
    remembered(path, known, &rules()).is_some()
}

/// Screen `paths` (in parallel), as [`screen`] does each file, for the catalogue or
/// a screening task's results; a file that cannot be remembered (an ambiguous day,
/// or one that changed while read) has no row and is screened again by the plan.
pub fn screen_rows(paths: &[PathBuf]) -> Vec<Screened> {
    let rules = rules();
    paths
        .par_iter()
        .filter_map(|p| screen_file(p, &rules).1)
        .collect()
}

/// What [`screen`] found, and the screenings it made anew, for the catalogue.
pub struct Screening {
    pub archive: Archive,
    pub check: InputCheck,
    pub new_rows: Vec<Screened>,
}

/// Validate every day of (sc, inst); return the archive without the refused days.
/// A file whose stamp is that of a screening in `known` is not decoded again.
pub fn screen(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
    known: Option<&Known>,
) -> Screening {
    let mut out = archive.clone();
    let mut check = InputCheck::default();
    let mut new_rows = Vec::new();
    let Some(days) = out.days.get_mut(&(sc, inst)) else {
        return Screening {
            archive: out,
            check,
            new_rows,
        };
    };
    let files: Vec<(NaiveDate, PathBuf)> = days.iter().map(|(d, f)| (*d, f.path.clone())).collect();
    let rules = rules();
    // Each decoded day is reduced to its count and warnings at once: holding the
    // days would make memory grow with the archive.
    let results: Vec<_> = files
        .par_iter()
        .map(
            |(d, p)| match known.and_then(|k| remembered(p, k, &rules)) {
                Some(o) => (*d, p.clone(), o, None, true),
                None => {
                    let (o, row) = screen_file(p, &rules);
                    (*d, p.clone(), o, row, false)
                }
            },
        )
        .collect();
    check.files_checked = results.len();
    for (date, path, outcome, row, kept) in results {
        new_rows.extend(row);
        check.files_remembered += usize::from(kept);
        match outcome {
            Outcome::Accepted { samples, warnings } => {
                check.files_accepted += 1;
                check.samples.insert(date, samples);
                check.warnings.extend(warnings);
            }
            Outcome::Rejected { samples, errors } => {
                days.remove(&date);
                check.rejected.push(RejectedFile {
                    path,
                    date,
                    samples,
                    errors,
                });
            }
        }
    }
    Screening {
        archive: out,
        check,
        new_rows,
    }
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
    pub fn of(level: Level, input: &InputCheck, products: &[DayProduct]) -> SampleAccounting {
        let mut a = SampleAccounting {
            level: level.as_str().to_string(),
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
            ("uncertain_calibration", flags.uncertain),
        ] {
            a.flagged.insert(k.into(), v);
        }
        a.balanced = a.samples_read
            == a.samples_written + a.samples_unchanged + a.dropped.values().sum::<usize>();
        a
    }
}
