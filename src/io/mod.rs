//! File formats. This layer knows formats, not science.
pub mod atomic;
pub mod calcsv;
pub mod cdf;
pub mod nc;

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
