//! File formats. This layer knows formats, not science.
pub mod atomic;
pub mod calcsv;
pub mod calstore;
pub mod cdf;
pub mod h5chunks;
pub mod inspect;
pub mod nc;
pub mod product;
pub mod stamp;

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
