//! Dynamic spin-plane offsets: the estimator, the intervals, against truth.

mod estimator;
mod intervals;
mod truth;
