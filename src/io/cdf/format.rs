//! On-disk constants of CDF v3 (all header fields are big-endian; offsets
//! are 8 bytes). Sizes are those of the fixed part of each record.
pub(crate) const MAGIC1_V3: u32 = 0xCDF3_0001;
/// CDF 2.6 and later 2.x releases.
pub(crate) const MAGIC1_V26: u32 = 0xCDF2_6002;
/// CDF 2.5 and earlier: both magic numbers are 0000FFFF.
pub(crate) const MAGIC1_V25: u32 = 0x0000_FFFF;
pub(crate) const MAGIC2_PLAIN: u32 = 0x0000_FFFF;
pub(crate) const MAGIC2_COMPRESSED: u32 = 0xCCCC_0001;

pub(crate) const REC_CDR: i32 = 1;
pub(crate) const REC_GDR: i32 = 2;
pub(crate) const REC_RVDR: i32 = 3;
pub(crate) const REC_ADR: i32 = 4;
pub(crate) const REC_AGREDR: i32 = 5;
pub(crate) const REC_VXR: i32 = 6;
pub(crate) const REC_VVR: i32 = 7;
pub(crate) const REC_ZVDR: i32 = 8;
pub(crate) const REC_AZEDR: i32 = 9;
pub(crate) const REC_CCR: i32 = 10;
pub(crate) const REC_CPR: i32 = 11;
pub(crate) const REC_SPR: i32 = 12;
pub(crate) const REC_CVVR: i32 = 13;

pub(crate) const MAX_DIMS: usize = 10;

/// CDR without the 256-byte copyright.
pub(crate) const CDR_FIXED: u64 = 56;
pub(crate) const CDR_SIZE: u64 = CDR_FIXED + 256;
/// GDR without rDimSizes.
pub(crate) const GDR_FIXED: u64 = 84;
pub(crate) const ADR_SIZE: u64 = 324;
/// AEDR without the value.
pub(crate) const AEDR_FIXED: u64 = 56;
/// VDR up to and including the name (zVDRs add zNumDims, sizes, varys, pad).
pub(crate) const VDR_FIXED: u64 = 340;
/// VXR without its entry arrays.
pub(crate) const VXR_FIXED: u64 = 28;
pub(crate) const VVR_HEADER: u64 = 12;
pub(crate) const CVVR_HEADER: u64 = 24;
pub(crate) const CPR_SIZE: u64 = 28;
