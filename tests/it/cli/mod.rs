//! The command line: what a newcomer meets, `fgmcal diff`, the TOML configuration.

mod config_toml;
mod diff;
mod newcomer;
