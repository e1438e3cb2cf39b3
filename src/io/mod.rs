//! File formats. This layer knows formats, not science.
pub mod atomic;
pub mod calcsv;
pub mod calstore;
pub mod cdf;
pub mod dataset;
pub mod h5chunks;
pub mod hash;
pub mod inspect;
pub mod lock;
pub mod nc;
pub mod stamp;
pub mod truth;
pub mod versions;

/// libnetcdf and HDF5 probe for optional attributes; without this HDF5 prints each
/// miss. HDF5's error reporting is per thread, so each thread silences its own.
pub fn quiet_hdf5() {
    thread_local!(static DONE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) });
    DONE.with(|d| {
        if !d.get() {
            hdf5::silence_errors(true);
            d.set(true);
        }
    });
}

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: NetCDF: {source}")]
    NetCdf {
        path: PathBuf,
        #[source]
        source: netcdf::Error,
    },
    #[error("{0}")]
    Schema(String),
    /// Another process holds the output tree's lock.
    #[error("{} is locked by {}: another fgmcal run writes into this output tree; wait for it to end, or write into another --out", path.display(), holder.map_or("another process".to_string(), |p| format!("process {p}")))]
    Locked { path: PathBuf, holder: Option<u32> },
    /// A file that opened but does not hold what its format says.
    #[error("{path}: {detail}")]
    Read { path: PathBuf, detail: String },
    /// Raised by a commit hook (the catalogue) around a rename.
    #[error("{0}")]
    Hook(Box<dyn std::error::Error + Send + Sync>),
}

impl IoError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        IoError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub fn netcdf(path: &Path, source: netcdf::Error) -> Self {
        IoError::NetCdf {
            path: path.to_path_buf(),
            source,
        }
    }
}
