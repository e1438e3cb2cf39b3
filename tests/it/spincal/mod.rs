//! The in-flight spin-harmonic calibration: the harmonic equations on synthetic
//! rotations (docs/spin-harmonics.md).

mod chain;
mod harmonics;
