//! The simulator: its archive, determinism, a week, the committed test archive.

mod archive;
mod determinism;
mod drift;
mod testdata_determinism;
mod week;
