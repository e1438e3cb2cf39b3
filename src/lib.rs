//! fgmcal: MMS FGM calibration archive processor.
pub mod io;
