//! CDF v3 reader. Every offset and size read from the file is checked against
//! the file length before use; chains are walked with a visit limit.
//!
//! Split by the file's structure: [`headers`] (magic numbers, CDR/GDR/ADR/AEDR/VDR, parsed at open),
//! [`vxr`] (the index walk to a variable's data records), [`values`] (decoding records, decompression).
mod headers;
mod values;
mod vxr;

use super::error::{malformed, CdfError};
use super::types::{CdfValues, Compression, DataType, SparseRecords};
use std::collections::HashSet;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Mutex;

/// Bounds that keep a hostile file from exhausting memory or time.
#[derive(Clone, Copy, Debug)]
pub struct ReadLimits {
    /// Largest decoded variable (or record range), and largest
    /// decompressed block or whole-file decompression, in bytes.
    pub max_variable_bytes: u64,
    /// Longest VDR/ADR/AEDR/VXR chain (records visited).
    pub max_chain: usize,
    /// Deepest nesting of VXRs.
    pub max_vxr_depth: usize,
}

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits {
            max_variable_bytes: 1 << 32,
            max_chain: 1 << 20,
            max_vxr_depth: 16,
        }
    }
}

/// File-level facts from the magic numbers, CDR and GDR.
#[derive(Clone, Debug, PartialEq)]
pub struct FileInfo {
    /// (version, release, increment), e.g. (3, 6, 0).
    pub version: (i32, i32, i32),
    /// CDR encoding code (6 = IBMPC).
    pub encoding: i32,
    pub big_endian: bool,
    pub row_major: bool,
    /// CDR flags announce an MD5 checksum in the last 16 bytes.
    pub md5: bool,
    /// The whole file was compressed (CCR); the reader inflated it.
    pub file_compressed: bool,
    pub copyright: String,
    pub leap_second_last_updated: i32,
    /// GDR `eof`: the end of the (uncompressed) file the library wrote.
    pub eof: u64,
}

/// Attribute scope.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    Global,
    Variable,
}

/// One attribute (in attribute-number order). Global attributes carry their
/// entries here; variable entries live on each [`Variable`].
#[derive(Clone, Debug, PartialEq)]
pub struct Attribute {
    pub name: String,
    pub num: usize,
    pub scope: Scope,
    /// Global entries as (entry number, value), sorted by entry number.
    pub entries: Vec<(usize, CdfValues)>,
}

/// Description of one variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    /// Variable number within its kind (z or r).
    pub num: usize,
    /// zVariable (true) or rVariable.
    pub z: bool,
    pub data_type: DataType,
    /// Elements per value: string length for character types, else 1.
    pub num_elems: usize,
    /// Dimension sizes (full, including non-varying dimensions).
    pub dims: Vec<usize>,
    pub dim_varys: Vec<bool>,
    pub record_vary: bool,
    /// MaxRec + 1 (virtual records, including padded ones).
    pub num_records: u64,
    pub compression: Compression,
    pub blocking_factor: i32,
    pub sparse: SparseRecords,
    /// Pad value declared in the VDR, if any.
    pub pad: Option<CdfValues>,
    /// Variable attribute entries as (attribute name, value), in attribute order.
    pub attributes: Vec<(String, CdfValues)>,
    vxr_head: u64,
}

impl Variable {
    /// Values (not bytes) per record: product of the dimension sizes.
    pub fn values_per_record(&self) -> usize {
        self.dims.iter().product()
    }

    /// `[num_records, dims...]`.
    pub fn shape(&self) -> Vec<usize> {
        let mut s = vec![self.num_records as usize];
        s.extend_from_slice(&self.dims);
        s
    }

    /// A variable attribute entry by attribute name.
    pub fn attr(&self, name: &str) -> Option<&CdfValues> {
        self.attributes
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
    }

    fn phys_dims(&self) -> Vec<usize> {
        self.dims
            .iter()
            .zip(&self.dim_varys)
            .filter(|(_, &v)| v)
            .map(|(&d, _)| d)
            .collect()
    }
}

enum Source {
    Mem(Vec<u8>),
    File(Mutex<File>),
}

/// An open CDF file. Metadata is parsed at open; data is read on demand.
pub struct CdfFile {
    src: Source,
    len: u64,
    info: FileInfo,
    vars: Vec<Variable>,
    attrs: Vec<Attribute>,
    limits: ReadLimits,
    /// Offset width: 8 in CDF 3, 4 in CDF 2.
    w: usize,
}

/// A parsed record: the whole record including its 12-byte header.
struct Rec {
    off: u64,
    typ: i32,
    b: Vec<u8>,
    /// Bytes of a file offset and a record size: 8 (CDF 3), 4 (CDF 2).
    w: usize,
}

impl Rec {
    fn bytes(&self, p: usize, n: usize) -> Result<&[u8], CdfError> {
        self.b.get(p..p.saturating_add(n)).ok_or_else(|| {
            malformed(
                self.off,
                format!("field at +{p} beyond record of {} bytes", self.b.len()),
            )
        })
    }
    fn i32(&self, p: usize) -> Result<i32, CdfError> {
        Ok(be_i32(self.bytes(p, 4)?))
    }
    fn i64(&self, p: usize) -> Result<i64, CdfError> {
        Ok(be_i64(self.bytes(p, 8)?))
    }
    /// A field of offset width (8 bytes in CDF 3, 4 in CDF 2), signed.
    fn wide(&self, p: usize) -> Result<i64, CdfError> {
        if self.w == 8 {
            self.i64(p)
        } else {
            Ok(self.i32(p)? as i64)
        }
    }
    /// A file offset field: 0 (and -1) mean "none".
    fn ptr(&self, p: usize) -> Result<u64, CdfError> {
        let v = self.wide(p)?;
        Ok(if v <= 0 { 0 } else { v as u64 })
    }
    /// Position of a field after the header, `ptrs` offset fields and `ints`
    /// 4-byte fields (the records of CDF 2 and 3 differ only in offset width).
    fn at(&self, ptrs: usize, ints: usize) -> usize {
        self.w + 4 + ptrs * self.w + ints * 4
    }
    fn name(&self, p: usize, n: usize) -> Result<String, CdfError> {
        let b = self.bytes(p, n)?;
        let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
        Ok(String::from_utf8_lossy(&b[..end]).into_owned())
    }
}

fn be_i32(b: &[u8]) -> i32 {
    i32::from_be_bytes([b[0], b[1], b[2], b[3]])
}
fn be_i64(b: &[u8]) -> i64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    i64::from_be_bytes(a)
}

/// Guards a chain walk against loops and absurd lengths.
struct Chain {
    what: &'static str,
    seen: HashSet<u64>,
    max: usize,
}

impl Chain {
    fn new(what: &'static str, max: usize) -> Chain {
        Chain {
            what,
            seen: HashSet::new(),
            max,
        }
    }
    fn visit(&mut self, off: u64) -> Result<(), CdfError> {
        if !self.seen.insert(off) || self.seen.len() > self.max {
            return Err(CdfError::ChainLoop(self.what));
        }
        Ok(())
    }
}
impl CdfFile {
    /// Opens a file; data are read from it on demand.
    pub fn open(path: impl AsRef<Path>) -> Result<CdfFile, CdfError> {
        Self::open_with_limits(path, ReadLimits::default())
    }

    pub fn open_with_limits(
        path: impl AsRef<Path>,
        limits: ReadLimits,
    ) -> Result<CdfFile, CdfError> {
        let f = File::open(path)?;
        let len = f.metadata()?.len();
        Self::parse(Source::File(Mutex::new(f)), len, limits)
    }

    /// Parses a CDF held in memory.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<CdfFile, CdfError> {
        Self::from_bytes_with_limits(bytes, ReadLimits::default())
    }

    pub fn from_bytes_with_limits(bytes: Vec<u8>, limits: ReadLimits) -> Result<CdfFile, CdfError> {
        let len = bytes.len() as u64;
        Self::parse(Source::Mem(bytes), len, limits)
    }

    pub fn info(&self) -> &FileInfo {
        &self.info
    }

    /// All variables: rVariables first, then zVariables, each in number order.
    pub fn variables(&self) -> &[Variable] {
        &self.vars
    }

    pub fn variable(&self, name: &str) -> Result<&Variable, CdfError> {
        self.vars
            .iter()
            .find(|v| v.name == name)
            .ok_or_else(|| CdfError::NoSuchVariable(name.to_string()))
    }

    /// All attributes in attribute-number order.
    pub fn attributes(&self) -> &[Attribute] {
        &self.attrs
    }

    /// A global attribute by name.
    pub fn global_attr(&self, name: &str) -> Option<&Attribute> {
        self.attrs
            .iter()
            .find(|a| a.scope == Scope::Global && a.name == name)
    }

    /// A variable attribute entry.
    pub fn var_attr(&self, var: &str, attr: &str) -> Option<&CdfValues> {
        self.variable(var).ok()?.attr(attr)
    }

    /// Physical length of the file in bytes.
    pub fn file_len(&self) -> u64 {
        self.len
    }

    // ---- low-level access ----

    fn read_at(&self, off: u64, n: u64) -> Result<Vec<u8>, CdfError> {
        let end = off
            .checked_add(n)
            .filter(|&e| e <= self.len)
            .ok_or(CdfError::OutOfBounds {
                offset: off,
                len: n,
                file_len: self.len,
            })?;
        match &self.src {
            Source::Mem(b) => Ok(b[off as usize..end as usize].to_vec()),
            Source::File(f) => {
                let mut buf = vec![0u8; n as usize];
                let mut f = f
                    .lock()
                    .map_err(|_| CdfError::Io(std::io::Error::other("poisoned file lock")))?;
                f.seek(SeekFrom::Start(off))?;
                f.read_exact(&mut buf)?;
                Ok(buf)
            }
        }
    }

    /// Size and type of the record at `off`, both validated.
    fn header(&self, off: u64) -> Result<(u64, i32), CdfError> {
        if off < 8 {
            return Err(malformed(off, "record offset inside the magic numbers"));
        }
        let w = self.w;
        let h = self.read_at(off, w as u64 + 4)?;
        let size = if w == 8 {
            be_i64(&h[0..8])
        } else {
            be_i32(&h[0..4]) as i64
        };
        let typ = be_i32(&h[w..w + 4]);
        if size >= w as i64 + 4 && (size as u64) > self.len - off {
            return Err(CdfError::OutOfBounds {
                offset: off,
                len: size as u64,
                file_len: self.len,
            });
        }
        if size < w as i64 + 4 {
            return Err(malformed(
                off,
                format!("record size {size} invalid for file length {}", self.len),
            ));
        }
        Ok((size as u64, typ))
    }

    fn record(&self, off: u64, expect: &[i32], min: u64) -> Result<Rec, CdfError> {
        let (size, typ) = self.header(off)?;
        if !expect.contains(&typ) {
            return Err(malformed(
                off,
                format!("record type {typ}, expected {expect:?}"),
            ));
        }
        if size < min {
            return Err(malformed(
                off,
                format!("record of type {typ} has size {size} < {min}"),
            ));
        }
        let b = self.read_at(off, size)?;
        Ok(Rec {
            off,
            typ,
            b,
            w: self.w,
        })
    }

    /// Size of a record's fixed part: header, `ptrs` offsets, `ints` 4-byte fields.
    fn fixed(&self, ptrs: usize, ints: usize) -> u64 {
        (self.w + 4 + ptrs * self.w + ints * 4) as u64
    }

    /// Length of the name fields (256 bytes in CDF 3, 64 in CDF 2).
    fn name_len(&self) -> usize {
        if self.w == 8 {
            256
        } else {
            64
        }
    }
    /// Checks the trailing MD5 against the rest of the file.
    pub fn verify_checksum(&self) -> Result<(), CdfError> {
        use md5::{Digest, Md5};
        if !self.info.md5 {
            return Err(CdfError::NoChecksum);
        }
        if self.len < 16 + 8 || self.info.file_compressed {
            return Err(CdfError::NoChecksum);
        }
        let body = self.len - 16;
        let mut h = Md5::new();
        let mut pos = 0u64;
        while pos < body {
            let n = (body - pos).min(1 << 20);
            h.update(self.read_at(pos, n)?);
            pos += n;
        }
        let stored = self.read_at(body, 16)?;
        let computed = h.finalize();
        if computed.as_slice() != stored.as_slice() {
            return Err(CdfError::ChecksumMismatch {
                stored: hex::encode(stored),
                computed: hex::encode(computed),
            });
        }
        Ok(())
    }
}
