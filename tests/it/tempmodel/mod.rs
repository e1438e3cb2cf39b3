//! The temperature model: awkward inputs, synthetic truth, the committed and hard archives.

mod chain_truth;
mod eclipse_spread;
mod edges_hard;
mod inputs;
mod sigma_thin;
mod synthetic;
