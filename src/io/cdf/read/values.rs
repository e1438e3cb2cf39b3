//! Decoding a variable's records: pad fill, sparse records, VVR bytes and CVVR
//! decompression, column-major transposition and non-varying dimensions.
use super::super::codec::{decompress, CTYPE_AHUFF, CTYPE_GZIP, CTYPE_HUFF, CTYPE_RLE};
use super::super::error::{malformed, CdfError};
use super::super::format::*;
use super::super::types::{CdfElem, CdfValues, Compression, DataType, SparseRecords};
use super::{be_i32, be_i64, CdfFile, Variable};
use rayon::prelude::*;

impl CdfFile {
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
