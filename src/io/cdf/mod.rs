//! NASA CDF reader (CDF 2.x and 3.x) and CDF v3 writer (in-house: no Rust crate writes CDF).
//!
//! See `docs/cdf.md` for the implemented subset and the safety limits.
mod codec;
mod error;
mod format;
mod inspect;
mod read;
mod types;
mod write;

pub use error::CdfError;
pub use inspect::inspect;
pub use read::{Attribute, CdfFile, FileInfo, ReadLimits, Scope, Variable};
pub use types::{CdfElem, CdfValues, Compression, DataType, SparseRecords};
pub use write::{CdfWriter, VarId, VarSpec, WriterOptions};

/// Whether 4 leading bytes are a CDF magic number (CDF 3, 2.6+, 2.5 and earlier).
pub fn is_cdf_magic(head: [u8; 4]) -> bool {
    matches!(
        u32::from_be_bytes(head),
        0xCDF3_0001 | 0xCDF2_6002 | 0x0000_FFFF
    )
}
