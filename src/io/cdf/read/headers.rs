//! The metadata records parsed at open: magic numbers and whole-file compression (CCR),
//! CDR, GDR, the ADR/AEDR attribute chains and the rVDR/zVDR variable chains.
use super::super::codec::{decompress, CTYPE_AHUFF, CTYPE_GZIP, CTYPE_HUFF, CTYPE_RLE};
use super::super::error::{malformed, CdfError};
use super::super::format::*;
use super::super::types::{decode_values, CdfValues, Compression, DataType, SparseRecords};
use super::{be_i32, Attribute, CdfFile, Chain, FileInfo, ReadLimits, Scope, Source, Variable};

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
    pub(super) fn parse(src: Source, len: u64, limits: ReadLimits) -> Result<CdfFile, CdfError> {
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
}
