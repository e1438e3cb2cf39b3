//! Dynamic spin-plane offsets of the MMS fluxgate magnetometer.
//!
//! Pure science core, no file I/O: arrays in, plain structs out.
//!
//! * [`make_intervals`] cuts a stretch of samples into ~15 min intervals of whole
//!   spins and records why an interval must not be used ([`RejectReason`]).
//! * [`estimate_interval`] finds the residual spin-plane offset `d = (d_x, d_y)` in the
//!   spinning OMB frame that removes the spin tone from `|B⊥|`, with a calibrated
//!   error estimate derived from the background spectrum next to the spin frequency.
//! * [`to_sensor_offsets`] maps `d` through the spin-plane block of `M⁻¹` to sensor
//!   offsets `O1`, `O2`, propagating the covariance.
//! * [`synth`] is a deterministic synthetic-data generator used by the tests and the
//!   benchmark (kept in the library so both can share it).
//!
//! Times are `f64` seconds on any linear time scale (e.g. TT2000 ns / 1e9 relative to
//! an epoch near the data, see [`tt2000_to_seconds`]). The method is derived in
//! `docs/offsets.md`.

// Negated comparisons (`!(x > 0.0)`) are used on purpose throughout: they are true
// for NaN, which must be rejected together with out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Small dense/banded matrix code reads better with explicit indices.
#![allow(clippy::needless_range_loop)]

mod basis;
mod estimator;
mod harmonics;
mod intervals;
mod row;
mod sensor;
mod spectrum;
pub mod spintone;
pub mod synth;

pub use estimator::{
    estimate_interval, EstimatorConfig, InitialGuess, Nuisance, OffsetEstimate, SpinFit,
};
pub use harmonics::{interval_harmonics, HarmonicConfig, SpinHarmonics};
pub use intervals::{make_intervals, Interval, IntervalConfig};
pub use row::IntervalRow;
pub use sensor::{to_sensor_offsets, SensorOffsets};

use serde::{Deserialize, Serialize};

/// Errors for misuse of the API (inconsistent array lengths, unsorted times, invalid
/// configuration, singular calibration matrix). Poor *data* never yields an error:
/// it yields a [`RejectReason`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OffsetError {
    /// Two arrays that must have the same length do not.
    #[error("length mismatch: {what} has {got} elements, expected {expected}")]
    LengthMismatch {
        /// Which argument.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The expected length.
        expected: usize,
    },
    /// A time array is not finite and strictly increasing.
    #[error("{what} must be finite and strictly increasing (first violation at index {index})")]
    NotIncreasing {
        /// Which argument.
        what: &'static str,
        /// First offending index.
        index: usize,
    },
    /// A configuration value is out of its domain.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The calibration matrix (or its spin-plane block) cannot be inverted.
    #[error("singular calibration matrix: {0}")]
    SingularMatrix(String),
}

/// Why an interval must not be used for a spin-plane offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RejectReason {
    /// A gap between consecutive samples (or at an interval edge) exceeds the
    /// configured multiple of the sample cadence.
    DataGap {
        /// Longest gap found, s.
        max_gap_s: f64,
    },
    /// The instrument range changes inside the interval.
    RangeChange,
    /// The range is not the one required by the configuration.
    WrongRange {
        /// The range found.
        range: u8,
    },
    /// Too many fill/invalid/non-finite samples.
    TooManyInvalid {
        /// Fraction of invalid samples.
        fraction: f64,
    },
    /// A spin lies outside the allowed period window or differs from the interval
    /// median by more than the tolerance.
    SpinPeriodOffNominal {
        /// The worst spin period, s.
        period_s: f64,
        /// Median spin period of the interval, s.
        median_s: f64,
    },
    /// The interval is shorter than the configured minimum duration.
    TooShort {
        /// Duration, s.
        duration_s: f64,
    },
    /// Fewer whole spins than required.
    TooFewSpins {
        /// Number of whole spins.
        spins: usize,
    },
    /// The spin-plane field is too weak for the first-order model.
    WeakSpinPlaneField {
        /// Median `|B⊥|` of the corrected data, nT.
        median_bperp_nt: f64,
    },
    /// The iteration did not converge.
    NotConverged {
        /// Iterations done.
        iterations: usize,
    },
    /// The normal equations are singular (no usable spin-plane rotation).
    DegenerateGeometry,
    /// Too few spectral bins next to the spin frequency to estimate the background.
    InsufficientSpectrum,
    /// The error estimate exceeds the threshold ("active" interval).
    SigmaTooLarge {
        /// Larger of the two per-component σ, nT.
        sigma_nt: f64,
        /// Configured threshold, nT.
        threshold_nt: f64,
    },
    /// The despun field has a counter-rotating line at the spin frequency: the tone
    /// comes (at least partly) from a wave near f_s, not from an offset.
    SpinLineNotOffset {
        /// Amplitude of the counter-rotating line, nT.
        counter_nt: f64,
        /// Its 1σ per component, nT.
        sigma_nt: f64,
    },
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            RejectReason::DataGap { max_gap_s } => write!(f, "data gap of {max_gap_s:.3} s"),
            RejectReason::RangeChange => write!(f, "range change inside the interval"),
            RejectReason::WrongRange { range } => write!(f, "wrong range {range}"),
            RejectReason::TooManyInvalid { fraction } => {
                write!(f, "{:.2} % invalid samples", 100.0 * fraction)
            }
            RejectReason::SpinPeriodOffNominal { period_s, median_s } => write!(
                f,
                "spin period {period_s:.4} s off nominal (interval median {median_s:.4} s)"
            ),
            RejectReason::TooShort { duration_s } => {
                write!(f, "interval too short ({duration_s:.1} s)")
            }
            RejectReason::TooFewSpins { spins } => write!(f, "only {spins} whole spins"),
            RejectReason::WeakSpinPlaneField { median_bperp_nt } => write!(
                f,
                "spin-plane field too weak (median |B_perp| = {median_bperp_nt:.3} nT)"
            ),
            RejectReason::NotConverged { iterations } => {
                write!(f, "no convergence after {iterations} iterations")
            }
            RejectReason::DegenerateGeometry => write!(f, "singular normal equations"),
            RejectReason::InsufficientSpectrum => {
                write!(f, "too few spectral bins near the spin frequency")
            }
            RejectReason::SigmaTooLarge {
                sigma_nt,
                threshold_nt,
            } => write!(
                f,
                "error estimate {:.1} pT exceeds threshold {:.1} pT",
                1e3 * sigma_nt,
                1e3 * threshold_nt
            ),
            RejectReason::SpinLineNotOffset {
                counter_nt,
                sigma_nt,
            } => write!(
                f,
                "counter-rotating spin line of {:.1} pT (σ {:.1} pT): a wave near the spin frequency",
                1e3 * counter_nt,
                1e3 * sigma_nt
            ),
        }
    }
}

/// Convert TT2000 nanoseconds to `f64` seconds relative to `epoch_tt2000`.
///
/// Using an epoch near the data keeps sub-microsecond resolution in the `f64`.
pub fn tt2000_to_seconds(t: &[i64], epoch_tt2000: i64) -> Vec<f64> {
    t.iter()
        .map(|&x| (x.wrapping_sub(epoch_tt2000)) as f64 * 1e-9)
        .collect()
}

/// Median of a slice (NaN-free input; returns NaN for an empty slice). Reorders `v`.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    let (lower, mid, _) = v.select_nth_unstable_by(n / 2, |a, b| a.total_cmp(b));
    let mid = *mid;
    if n % 2 == 1 {
        mid
    } else {
        let below = lower.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (below + mid)
    }
}

/// The checks every per-interval entry point makes on its arrays: one field per
/// time, both time arrays finite and strictly increasing.
pub(crate) fn check_interval_inputs(
    times: &[f64],
    b_omb: &[[f64; 3]],
    spin_boundaries: &[f64],
) -> Result<(), OffsetError> {
    if b_omb.len() != times.len() {
        return Err(OffsetError::LengthMismatch {
            what: "b_omb",
            got: b_omb.len(),
            expected: times.len(),
        });
    }
    check_increasing("times", times)?;
    check_increasing("spin_boundaries", spin_boundaries)
}

/// Check that `t` is finite and strictly increasing.
pub(crate) fn check_increasing(what: &'static str, t: &[f64]) -> Result<(), OffsetError> {
    for (i, w) in t.windows(2).enumerate() {
        if !(w[1] > w[0]) || !w[0].is_finite() || !w[1].is_finite() {
            return Err(OffsetError::NotIncreasing { what, index: i + 1 });
        }
    }
    if t.len() == 1 && !t[0].is_finite() {
        return Err(OffsetError::NotIncreasing { what, index: 0 });
    }
    Ok(())
}
