//! The provenance record and `fgmcal audit`.

mod audit;
mod record;
