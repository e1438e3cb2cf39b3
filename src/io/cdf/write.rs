//! Streaming CDF v3 writer: single file, zVariables, IBMPC encoding,
//! row-major. Define variables and attributes, append records in chunks,
//! then `finish()` writes the VXR index, fixes pointers and the checksum.
use super::codec::CTYPE_GZIP;
use super::error::CdfError;
use super::format::*;
use super::read::Scope;
use super::types::{CdfElem, CdfValues, Compression, DataType};
use rayon::prelude::*;
use std::io::{Read, Seek, SeekFrom, Write};

const COPYRIGHT: &str = "\nCommon Data Format (CDF)\nhttps://cdf.gsfc.nasa.gov\n\
Space Physics Data Facility\nNASA/Goddard Space Flight Center\nGreenbelt, Maryland 20771 USA\n\
(User support: gsfc-cdf-support@lists.nasa.gov)\n";
/// CDF release written in the CDR (format 3.9).
const RELEASE: i32 = 9;
const ENCODING_IBMPC: i32 = 6;
/// Target uncompressed bytes per block (the real MMS files: 4096 × 16 B).
const BLOCK_BYTES: usize = 65536;

/// File-level writer options.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// Append an MD5 checksum (CDR flags bits 2 and 3, last 16 bytes).
    pub checksum: bool,
    /// GDR `LeapSecondLastUpdated` (YYYYMMDD of the leap-second table used).
    pub leap_second_last_updated: i32,
    /// Entries per VXR; more blocks than this produce nested VXRs.
    pub vxr_entries: usize,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            checksum: true,
            leap_second_last_updated: 20170101,
            vxr_entries: 64,
        }
    }
}

/// Definition of one zVariable.
#[derive(Clone, Debug, PartialEq)]
pub struct VarSpec {
    pub name: String,
    pub data_type: DataType,
    /// String length for character types; 1 otherwise.
    pub num_elems: usize,
    pub dims: Vec<usize>,
    pub record_vary: bool,
    pub compression: Compression,
    /// Records per VVR/CVVR; default `max(1, 65536 / record bytes)`.
    pub blocking_factor: Option<usize>,
    /// Pad value (one value, `num_elems` elements); default the CDF default.
    pub pad: Option<CdfValues>,
}

impl VarSpec {
    /// A scalar, record-varying, uncompressed variable.
    pub fn new(name: &str, data_type: DataType) -> VarSpec {
        VarSpec {
            name: name.to_string(),
            data_type,
            num_elems: 1,
            dims: Vec::new(),
            record_vary: true,
            compression: Compression::None,
            blocking_factor: None,
            pad: None,
        }
    }
    pub fn dims(mut self, dims: &[usize]) -> Self {
        self.dims = dims.to_vec();
        self
    }
    pub fn num_elems(mut self, n: usize) -> Self {
        self.num_elems = n;
        self
    }
    /// Non-record-varying (one record).
    pub fn nrv(mut self) -> Self {
        self.record_vary = false;
        self
    }
    pub fn gzip(mut self, level: u32) -> Self {
        self.compression = Compression::Gzip(level);
        self
    }
    pub fn compression(mut self, c: Compression) -> Self {
        self.compression = c;
        self
    }
    pub fn blocking_factor(mut self, records: usize) -> Self {
        self.blocking_factor = Some(records);
        self
    }
    pub fn pad(mut self, pad: CdfValues) -> Self {
        self.pad = Some(pad);
        self
    }
}

/// Handle of a defined variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct VarId(pub usize);

struct WVar {
    spec: VarSpec,
    /// Elements per record.
    epr: usize,
    rec_bytes: usize,
    bf: usize,
    /// Blocking factor stored in the VDR (0: unspecified, uncompressed default).
    vdr_bf: usize,
    vdr_off: u64,
    records: u64,
    /// Pending records (fewer than `bf`).
    buf: Vec<u8>,
    /// (first, last, offset) of written VVR/CVVR blocks.
    blocks: Vec<(u64, u64, u64)>,
}

struct WAttr {
    name: String,
    scope: Scope,
    /// Global: (entry number, value); variable: (variable number, value).
    entries: Vec<(usize, CdfValues)>,
}

/// Streaming CDF writer into a caller-supplied file (read access is needed
/// only to compute the MD5 at `finish`).
pub struct CdfWriter<W: Read + Write + Seek> {
    out: W,
    opts: WriterOptions,
    vars: Vec<WVar>,
    attrs: Vec<WAttr>,
    /// Header written; definitions are frozen.
    sealed: bool,
    /// End of the written data.
    pos: u64,
    failed: bool,
    gdr_off: u64,
}

fn usage<T>(msg: impl Into<String>) -> Result<T, CdfError> {
    Err(CdfError::Usage(msg.into()))
}

fn put_i32(b: &mut Vec<u8>, v: i32) {
    b.extend_from_slice(&v.to_be_bytes());
}
fn put_i64(b: &mut Vec<u8>, v: i64) {
    b.extend_from_slice(&v.to_be_bytes());
}
fn put_name(b: &mut Vec<u8>, s: &str) {
    let mut n = [0u8; 256];
    n[..s.len()].copy_from_slice(s.as_bytes());
    b.extend_from_slice(&n);
}

fn check_name(s: &str) -> Result<(), CdfError> {
    if s.is_empty() || s.len() > 256 || s.as_bytes().contains(&0) {
        return usage(format!("invalid name {s:?} (1..=256 bytes, no NUL)"));
    }
    Ok(())
}

impl<W: Read + Write + Seek> CdfWriter<W> {
    /// Starts a CDF at offset 0 of `out` (the caller truncates/creates it).
    pub fn new(out: W, opts: WriterOptions) -> Result<Self, CdfError> {
        if opts.vxr_entries < 2 {
            return usage("vxr_entries must be at least 2");
        }
        Ok(CdfWriter {
            out,
            opts,
            vars: Vec::new(),
            attrs: Vec::new(),
            sealed: false,
            pos: 0,
            failed: false,
            gdr_off: 0,
        })
    }

    fn check_open(&self) -> Result<(), CdfError> {
        if self.failed {
            return usage("writer failed earlier");
        }
        Ok(())
    }

    fn check_defining(&self) -> Result<(), CdfError> {
        self.check_open()?;
        if self.sealed {
            return usage("definitions are frozen once records are appended");
        }
        Ok(())
    }

    fn attr_index(&mut self, name: &str, scope: Scope) -> Result<usize, CdfError> {
        self.check_defining()?;
        if let Some(i) = self.attrs.iter().position(|a| a.name == name) {
            if self.attrs[i].scope != scope {
                return usage(format!(
                    "attribute {name:?} already has {:?} scope",
                    self.attrs[i].scope
                ));
            }
            return Ok(i);
        }
        check_name(name)?;
        self.attrs.push(WAttr {
            name: name.to_string(),
            scope,
            entries: Vec::new(),
        });
        Ok(self.attrs.len() - 1)
    }

    /// Declares an attribute (possibly with no entries) to fix its number.
    pub fn declare_attr(&mut self, name: &str, scope: Scope) -> Result<(), CdfError> {
        self.attr_index(name, scope).map(|_| ())
    }

    /// A global attribute with entries 0, 1, ...
    pub fn global_attr(&mut self, name: &str, entries: Vec<CdfValues>) -> Result<(), CdfError> {
        for (i, v) in entries.into_iter().enumerate() {
            self.global_entry(name, i, v)?;
        }
        Ok(())
    }

    /// One global attribute entry with an explicit entry number.
    pub fn global_entry(
        &mut self,
        name: &str,
        entry: usize,
        value: CdfValues,
    ) -> Result<(), CdfError> {
        check_value(&value)?;
        if entry > i32::MAX as usize {
            return usage("entry number too large");
        }
        let i = self.attr_index(name, Scope::Global)?;
        let e = &mut self.attrs[i].entries;
        e.retain(|(n, _)| *n != entry);
        e.push((entry, value));
        e.sort_by_key(|(n, _)| *n);
        Ok(())
    }

    /// A variable attribute entry, stored in the value's own CDF type.
    pub fn var_attr(&mut self, var: VarId, name: &str, value: CdfValues) -> Result<(), CdfError> {
        check_value(&value)?;
        if var.0 >= self.vars.len() {
            return usage("unknown variable id");
        }
        let i = self.attr_index(name, Scope::Variable)?;
        let e = &mut self.attrs[i].entries;
        e.retain(|(n, _)| *n != var.0);
        e.push((var.0, value));
        e.sort_by_key(|(n, _)| *n);
        Ok(())
    }

    /// A variable attribute entry converted to the variable's own type, as
    /// ISTP requires for FILLVAL, VALIDMIN, VALIDMAX, SCALEMIN, SCALEMAX.
    /// Integer targets need exact values.
    pub fn var_attr_own_type(
        &mut self,
        var: VarId,
        name: &str,
        value: CdfValues,
    ) -> Result<(), CdfError> {
        let dt = self
            .vars
            .get(var.0)
            .map(|v| v.spec.data_type)
            .ok_or(CdfError::Usage("unknown variable id".into()))?;
        let v = value.convert_to(dt)?;
        self.var_attr(var, name, v)
    }

    /// Defines a zVariable. Variables are numbered in definition order.
    pub fn add_var(&mut self, spec: VarSpec) -> Result<VarId, CdfError> {
        self.check_defining()?;
        check_name(&spec.name)?;
        if self.vars.iter().any(|v| v.spec.name == spec.name) {
            return usage(format!("duplicate variable {:?}", spec.name));
        }
        if spec.num_elems < 1
            || (!spec.data_type.is_char() && spec.num_elems != 1)
            || spec.num_elems > i32::MAX as usize
        {
            return usage(format!(
                "num_elems {} invalid for {}",
                spec.num_elems, spec.data_type
            ));
        }
        if spec.dims.len() > MAX_DIMS || spec.dims.iter().any(|&d| d == 0 || d > i32::MAX as usize)
        {
            return usage(format!("invalid dims {:?}", spec.dims));
        }
        match spec.compression {
            Compression::None => {}
            Compression::Gzip(l) if (1..=9).contains(&l) => {}
            c => return usage(format!("unsupported compression {c:?} (GZIP levels 1..=9)")),
        }
        let epr = spec
            .dims
            .iter()
            .try_fold(spec.num_elems, |a, &d| a.checked_mul(d))
            .filter(|&e| {
                e.checked_mul(spec.data_type.size())
                    .is_some_and(|b| b <= i32::MAX as usize)
            })
            .ok_or(CdfError::Usage("record too large".into()))?;
        let rec_bytes = epr * spec.data_type.size();
        let bf = spec
            .blocking_factor
            .unwrap_or((BLOCK_BYTES / rec_bytes).max(1));
        if bf == 0 || bf > i32::MAX as usize {
            return usage("blocking factor must be 1..=2^31-1");
        }
        if let Some(p) = &spec.pad {
            if p.data_type() != spec.data_type || p.len() != spec.num_elems {
                return usage(format!("pad value must be one {} value", spec.data_type));
            }
        }
        let vdr_bf = match (spec.blocking_factor, spec.compression) {
            (None, Compression::None) => 0,
            _ => bf,
        };
        self.vars.push(WVar {
            spec,
            epr,
            rec_bytes,
            bf,
            vdr_bf,
            vdr_off: 0,
            records: 0,
            buf: Vec::new(),
            blocks: Vec::new(),
        });
        Ok(VarId(self.vars.len() - 1))
    }

    /// Looks a variable up by name.
    pub fn var_id(&self, name: &str) -> Option<VarId> {
        self.vars
            .iter()
            .position(|v| v.spec.name == name)
            .map(VarId)
    }

    /// Appends whole records, row-major and flattened: `values.len()` must be a
    /// multiple of the elements per record. `T` must store the variable's
    /// type (f32 for CDF_REAL4, i64 for CDF_TIME_TT2000, u8 for CDF_CHAR, ...).
    pub fn append_records<T: CdfElem + Sync>(
        &mut self,
        var: VarId,
        values: &[T],
    ) -> Result<(), CdfError> {
        self.check_open()?;
        let v = self
            .vars
            .get(var.0)
            .ok_or(CdfError::Usage("unknown variable id".into()))?;
        if !T::accepts(v.spec.data_type) {
            return usage(format!(
                "{} values for {} variable {:?}",
                T::RUST_NAME,
                v.spec.data_type,
                v.spec.name
            ));
        }
        if !values.len().is_multiple_of(v.epr) {
            return usage(format!(
                "{} elements is not a whole number of records of {} for {:?}",
                values.len(),
                v.epr,
                v.spec.name
            ));
        }
        let n = (values.len() / v.epr) as u64;
        if !v.spec.record_vary && v.records + n > 1 {
            return usage(format!(
                "non-record-varying {:?} takes one record",
                v.spec.name
            ));
        }
        if v.records + n > i32::MAX as u64 {
            return usage("more than 2^31-1 records");
        }
        if !self.sealed {
            self.seal()?;
        }
        let mut rest = values;
        while !rest.is_empty() {
            let v = &mut self.vars[var.0];
            let have = v.buf.len() / v.rec_bytes;
            if have == 0 && rest.len() >= 2 * v.bf * v.epr {
                // Whole blocks from here: encoded and compressed on all cores, then
                // written in order (the file is the same as block by block).
                let per = v.bf * v.epr;
                let whole = rest.len() / per * per;
                let (now, later) = rest.split_at(whole);
                let compression = v.spec.compression;
                let recs: Vec<Vec<u8>> = now
                    .par_chunks(per)
                    .map(|c| {
                        let mut raw = Vec::with_capacity(c.len() * T::SIZE);
                        T::encode_slice(c, &mut raw);
                        block_record(&raw, compression)
                    })
                    .collect::<Result<_, _>>()?;
                for rec in recs {
                    let v = &mut self.vars[var.0];
                    let first = v.records;
                    v.records += v.bf as u64;
                    let last = v.records - 1;
                    let off = self.write_at_end(&rec)?;
                    self.vars[var.0].blocks.push((first, last, off));
                }
                rest = later;
                continue;
            }
            let take = (v.bf - have).min(rest.len() / v.epr);
            let (now, later) = rest.split_at(take * v.epr);
            T::encode_slice(now, &mut v.buf);
            v.records += take as u64;
            rest = later;
            if v.buf.len() / v.rec_bytes == v.bf {
                self.flush_block(var.0)?;
            }
        }
        Ok(())
    }

    /// Appends records given as typed values (the variant's element type must
    /// store the variable's type).
    pub fn append_values(&mut self, var: VarId, values: &CdfValues) -> Result<(), CdfError> {
        match values {
            CdfValues::Int1(x) | CdfValues::Byte(x) => self.append_records(var, x),
            CdfValues::Int2(x) => self.append_records(var, x),
            CdfValues::Int4(x) => self.append_records(var, x),
            CdfValues::Int8(x) | CdfValues::TimeTt2000(x) => self.append_records(var, x),
            CdfValues::Uint1(x) | CdfValues::Char(x) | CdfValues::Uchar(x) => {
                self.append_records(var, x)
            }
            CdfValues::Uint2(x) => self.append_records(var, x),
            CdfValues::Uint4(x) => self.append_records(var, x),
            CdfValues::Real4(x) | CdfValues::Float(x) => self.append_records(var, x),
            CdfValues::Real8(x) | CdfValues::Double(x) | CdfValues::Epoch(x) => {
                self.append_records(var, x)
            }
            CdfValues::Epoch16(x) => self.append_records(var, x),
        }
    }

    /// Appends strings to a character variable, each blank-padded to
    /// `num_elems` bytes (longer strings are an error).
    pub fn append_strings(&mut self, var: VarId, strings: &[&str]) -> Result<(), CdfError> {
        let ne = self
            .vars
            .get(var.0)
            .map(|v| v.spec.num_elems)
            .ok_or(CdfError::Usage("unknown variable id".into()))?;
        let mut b = Vec::with_capacity(strings.len() * ne);
        for s in strings {
            if s.len() > ne {
                return usage(format!("string {s:?} longer than {ne} bytes"));
            }
            b.extend_from_slice(s.as_bytes());
            b.resize(b.len() + ne - s.len(), b' ');
        }
        self.append_records(var, &b)
    }

    fn write_at_end(&mut self, bytes: &[u8]) -> Result<u64, CdfError> {
        let off = self.pos;
        self.patch(off, bytes)?;
        self.pos += bytes.len() as u64;
        Ok(off)
    }

    fn patch(&mut self, off: u64, bytes: &[u8]) -> Result<(), CdfError> {
        let r = self
            .out
            .seek(SeekFrom::Start(off))
            .and_then(|_| self.out.write_all(bytes));
        if let Err(e) = r {
            self.failed = true;
            return Err(e.into());
        }
        Ok(())
    }

    /// Writes magic, CDR, GDR, ADR/AEDRs, CPRs and VDRs; fixes definitions.
    fn seal(&mut self) -> Result<(), CdfError> {
        let mut h: Vec<u8> = Vec::new();
        h.extend_from_slice(&MAGIC1_V3.to_be_bytes());
        h.extend_from_slice(&MAGIC2_PLAIN.to_be_bytes());
        // CDR
        let gdr_off = 8 + CDR_SIZE;
        put_i64(&mut h, CDR_SIZE as i64);
        put_i32(&mut h, REC_CDR);
        put_i64(&mut h, gdr_off as i64);
        put_i32(&mut h, 3);
        put_i32(&mut h, RELEASE);
        put_i32(&mut h, ENCODING_IBMPC);
        let flags = 1 | 2 | if self.opts.checksum { 4 | 8 } else { 0 };
        put_i32(&mut h, flags);
        put_i32(&mut h, 0);
        put_i32(&mut h, 0);
        put_i32(&mut h, 0); // increment
        put_i32(&mut h, -1); // identifier
        put_i32(&mut h, -1);
        put_name(&mut h, COPYRIGHT);

        // Layout: GDR, then each ADR followed by its AEDRs, then CPR+VDR per variable.
        let adr_start = gdr_off + GDR_FIXED;
        let mut off = adr_start;
        let mut adr_offs = Vec::new();
        let mut entry_sizes: Vec<Vec<u64>> = Vec::new();
        for a in &self.attrs {
            adr_offs.push(off);
            off += ADR_SIZE;
            let sizes: Vec<u64> = a
                .entries
                .iter()
                .map(|(_, v)| AEDR_FIXED + value_bytes(v).len() as u64)
                .collect();
            off += sizes.iter().sum::<u64>();
            entry_sizes.push(sizes);
        }
        let mut vdr_offs = Vec::new();
        let mut cpr_offs = Vec::new();
        for v in &self.vars {
            if let Compression::Gzip(_) = v.spec.compression {
                cpr_offs.push(off as i64);
                off += CPR_SIZE;
            } else {
                cpr_offs.push(-1);
            }
            vdr_offs.push(off);
            off += vdr_size(&v.spec);
        }
        let header_end = off;

        // GDR
        put_i64(&mut h, GDR_FIXED as i64);
        put_i32(&mut h, REC_GDR);
        put_i64(&mut h, 0); // rVDRhead
        put_i64(&mut h, vdr_offs.first().map_or(0, |&o| o as i64));
        put_i64(&mut h, adr_offs.first().map_or(0, |&o| o as i64));
        put_i64(&mut h, 0); // eof, patched at finish
        put_i32(&mut h, 0); // NrVars
        put_i32(&mut h, self.attrs.len() as i32);
        put_i32(&mut h, -1); // rMaxRec
        put_i32(&mut h, 0); // rNumDims
        put_i32(&mut h, self.vars.len() as i32);
        put_i64(&mut h, 0); // UIRhead
        put_i32(&mut h, 0);
        put_i32(&mut h, self.opts.leap_second_last_updated);
        put_i32(&mut h, -1);

        for (ai, a) in self.attrs.iter().enumerate() {
            let global = a.scope == Scope::Global;
            let first_entry = if a.entries.is_empty() {
                0
            } else {
                adr_offs[ai] + ADR_SIZE
            };
            let max_entry = a.entries.iter().map(|(n, _)| *n as i32).max().unwrap_or(-1);
            put_i64(&mut h, ADR_SIZE as i64);
            put_i32(&mut h, REC_ADR);
            put_i64(&mut h, adr_offs.get(ai + 1).map_or(0, |&o| o as i64));
            put_i64(&mut h, if global { first_entry as i64 } else { 0 });
            put_i32(&mut h, if global { 1 } else { 2 });
            put_i32(&mut h, ai as i32);
            put_i32(&mut h, if global { a.entries.len() as i32 } else { 0 });
            put_i32(&mut h, if global { max_entry } else { -1 });
            put_i32(&mut h, 0);
            put_i64(&mut h, if global { 0 } else { first_entry as i64 });
            put_i32(&mut h, if global { 0 } else { a.entries.len() as i32 });
            put_i32(&mut h, if global { -1 } else { max_entry });
            put_i32(&mut h, -1);
            put_name(&mut h, &a.name);
            let mut eoff = adr_offs[ai] + ADR_SIZE;
            for (k, (num, v)) in a.entries.iter().enumerate() {
                let size = entry_sizes[ai][k];
                let next = if k + 1 < a.entries.len() {
                    (eoff + size) as i64
                } else {
                    0
                };
                let vb = value_bytes(v);
                put_i64(&mut h, size as i64);
                put_i32(&mut h, if global { REC_AGREDR } else { REC_AZEDR });
                put_i64(&mut h, next);
                put_i32(&mut h, ai as i32);
                put_i32(&mut h, v.data_type().code());
                put_i32(&mut h, *num as i32);
                let (ne, nstrings) = match v {
                    CdfValues::Char(_) | CdfValues::Uchar(_) => {
                        let s = String::from_utf8_lossy(&vb).matches("\\N ").count() + 1;
                        (vb.len(), s)
                    }
                    _ => (v.len(), 0),
                };
                put_i32(&mut h, ne as i32);
                put_i32(&mut h, nstrings as i32);
                put_i32(&mut h, 0);
                put_i32(&mut h, 0);
                put_i32(&mut h, -1);
                put_i32(&mut h, -1);
                h.extend_from_slice(&vb);
                eoff += size;
            }
        }

        for (vi, v) in self.vars.iter().enumerate() {
            let s = &v.spec;
            if let Compression::Gzip(level) = s.compression {
                put_i64(&mut h, CPR_SIZE as i64);
                put_i32(&mut h, REC_CPR);
                put_i32(&mut h, CTYPE_GZIP);
                put_i32(&mut h, 0);
                put_i32(&mut h, 1);
                put_i32(&mut h, level as i32);
            }
            let mut flags = 2; // pad value present
            if s.record_vary {
                flags |= 1;
            }
            if s.compression != Compression::None {
                flags |= 4;
            }
            put_i64(&mut h, vdr_size(s) as i64);
            put_i32(&mut h, REC_ZVDR);
            put_i64(&mut h, vdr_offs.get(vi + 1).map_or(0, |&o| o as i64));
            put_i32(&mut h, s.data_type.code());
            put_i32(&mut h, -1); // MaxRec, patched
            put_i64(&mut h, 0); // VXRhead, patched
            put_i64(&mut h, 0); // VXRtail, patched
            put_i32(&mut h, flags);
            put_i32(&mut h, 0); // no sparse records
            put_i32(&mut h, 0);
            put_i32(&mut h, -1);
            put_i32(&mut h, -1);
            put_i32(&mut h, s.num_elems as i32);
            put_i32(&mut h, vi as i32);
            put_i64(&mut h, cpr_offs[vi]);
            put_i32(&mut h, v.vdr_bf as i32);
            put_name(&mut h, &s.name);
            put_i32(&mut h, s.dims.len() as i32);
            for &d in &s.dims {
                put_i32(&mut h, d as i32);
            }
            for _ in &s.dims {
                put_i32(&mut h, -1); // all dimensions vary
            }
            let pad = s
                .pad
                .clone()
                .unwrap_or_else(|| CdfValues::default_pad(s.data_type, s.num_elems));
            pad.encode_le(&mut h);
        }
        if h.len() as u64 != header_end {
            return Err(CdfError::Usage(format!(
                "internal layout error: {} != {header_end}",
                h.len()
            )));
        }
        for (v, &o) in self.vars.iter_mut().zip(&vdr_offs) {
            v.vdr_off = o;
        }
        self.gdr_off = gdr_off;
        self.sealed = true;
        self.pos = 0;
        self.write_at_end(&h)?;
        Ok(())
    }

    /// Writes the pending records of a variable as one VVR or CVVR.
    fn flush_block(&mut self, vi: usize) -> Result<(), CdfError> {
        let v = &mut self.vars[vi];
        if v.buf.is_empty() {
            return Ok(());
        }
        let n = (v.buf.len() / v.rec_bytes) as u64;
        let first = v.records - n;
        let mut raw = std::mem::take(&mut v.buf);
        let rec = block_record(&raw, v.spec.compression)?;
        raw.clear();
        self.vars[vi].buf = raw; // reuse the allocation
        let off = self.write_at_end(&rec)?;
        self.vars[vi].blocks.push((first, first + n - 1, off));
        Ok(())
    }

    /// Writes a VXR with the given entries; returns its offset.
    fn write_vxr(&mut self, entries: &[(u64, u64, u64)]) -> Result<u64, CdfError> {
        let n = entries.len();
        let mut b = Vec::with_capacity(VXR_FIXED as usize + 16 * n);
        put_i64(&mut b, (VXR_FIXED + 16 * n as u64) as i64);
        put_i32(&mut b, REC_VXR);
        put_i64(&mut b, 0); // VXRnext, patched for chained VXRs
        put_i32(&mut b, n as i32);
        put_i32(&mut b, n as i32);
        for e in entries {
            put_i32(&mut b, e.0 as i32);
        }
        for e in entries {
            put_i32(&mut b, e.1 as i32);
        }
        for e in entries {
            put_i64(&mut b, e.2 as i64);
        }
        self.write_at_end(&b)
    }

    /// Builds the VXR tree for a variable: leaves hold blocks, upper levels
    /// hold VXRs; the top level (at most `vxr_entries` VXRs) is chained.
    fn write_index(&mut self, vi: usize) -> Result<(u64, u64), CdfError> {
        let e = self.opts.vxr_entries;
        let mut level: Vec<(u64, u64, u64)> = std::mem::take(&mut self.vars[vi].blocks);
        if level.is_empty() {
            return Ok((0, 0));
        }
        let mut nodes: Vec<(u64, u64, u64)>;
        loop {
            nodes = Vec::new();
            for chunk in level.chunks(e) {
                let off = self.write_vxr(chunk)?;
                nodes.push((chunk[0].0, chunk[chunk.len() - 1].1, off));
            }
            if nodes.len() <= e {
                break;
            }
            level = nodes;
        }
        for w in nodes.windows(2) {
            self.patch(w[0].2 + 12, &(w[1].2 as i64).to_be_bytes())?;
        }
        Ok((nodes[0].2, nodes[nodes.len() - 1].2))
    }

    /// Flushes pending records, writes indices, fixes pointers, appends the
    /// MD5 if requested, and returns the output.
    pub fn finish(mut self) -> Result<W, CdfError> {
        self.check_open()?;
        if !self.sealed {
            self.seal()?;
        }
        for vi in 0..self.vars.len() {
            self.flush_block(vi)?;
        }
        for vi in 0..self.vars.len() {
            let (head, tail) = self.write_index(vi)?;
            let v = &self.vars[vi];
            let max_rec = v.records as i64 - 1;
            let mut p = Vec::with_capacity(20);
            put_i32(&mut p, max_rec as i32);
            put_i64(&mut p, head as i64);
            put_i64(&mut p, tail as i64);
            let at = v.vdr_off + 24;
            self.patch(at, &p)?;
        }
        let eof = self.pos;
        self.patch(self.gdr_off + 36, &(eof as i64).to_be_bytes())?;
        if self.opts.checksum {
            use md5::{Digest, Md5};
            self.out.flush()?;
            self.out.seek(SeekFrom::Start(0))?;
            let mut h = Md5::new();
            let mut buf = vec![0u8; 1 << 20];
            let mut left = eof;
            while left > 0 {
                let n = left.min(buf.len() as u64) as usize;
                self.out.read_exact(&mut buf[..n])?;
                h.update(&buf[..n]);
                left -= n as u64;
            }
            let d = h.finalize();
            self.write_at_end(&d)?;
        }
        self.out.flush()?;
        Ok(self.out)
    }
}

/// One block of raw records as its VVR, or as a CVVR where GZIP pays (as the CDF
/// library decides). GZIP by libdeflate: the stream any gzip decoder reads, 3–7×
/// faster than miniz_oxide at level 6 on product variables (docs/bench.md).
fn block_record(raw: &[u8], compression: Compression) -> Result<Vec<u8>, CdfError> {
    let mut rec = Vec::new();
    if let Compression::Gzip(level) = compression {
        let lvl = libdeflater::CompressionLvl::new(level as i32)
            .map_err(|_| CdfError::Usage(format!("GZIP level {level} out of range")))?;
        let mut c = libdeflater::Compressor::new(lvl);
        let mut out = vec![0u8; c.gzip_compress_bound(raw.len())];
        let n = c
            .gzip_compress(raw, &mut out)
            .map_err(|e| CdfError::Usage(format!("GZIP: {e:?}")))?;
        out.truncate(n);
        // Keep raw data when compression does not pay (as the CDF library does).
        if n as u64 + CVVR_HEADER < raw.len() as u64 + VVR_HEADER {
            rec.reserve(CVVR_HEADER as usize + n);
            put_i64(&mut rec, (CVVR_HEADER + n as u64) as i64);
            put_i32(&mut rec, REC_CVVR);
            put_i32(&mut rec, 0);
            put_i64(&mut rec, n as i64);
            rec.extend_from_slice(&out);
            return Ok(rec);
        }
    }
    rec.reserve(VVR_HEADER as usize + raw.len());
    put_i64(&mut rec, (VVR_HEADER + raw.len() as u64) as i64);
    put_i32(&mut rec, REC_VVR);
    rec.extend_from_slice(raw);
    Ok(rec)
}

/// Bytes stored for an attribute entry (an empty string is one NUL).
fn value_bytes(v: &CdfValues) -> Vec<u8> {
    let mut b = Vec::new();
    v.encode_le(&mut b);
    if b.is_empty() {
        b.push(0);
    }
    b
}

fn check_value(v: &CdfValues) -> Result<(), CdfError> {
    if v.is_empty() && !v.data_type().is_char() {
        return usage("empty numeric attribute entry");
    }
    if v.len() > (i32::MAX as usize) / 16 {
        return usage("attribute entry too large");
    }
    Ok(())
}

fn vdr_size(s: &VarSpec) -> u64 {
    VDR_FIXED + 4 + 8 * s.dims.len() as u64 + (s.num_elems * s.data_type.size()) as u64
}
