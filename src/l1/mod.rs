//! L1 input (contract `../shared/contract/L1.md`): the daily file model, the archive
//! layout, the prior calibration, and validation of every rule. Names, types, dims,
//! units and limits come from `schemas/l1.json`.

mod archive;
mod columns;
mod decoded;
mod error;
mod prior;
mod read;
mod read_cdf;
mod read_nc;
mod span;
mod validate;
mod write_cdf;

pub use archive::{
    parse_l1_name, parse_prior_name, same_version_other_format, Archive, DayFile, Ignored,
    L1Format, L1Name, NoL1Files, LAYOUT,
};
pub use columns::L1Columns;
pub use error::{L1Error, L1Errors, L1Rule, L1Warning, WarnRule};
pub use prior::{parse_prior, read_prior};
pub use read::{
    check_unambiguous, read_day, read_day_aux, read_epoch_range, read_field, read_hk, read_state,
    read_sun, L1Read,
};
pub use read_nc::check_hdf5_container;
pub use span::{load_span, load_span_cached, AuxFilter, DayCache, L1Span};
pub use validate::validate_day;
pub use write_cdf::write_day_cdf;

use crate::io::nc::{self, Attr};
use crate::io::IoError;
use crate::schema;
use crate::types::{Instrument, Spacecraft, Version};
use chrono::NaiveDate;
use std::path::{Path, PathBuf};

/// One L1 daily file in memory, as the contract defines it.
#[derive(Clone, Debug, PartialEq)]
pub struct L1Day {
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    pub date: NaiveDate,
    pub version: Version,
    /// α: azimuth of the orthogonalised sensor axis 1 at spin phase 0, degrees.
    pub sensor1_azimuth_deg: f64,
    pub source: String,
    /// The series, as `schemas/l1.json` names them (`day.epoch` through `Deref`).
    pub columns: L1Columns,
}

/// The fill value of `b_123`.
pub const B123_FILL: f32 = -1e31;

impl std::ops::Deref for L1Day {
    type Target = L1Columns;
    fn deref(&self) -> &L1Columns {
        &self.columns
    }
}

impl std::ops::DerefMut for L1Day {
    fn deref_mut(&mut self) -> &mut L1Columns {
        &mut self.columns
    }
}

impl L1Day {
    /// The contract file name of this day.
    pub fn file_name(&self) -> String {
        L1Name {
            spacecraft: self.spacecraft,
            instrument: self.instrument,
            date: self.date,
            version: self.version,
        }
        .file_name()
    }

    /// Path of this day's NetCDF-4 file inside an archive rooted at `root`.
    pub fn archive_path(&self, root: &Path) -> PathBuf {
        self.archive_path_as(root, L1Format::Nc)
    }

    /// Path of this day's file in `format` inside an archive rooted at `root`.
    pub fn archive_path_as(&self, root: &Path, format: L1Format) -> PathBuf {
        L1Name {
            spacecraft: self.spacecraft,
            instrument: self.instrument,
            date: self.date,
            version: self.version,
        }
        .archive_path_as(root, format)
    }
}

/// Write an L1 day as the contract lays it out (NetCDF-4), atomically.
/// `deflate` is the zlib level (None: uncompressed).
pub fn write_day(path: &Path, day: &L1Day, deflate: Option<i32>) -> Result<(), IoError> {
    let globals = [
        ("spacecraft", Attr::Str(day.spacecraft.to_string())),
        ("instrument", Attr::Str(day.instrument.to_string())),
        ("data_level", Attr::Str("l1".into())),
        ("data_version", Attr::Str(day.version.to_string())),
        ("sensor1_azimuth_deg", Attr::F64(day.sensor1_azimuth_deg)),
        ("source", Attr::Str(day.source.clone())),
    ];
    nc::write_file(path, schema::l1(), &globals, &|n| day.column(n), deflate)
}

/// Write an L1 day in either encoding (contract §2 or §2a), atomically.
pub fn write_day_as(
    path: &Path,
    day: &L1Day,
    deflate: Option<i32>,
    format: L1Format,
) -> Result<(), IoError> {
    match format {
        L1Format::Nc => write_day(path, day, deflate),
        L1Format::Cdf => write_day_cdf(path, day, deflate),
    }
}
