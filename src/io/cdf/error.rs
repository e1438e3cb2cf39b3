//! Typed errors of the CDF reader and writer.
use thiserror::Error;

/// Everything that can go wrong reading or writing a CDF file.
#[derive(Debug, Error)]
pub enum CdfError {
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    #[error("not a CDF file (magic numbers {0:#010x} {1:#010x})")]
    NotCdf(u32, u32),
    #[error("unsupported CDF feature: {0}")]
    Unsupported(String),
    #[error("malformed CDF at offset {offset}: {msg}")]
    Malformed { offset: u64, msg: String },
    #[error("region {offset}+{len} lies outside the file (length {file_len})")]
    OutOfBounds {
        offset: u64,
        len: u64,
        file_len: u64,
    },
    #[error("pointer loop or too many records in the {0} chain")]
    ChainLoop(&'static str),
    #[error("size limit exceeded: {0}")]
    LimitExceeded(String),
    #[error("decompression failed at offset {offset}: {msg}")]
    Decompress { offset: u64, msg: String },
    #[error("no variable named {0:?}")]
    NoSuchVariable(String),
    #[error("no attribute named {0:?}")]
    NoSuchAttribute(String),
    #[error("variable {name:?} has type {actual}, which cannot be read as {requested}")]
    TypeMismatch {
        name: String,
        actual: &'static str,
        requested: &'static str,
    },
    #[error("MD5 checksum mismatch (stored {stored}, computed {computed})")]
    ChecksumMismatch { stored: String, computed: String },
    #[error("file has no MD5 checksum")]
    NoChecksum,
    #[error("invalid use of the CDF writer: {0}")]
    Usage(String),
}

pub(crate) fn malformed(offset: u64, msg: impl Into<String>) -> CdfError {
    CdfError::Malformed {
        offset,
        msg: msg.into(),
    }
}
