//! CDF v3 reader. Every offset and size read from the file is checked against
//! the file length before use; chains are walked with a visit limit.
use super::codec::{decompress, CTYPE_AHUFF, CTYPE_GZIP, CTYPE_HUFF, CTYPE_RLE};
use super::error::{malformed, CdfError};
use super::format::*;
use super::types::{decode_values, CdfElem, CdfValues, Compression, DataType, SparseRecords};
use rayon::prelude::*;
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

fn encoding_endianness(code: i32) -> Result<bool, CdfError> {
    match code {
        1 | 2 | 5 | 7 | 9 | 11 | 12 | 18 => Ok(true),
        4 | 6 | 13 | 16 | 17 | 19 => Ok(false),
        3 | 14 | 15 | 20 | 21 => Err(CdfError::Unsupported(format!(
            "VAX floating-point encoding {code}"
        ))),
        _ => Err(CdfError::Unsupported(format!("unknown encoding {code}"))),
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

    // ---- metadata ----

    fn parse(src: Source, len: u64, limits: ReadLimits) -> Result<CdfFile, CdfError> {
        let mut f = CdfFile {
            src,
            len,
            info: FileInfo {
                version: (0, 0, 0),
                encoding: 0,
                big_endian: false,
                row_major: true,
                md5: false,
                file_compressed: false,
                copyright: String::new(),
                leap_second_last_updated: -1,
                eof: 0,
            },
            vars: Vec::new(),
            attrs: Vec::new(),
            limits,
            w: 8,
        };
        if len < 8 {
            return Err(CdfError::NotCdf(0, 0));
        }
        let m = f.read_at(0, 8)?;
        let (m1, m2) = (be_i32(&m[0..4]) as u32, be_i32(&m[4..8]) as u32);
        // CDF 3, CDF 2.6 and later, CDF 2.5 and earlier (no whole-file compression).
        f.w = match m1 {
            MAGIC1_V3 => 8,
            MAGIC1_V26 => 4,
            MAGIC1_V25 if m2 == MAGIC2_PLAIN => 4,
            _ => return Err(CdfError::NotCdf(m1, m2)),
        };
        match m2 {
            MAGIC2_PLAIN => {}
            MAGIC2_COMPRESSED if m1 != MAGIC1_V25 => {
                f = f.inflate_whole_file(m1)?;
            }
            _ => return Err(CdfError::NotCdf(m1, m2)),
        }
        f.parse_headers()?;
        Ok(f)
    }

    /// Whole-file compression: a CCR at offset 8 holds everything after the
    /// magic numbers, GZIP-compressed.
    fn inflate_whole_file(self, m1: u32) -> Result<CdfFile, CdfError> {
        let w = self.w;
        let ccr = self.record(8, &[REC_CCR], (w + 4 + 2 * w + 4) as u64)?;
        let cpr_off = ccr.ptr(ccr.at(0, 0))?;
        let usize_ = ccr.wide(ccr.at(1, 0))?;
        let cpr = self.record(cpr_off, &[REC_CPR], (w + 4 + 12) as u64)?;
        let ctype = cpr.i32(cpr.at(0, 0))?;
        if usize_ < 0 || usize_ as u64 > self.limits.max_variable_bytes {
            return Err(CdfError::LimitExceeded(format!(
                "uncompressed file size {usize_}"
            )));
        }
        let data = decompress(ctype, &ccr.b[ccr.at(2, 1)..], usize_ as u64, ccr.off).map_err(
            |e| match e {
                CdfError::Unsupported(m) => {
                    CdfError::Unsupported(format!("whole-file compression: {m}"))
                }
                e => e,
            },
        )?;
        if (data.len() as u64) != usize_ as u64 {
            return Err(malformed(
                ccr.off,
                format!(
                    "whole file inflates to {} bytes, the CCR says {usize_}",
                    data.len()
                ),
            ));
        }
        let mut bytes = Vec::with_capacity(8 + data.len());
        bytes.extend_from_slice(&m1.to_be_bytes());
        bytes.extend_from_slice(&MAGIC2_PLAIN.to_be_bytes());
        bytes.extend_from_slice(&data);
        let len = bytes.len() as u64;
        let mut f = CdfFile {
            src: Source::Mem(bytes),
            len,
            info: self.info,
            vars: Vec::new(),
            attrs: Vec::new(),
            limits: self.limits,
            w,
        };
        f.info.file_compressed = true;
        Ok(f)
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

    fn parse_headers(&mut self) -> Result<(), CdfError> {
        let cdr = self.record(8, &[REC_CDR], self.fixed(1, 9))?;
        let gdr_off = cdr.ptr(cdr.at(0, 0))?;
        let version = cdr.i32(cdr.at(1, 0))?;
        let release = cdr.i32(cdr.at(1, 1))?;
        let encoding = cdr.i32(cdr.at(1, 2))?;
        let flags = cdr.i32(cdr.at(1, 3))?;
        let increment = cdr.i32(cdr.at(1, 6))?;
        let want = if self.w == 8 { 3 } else { 2 };
        if version != want {
            return Err(malformed(
                cdr.off,
                format!("CDR version {version} in a file whose magic number says {want}"),
            ));
        }
        self.info.version = (version, release, increment);
        self.info.encoding = encoding;
        self.info.big_endian = encoding_endianness(encoding)?;
        self.info.row_major = flags & 1 != 0;
        if flags & 2 == 0 {
            return Err(CdfError::Unsupported("multi-file CDF".into()));
        }
        self.info.md5 = flags & 4 != 0;
        let c0 = cdr.at(1, 9);
        let cl = (cdr.b.len() - c0).min(256);
        self.info.copyright = cdr.name(c0, cl)?;

        let gdr = self.record(gdr_off, &[REC_GDR], self.fixed(5, 8))?;
        let rvdr_head = gdr.ptr(gdr.at(0, 0))?;
        let zvdr_head = gdr.ptr(gdr.at(1, 0))?;
        let adr_head = gdr.ptr(gdr.at(2, 0))?;
        self.info.eof = gdr.ptr(gdr.at(3, 0))?;
        let r_num_dims = gdr.i32(gdr.at(4, 3))?;
        // A reserved field in CDF 2.
        self.info.leap_second_last_updated = if self.w == 8 {
            gdr.i32(gdr.at(5, 6))?
        } else {
            -1
        };
        if !(0..=MAX_DIMS as i32).contains(&r_num_dims) {
            return Err(malformed(gdr.off, format!("rNumDims {r_num_dims}")));
        }
        let mut r_dims = Vec::new();
        for i in 0..r_num_dims as usize {
            let d = gdr.i32(gdr.at(5, 8) + 4 * i)?;
            if d <= 0 {
                return Err(malformed(gdr.off, format!("rDimSize {d}")));
            }
            r_dims.push(d as usize);
        }

        let mut chain = Chain::new("VDR", self.limits.max_chain);
        for (head, z) in [(rvdr_head, false), (zvdr_head, true)] {
            let mut off = head;
            while off != 0 {
                chain.visit(off)?;
                let (v, next) = self.parse_vdr(off, z, &r_dims)?;
                self.vars.push(v);
                off = next;
            }
        }

        let mut chain = Chain::new("ADR", self.limits.max_chain);
        let mut aedr_chain = Chain::new("AEDR", self.limits.max_chain);
        let mut off = adr_head;
        while off != 0 {
            chain.visit(off)?;
            let nl = self.name_len();
            let adr = self.record(off, &[REC_ADR], self.fixed(3, 8) + nl as u64)?;
            let name = adr.name(adr.at(3, 8), nl)?;
            let scope = match adr.i32(adr.at(2, 0))? {
                1 | 3 => Scope::Global,
                2 | 4 => Scope::Variable,
                s => return Err(malformed(off, format!("attribute scope {s}"))),
            };
            let num = adr.i32(adr.at(2, 1))?;
            if num < 0 {
                return Err(malformed(off, format!("attribute number {num}")));
            }
            let mut attr = Attribute {
                name: name.clone(),
                num: num as usize,
                scope,
                entries: Vec::new(),
            };
            for (head, z) in [
                (adr.ptr(adr.at(1, 0))?, false),
                (adr.ptr(adr.at(2, 5))?, true),
            ] {
                let mut e = head;
                while e != 0 {
                    aedr_chain.visit(e)?;
                    let (entry_num, value, next) = self.parse_aedr(e)?;
                    match scope {
                        Scope::Global => attr.entries.push((entry_num, value)),
                        Scope::Variable => {
                            match self
                                .vars
                                .iter_mut()
                                .find(|v| v.z == z && v.num == entry_num)
                            {
                                Some(v) => v.attributes.push((name.clone(), value)),
                                None => {
                                    return Err(malformed(
                                        e,
                                        format!("entry for missing variable {entry_num}"),
                                    ));
                                }
                            }
                        }
                    }
                    e = next;
                }
            }
            attr.entries.sort_by_key(|(n, _)| *n);
            self.attrs.push(attr);
            off = adr.ptr(adr.at(0, 0))?;
        }
        self.attrs.sort_by_key(|a| a.num);
        let order: Vec<String> = self.attrs.iter().map(|a| a.name.clone()).collect();
        for v in &mut self.vars {
            v.attributes
                .sort_by_key(|(n, _)| order.iter().position(|o| o == n).unwrap_or(usize::MAX));
        }
        Ok(())
    }

    fn parse_aedr(&self, off: u64) -> Result<(usize, CdfValues, u64), CdfError> {
        let r = self.record(off, &[REC_AGREDR, REC_AZEDR], self.fixed(1, 9))?;
        let code = r.i32(r.at(1, 1))?;
        let dt = DataType::from_code(code)
            .ok_or_else(|| malformed(off, format!("attribute data type {code}")))?;
        let num = r.i32(r.at(1, 2))?;
        let ne = r.i32(r.at(1, 3))?;
        if num < 0 || ne < 0 {
            return Err(malformed(
                off,
                format!("entry number {num} / element count {ne}"),
            ));
        }
        let n = (ne as u64).saturating_mul(dt.size() as u64);
        let v0 = r.at(1, 9);
        let avail = (r.b.len() - v0) as u64;
        if n > avail {
            return Err(malformed(
                off,
                format!("entry value of {n} bytes in a record with {avail}"),
            ));
        }
        let value = decode_values(dt, r.bytes(v0, n as usize)?, self.info.big_endian);
        Ok((num as usize, value, r.ptr(r.at(0, 0))?))
    }

    fn parse_vdr(&self, off: u64, z: bool, r_dims: &[usize]) -> Result<(Variable, u64), CdfError> {
        let nl = self.name_len();
        let r = self.record(
            off,
            &[if z { REC_ZVDR } else { REC_RVDR }],
            self.fixed(4, 10) + nl as u64,
        )?;
        let code = r.i32(r.at(1, 0))?;
        let dt = DataType::from_code(code)
            .ok_or_else(|| malformed(off, format!("variable data type {code}")))?;
        let max_rec = r.i32(r.at(1, 1))?;
        if max_rec < -1 {
            return Err(malformed(off, format!("MaxRec {max_rec}")));
        }
        let vxr_head = r.ptr(r.at(1, 2))?;
        let flags = r.i32(r.at(3, 2))?;
        let sparse = match r.i32(r.at(3, 3))? {
            0 => SparseRecords::None,
            1 => SparseRecords::Pad,
            2 => SparseRecords::Previous,
            s => return Err(malformed(off, format!("sparse-record mode {s}"))),
        };
        // CDF 2.0-2.4 VDRs hold 128 more reserved bytes before NumElems.
        let x = if self.w == 4 && self.info.version.1 < 5 {
            128
        } else {
            0
        };
        let ne = r.i32(r.at(3, 7) + x)?;
        if ne < 1 || (!dt.is_char() && ne != 1) {
            return Err(malformed(off, format!("NumElems {ne} for {dt}")));
        }
        let num = r.i32(r.at(3, 8) + x)?;
        if num < 0 {
            return Err(malformed(off, format!("variable number {num}")));
        }
        let cpr_off = r.wide(r.at(3, 9) + x)?;
        let blocking_factor = r.i32(r.at(4, 9) + x)?;
        let name = r.name(r.at(4, 10) + x, nl)?;
        let mut p = r.at(4, 10) + x + nl;
        let (dims, dim_varys) = if z {
            let nd = r.i32(p)?;
            p += 4;
            if !(0..=MAX_DIMS as i32).contains(&nd) {
                return Err(malformed(off, format!("zNumDims {nd}")));
            }
            let mut dims = Vec::new();
            for _ in 0..nd {
                let d = r.i32(p)?;
                p += 4;
                if d <= 0 {
                    return Err(malformed(off, format!("dimension size {d}")));
                }
                dims.push(d as usize);
            }
            let mut varys = Vec::new();
            for _ in 0..nd {
                varys.push(r.i32(p)? != 0);
                p += 4;
            }
            (dims, varys)
        } else {
            let mut varys = Vec::new();
            for _ in r_dims {
                varys.push(r.i32(p)? != 0);
                p += 4;
            }
            (r_dims.to_vec(), varys)
        };
        // Record size must be representable and within limits.
        dims.iter()
            .try_fold(ne as u64 * dt.size() as u64, |a, &d| {
                a.checked_mul(d as u64)
            })
            .filter(|&b| b <= self.limits.max_variable_bytes)
            .ok_or_else(|| CdfError::LimitExceeded(format!("record size of variable {name:?}")))?;
        let pad = if flags & 2 != 0 {
            let n = ne as usize * dt.size();
            Some(decode_values(dt, r.bytes(p, n)?, self.info.big_endian))
        } else {
            None
        };
        let compression = if flags & 4 != 0 {
            if cpr_off <= 0 {
                return Err(malformed(off, "compressed variable without CPR"));
            }
            let c = self.record(cpr_off as u64, &[REC_CPR, REC_SPR], self.fixed(0, 3))?;
            if c.typ == REC_SPR {
                return Err(CdfError::Unsupported(format!(
                    "sparse arrays (variable {name:?})"
                )));
            }
            let ctype = c.i32(c.at(0, 0))?;
            let pcount = c.i32(c.at(0, 2))?;
            let level = if pcount >= 1 { c.i32(c.at(0, 3))? } else { 0 };
            match ctype {
                CTYPE_GZIP => Compression::Gzip(level.clamp(0, 9) as u32),
                CTYPE_RLE => Compression::Rle,
                CTYPE_HUFF => Compression::Huffman,
                CTYPE_AHUFF => Compression::AdaptiveHuffman,
                0 => Compression::None,
                other => Compression::Other(other),
            }
        } else {
            Compression::None
        };
        let v = Variable {
            name,
            num: num as usize,
            z,
            data_type: dt,
            num_elems: ne as usize,
            dims,
            dim_varys,
            record_vary: flags & 1 != 0,
            // A non-record-varying variable has one record whatever MaxRec says (a
            // corrupted MaxRec must not make millions of pad copies: fuzz finding).
            num_records: if flags & 1 != 0 {
                (max_rec as i64 + 1) as u64
            } else {
                (max_rec as i64 + 1).min(1) as u64
            },
            compression,
            blocking_factor,
            sparse,
            pad,
            attributes: Vec::new(),
            vxr_head,
        };
        Ok((v, r.ptr(r.at(0, 0))?))
    }

    /// Leaf entries (first, last, offset) of a variable's VXR tree, sorted.
    fn leaf_entries(&self, v: &Variable) -> Result<Vec<(u64, u64, u64)>, CdfError> {
        let mut out = Vec::new();
        let mut chain = Chain::new("VXR", self.limits.max_chain);
        // Stack of (VXR offset, depth).
        let mut stack = vec![(v.vxr_head, 0usize)];
        while let Some((mut off, depth)) = stack.pop() {
            if depth > self.limits.max_vxr_depth {
                return Err(malformed(off, "VXR nesting too deep"));
            }
            while off != 0 {
                chain.visit(off)?;
                let x = self.record(off, &[REC_VXR], self.fixed(1, 2))?;
                let n = x.i32(x.at(1, 0))?;
                let used = x.i32(x.at(1, 1))?;
                let e0 = x.at(1, 2);
                let per = 8 + self.w;
                if n < 0 || used < 0 || used > n || e0 + per * n as usize > x.b.len() {
                    return Err(malformed(
                        off,
                        format!("VXR with {used}/{n} entries in {} bytes", x.b.len()),
                    ));
                }
                let n = n as usize;
                for i in 0..used as usize {
                    let first = x.i32(e0 + 4 * i)?;
                    let last = x.i32(e0 + 4 * n + 4 * i)?;
                    let eoff = x.wide(e0 + 8 * n + self.w * i)?;
                    if first < 0 || last < first || eoff <= 0 {
                        return Err(malformed(
                            off,
                            format!("VXR entry {first}..{last} at {eoff}"),
                        ));
                    }
                    let (_, typ) = self.header(eoff as u64)?;
                    match typ {
                        REC_VXR => stack.push((eoff as u64, depth + 1)),
                        REC_VVR | REC_CVVR => {
                            if out.len() >= self.limits.max_chain {
                                return Err(CdfError::ChainLoop("VXR"));
                            }
                            out.push((first as u64, last as u64, eoff as u64));
                        }
                        t => {
                            return Err(malformed(
                                eoff as u64,
                                format!("VXR entry points to record type {t}"),
                            ))
                        }
                    }
                }
                off = x.ptr(x.at(0, 0))?;
            }
        }
        out.sort_unstable();
        Ok(out)
    }

    // ---- data ----

    /// All records of a variable, decoded into its own type.
    pub fn read_values(&self, name: &str) -> Result<CdfValues, CdfError> {
        let v = self.variable(name)?;
        self.read_values_range(name, 0, v.num_records)
    }

    /// Records `[start, start+count)` (clamped to the record count).
    pub fn read_values_range(
        &self,
        name: &str,
        start: u64,
        count: u64,
    ) -> Result<CdfValues, CdfError> {
        let v = self.variable(name)?;
        let dt = v.data_type;
        Ok(match dt {
            DataType::Int1 | DataType::Byte => i8::wrap(self.read_range(v, start, count)?, dt),
            DataType::Int2 => i16::wrap(self.read_range(v, start, count)?, dt),
            DataType::Int4 => i32::wrap(self.read_range(v, start, count)?, dt),
            DataType::Int8 | DataType::TimeTt2000 => {
                i64::wrap(self.read_range(v, start, count)?, dt)
            }
            DataType::Uint1 | DataType::Char | DataType::Uchar => {
                u8::wrap(self.read_range(v, start, count)?, dt)
            }
            DataType::Uint2 => u16::wrap(self.read_range(v, start, count)?, dt),
            DataType::Uint4 => u32::wrap(self.read_range(v, start, count)?, dt),
            DataType::Real4 | DataType::Float => f32::wrap(self.read_range(v, start, count)?, dt),
            DataType::Real8 | DataType::Double | DataType::Epoch => {
                f64::wrap(self.read_range(v, start, count)?, dt)
            }
            DataType::Epoch16 => <[f64; 2]>::wrap(self.read_range(v, start, count)?, dt),
        })
    }

    /// All records as Rust type `T`; `T` must store the variable's CDF type
    /// (e.g. `f32` for CDF_REAL4/CDF_FLOAT, `i64` for CDF_INT8/CDF_TIME_TT2000).
    /// Row-major, flattened; see [`Variable::shape`].
    pub fn read<T: CdfElem>(&self, name: &str) -> Result<Vec<T>, CdfError> {
        let v = self.variable(name)?;
        self.read_range(v, 0, v.num_records)
    }

    /// Records `[start, start+count)` as Rust type `T` (for chunked reading).
    pub fn read_records<T: CdfElem>(
        &self,
        name: &str,
        start: u64,
        count: u64,
    ) -> Result<Vec<T>, CdfError> {
        let v = self.variable(name)?;
        self.read_range(v, start, count)
    }

    pub fn read_f32(&self, name: &str) -> Result<Vec<f32>, CdfError> {
        self.read(name)
    }
    pub fn read_f64(&self, name: &str) -> Result<Vec<f64>, CdfError> {
        self.read(name)
    }
    pub fn read_i64(&self, name: &str) -> Result<Vec<i64>, CdfError> {
        self.read(name)
    }
    pub fn read_i32(&self, name: &str) -> Result<Vec<i32>, CdfError> {
        self.read(name)
    }
    pub fn read_i16(&self, name: &str) -> Result<Vec<i16>, CdfError> {
        self.read(name)
    }
    pub fn read_i8(&self, name: &str) -> Result<Vec<i8>, CdfError> {
        self.read(name)
    }
    pub fn read_u32(&self, name: &str) -> Result<Vec<u32>, CdfError> {
        self.read(name)
    }
    pub fn read_u16(&self, name: &str) -> Result<Vec<u16>, CdfError> {
        self.read(name)
    }
    pub fn read_u8(&self, name: &str) -> Result<Vec<u8>, CdfError> {
        self.read(name)
    }

    /// Character variable as strings, one per value (trailing NULs removed;
    /// trailing blanks kept, as stored).
    pub fn read_strings(&self, name: &str) -> Result<Vec<String>, CdfError> {
        let v = self.variable(name)?;
        let b: Vec<u8> = self.read_range(v, 0, v.num_records)?;
        Ok(b.chunks(v.num_elems.max(1))
            .map(|c| {
                let end = c.iter().rposition(|&x| x != 0).map_or(0, |i| i + 1);
                String::from_utf8_lossy(&c[..end]).into_owned()
            })
            .collect())
    }

    fn read_range<T: CdfElem>(
        &self,
        v: &Variable,
        start: u64,
        count: u64,
    ) -> Result<Vec<T>, CdfError> {
        if !T::accepts(v.data_type) {
            return Err(CdfError::TypeMismatch {
                name: v.name.clone(),
                actual: v.data_type.name(),
                requested: T::RUST_NAME,
            });
        }
        let start = start.min(v.num_records);
        let end = start.saturating_add(count).min(v.num_records);
        let n_rec = end - start;
        let phys = v.phys_dims();
        let ne = v.num_elems;
        let epr = phys.iter().product::<usize>() * ne; // elements per physical record
        let rec_bytes = (epr * T::SIZE) as u64;
        let full_epr = v.values_per_record() * ne;
        // Bound the output before allocating it.
        n_rec
            .checked_mul((full_epr.max(epr) * T::SIZE) as u64)
            .filter(|&b| b <= self.limits.max_variable_bytes)
            .ok_or_else(|| {
                CdfError::LimitExceeded(format!("{n_rec} records of variable {:?}", v.name))
            })?;

        let pad_vals = v
            .pad
            .clone()
            .unwrap_or_else(|| CdfValues::default_pad(v.data_type, ne));
        let pad: Vec<T> = T::view(&pad_vals).map(|p| p.to_vec()).unwrap_or_default();
        if pad.is_empty() {
            return Err(malformed(0, format!("pad value of {:?}", v.name)));
        }
        let mut out: Vec<T> = match pad.as_slice() {
            [p] => vec![*p; n_rec as usize * epr],
            _ => pad
                .iter()
                .copied()
                .cycle()
                .take(n_rec as usize * epr)
                .collect(),
        };
        if n_rec == 0 {
            return Ok(out);
        }
        let big = self.info.big_endian;
        let entries = self.leaf_entries(v)?;
        // Coverage of [start,end) by physical records, to apply sparse "previous".
        let mut covered: Vec<(u64, u64)> = Vec::new();
        // Blocks to decode: (first, last, offset, lo, hi).
        let mut jobs: Vec<(u64, u64, u64, u64, u64)> = Vec::new();
        let mut prev_last: Option<u64> = None;
        let mut prev_phys: Option<(u64, u64)> = None; // last physical record before `start`: (rec, entry offset)
        for &(first, last, off) in &entries {
            if let Some(p) = prev_last {
                if first <= p {
                    return Err(malformed(
                        off,
                        format!("VXR entries overlap at record {first}"),
                    ));
                }
            }
            prev_last = Some(last);
            let last_valid = last.min(v.num_records.saturating_sub(1));
            if first > last_valid {
                continue;
            }
            if last_valid < start {
                prev_phys = Some((last_valid, off));
                continue;
            }
            if first >= end {
                continue;
            }
            let lo = first.max(start);
            let hi = last_valid.min(end - 1);
            jobs.push((first, last, off, lo, hi));
            covered.push((lo, hi));
        }
        // Compressed blocks inflate on all cores (they are independent), a
        // batch at a time so that at most a batch of raw blocks is held.
        let parallel = v.compression != Compression::None && jobs.len() > 1;
        for batch in jobs.chunks(if parallel { 64 } else { 1 }) {
            let decode = |&(first, last, off, lo, hi): &(u64, u64, u64, u64, u64)| {
                self.block_bytes(v, off, first, last, lo, hi, rec_bytes)
            };
            let blocks: Vec<Result<Vec<u8>, CdfError>> = if parallel {
                batch.par_iter().map(decode).collect()
            } else {
                batch.iter().map(decode).collect()
            };
            for (&(_, _, _, lo, hi), block) in batch.iter().zip(blocks) {
                let block = block?;
                let dst =
                    &mut out[((lo - start) as usize * epr)..((hi - start + 1) as usize * epr)];
                for (o, c) in dst.iter_mut().zip(block.chunks_exact(T::SIZE)) {
                    *o = T::get(c, big);
                }
            }
        }
        if v.sparse == SparseRecords::Previous {
            // Gaps repeat the nearest earlier physical record.
            let mut prev: Option<Vec<T>> = match prev_phys {
                Some((rec, off)) => {
                    let b = self.block_bytes_one(v, off, &entries, rec, rec_bytes)?;
                    Some(b.chunks_exact(T::SIZE).map(|c| T::get(c, big)).collect())
                }
                None => None,
            };
            let mut r = start;
            let mut ci = 0;
            while r < end {
                if ci < covered.len() && covered[ci].0 == r {
                    let h = covered[ci].1;
                    let s = (h - start) as usize * epr;
                    prev = Some(out[s..s + epr].to_vec());
                    r = h + 1;
                    ci += 1;
                    continue;
                }
                let gap_end = if ci < covered.len() {
                    covered[ci].0
                } else {
                    end
                };
                if let Some(p) = &prev {
                    for g in r..gap_end {
                        let s = (g - start) as usize * epr;
                        out[s..s + epr].copy_from_slice(p);
                    }
                }
                r = gap_end;
            }
        }
        if !self.info.row_major && phys.len() >= 2 {
            transpose_records(&mut out, &phys, ne);
        }
        if phys.len() != v.dims.len() {
            out = expand_dims(&out, &v.dims, &v.dim_varys, ne, n_rec as usize);
        }
        Ok(out)
    }

    /// Finds and decodes the single record `rec` (for sparse "previous").
    fn block_bytes_one(
        &self,
        v: &Variable,
        off: u64,
        entries: &[(u64, u64, u64)],
        rec: u64,
        rec_bytes: u64,
    ) -> Result<Vec<u8>, CdfError> {
        let (first, last, _) = entries
            .iter()
            .copied()
            .find(|e| e.2 == off)
            .ok_or_else(|| malformed(off, "entry vanished"))?;
        self.block_bytes(v, off, first, last, rec, rec, rec_bytes)
    }

    /// Bytes of records `[lo, hi]` from the VVR/CVVR at `off` holding
    /// records `[first, last]`.
    #[allow(clippy::too_many_arguments)]
    fn block_bytes(
        &self,
        v: &Variable,
        off: u64,
        first: u64,
        last: u64,
        lo: u64,
        hi: u64,
        rec_bytes: u64,
    ) -> Result<Vec<u8>, CdfError> {
        let (size, typ) = self.header(off)?;
        let skip = (lo - first) * rec_bytes;
        let need = (hi - lo + 1) * rec_bytes;
        let vvr_header = self.fixed(0, 0);
        match typ {
            REC_VVR => {
                if vvr_header + skip + need > size {
                    return Err(malformed(
                        off,
                        format!("VVR of {size} bytes too short for records {first}..{hi}"),
                    ));
                }
                self.read_at(off + vvr_header + skip, need)
            }
            REC_CVVR => {
                let ctype = match v.compression {
                    Compression::Gzip(_) => CTYPE_GZIP,
                    Compression::Rle => CTYPE_RLE,
                    Compression::Huffman => CTYPE_HUFF,
                    Compression::AdaptiveHuffman => CTYPE_AHUFF,
                    Compression::Other(c) => {
                        return Err(CdfError::Unsupported(format!(
                            "compression type {c} (variable {:?})",
                            v.name
                        )))
                    }
                    Compression::None => {
                        return Err(malformed(off, "CVVR in an uncompressed variable"))
                    }
                };
                let cvvr_header = self.fixed(1, 1);
                let h = self.read_at(off, cvvr_header)?;
                let csize = if self.w == 8 {
                    be_i64(&h[16..24])
                } else {
                    be_i32(&h[12..16]) as i64
                };
                if csize < 0 || cvvr_header + csize as u64 > size {
                    return Err(malformed(
                        off,
                        format!("CVVR cSize {csize} in a record of {size}"),
                    ));
                }
                let cap = (last - first + 1)
                    .checked_mul(rec_bytes)
                    .filter(|&c| c <= self.limits.max_variable_bytes)
                    .ok_or_else(|| {
                        CdfError::LimitExceeded(format!("block of records {first}..{last}"))
                    })?;
                let comp = self.read_at(off + cvvr_header, csize as u64)?;
                let mut data = decompress(ctype, &comp, cap, off)?;
                if (data.len() as u64) < skip + need {
                    return Err(malformed(
                        off,
                        format!(
                            "CVVR inflates to {} bytes, records {first}..{hi} need {}",
                            data.len(),
                            skip + need
                        ),
                    ));
                }
                data.truncate((skip + need) as usize);
                data.drain(..skip as usize);
                Ok(data)
            }
            t => Err(malformed(off, format!("data record type {t}"))),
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

/// Column-major records to row-major, in place, per record.
fn transpose_records<T: Copy>(out: &mut [T], dims: &[usize], ne: usize) {
    let nv: usize = dims.iter().product();
    // perm[row-major index] = column-major index
    let mut perm = vec![0usize; nv];
    let mut idx = vec![0usize; dims.len()];
    for p in perm.iter_mut() {
        let mut c = 0;
        for k in (0..dims.len()).rev() {
            c = c * dims[k] + idx[k];
        }
        *p = c;
        for k in (0..dims.len()).rev() {
            idx[k] += 1;
            if idx[k] < dims[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    let epr = nv * ne;
    if epr == 0 {
        return;
    }
    let mut tmp: Vec<T> = Vec::with_capacity(epr);
    for rec in out.chunks_exact_mut(epr) {
        tmp.clear();
        for &c in &perm {
            tmp.extend_from_slice(&rec[c * ne..(c + 1) * ne]);
        }
        rec.copy_from_slice(&tmp);
    }
}

/// Broadcasts non-varying dimensions (stored once) to their full size.
fn expand_dims<T: Copy>(
    phys: &[T],
    dims: &[usize],
    varys: &[bool],
    ne: usize,
    n_rec: usize,
) -> Vec<T> {
    let nv: usize = dims.iter().product();
    let pv: usize = dims
        .iter()
        .zip(varys)
        .filter(|(_, &v)| v)
        .map(|(&d, _)| d)
        .product();
    let mut map = Vec::with_capacity(nv);
    let mut idx = vec![0usize; dims.len()];
    for _ in 0..nv {
        let mut p = 0;
        for k in 0..dims.len() {
            if varys[k] {
                p = p * dims[k] + idx[k];
            }
        }
        map.push(p);
        for k in (0..dims.len()).rev() {
            idx[k] += 1;
            if idx[k] < dims[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    let mut out = Vec::with_capacity(n_rec * nv * ne);
    for r in 0..n_rec {
        let base = r * pv * ne;
        for &p in &map {
            out.extend_from_slice(&phys[base + p * ne..base + (p + 1) * ne]);
        }
    }
    out
}
