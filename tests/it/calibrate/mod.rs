//! The calibration chain, its flags, and L2 against the true field.

mod chain;
mod flags;
mod truth;
