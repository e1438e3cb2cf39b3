//! NASA CDF v3 reader and writer (in-house: no Rust crate writes CDF).
