//! fgmcal: MMS FGM calibration archive processor.
pub mod io;
pub mod offsets;
pub mod orbit;
