//! The in-house CDF codec: features, L1 as CDF, malformed input, the real MMS file.

mod features;
mod fuzz_regressions;
mod l1;
mod malformed;
mod realfile;
mod roundtrip;
