//! fgmcal: MMS FGM calibration archive processor.
//!
//! Data flows one way: `l1` → `orbit` (and `shadow`, the eclipses) → `offsets` → `tempmodel` → `table` →
//! `calibrate` → `products` → `provenance`; `io` and `schema` hold every file format,
//! `sim` writes simulated archives beside the chain.
pub mod calibrate;
pub mod catalogue;
pub mod config;
pub mod io;
pub mod l1;
pub mod linalg;
pub mod offsets;
pub mod orbit;
pub mod pipeline;
pub mod plot;
pub mod prelim;
pub mod products;
pub mod provenance;
pub mod report;
pub mod schema;
pub mod sensor;
pub mod shadow;
pub mod sim;
pub mod spincal;
pub mod table;
pub mod tempmodel;
pub mod time;
pub mod types;
