//! The calibration tables: their blocks, their grid bound, compression.

mod blocks;
mod compress_random;
mod grid;
