//! fgmcal: MMS FGM calibration archive processor.
//!
//! Data flows one way: `l1` → `orbit` → `offsets` → `tempmodel` → `table` →
//! `calibrate` → `products` → `provenance`; `io` and `schema` hold every file format,
//! `sim` writes simulated archives beside the chain.
pub mod calibrate;
pub mod io;
pub mod l1;
pub mod schema;
pub mod sensor;
pub mod table;
pub mod time;
pub mod types;
