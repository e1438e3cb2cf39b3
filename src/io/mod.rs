//! File formats. This layer knows formats, not science.
pub mod cdf;
