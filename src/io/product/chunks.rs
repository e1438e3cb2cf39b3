//! Deflated chunks made on all cores, stored with HDF5's direct chunk write.
//!
//! libnetcdf and HDF5 deflate inside their write calls, one chunk after the other
//! and under a process-wide lock; deflate was 46 % of a reprocess's CPU time. Here
//! the writers define each chunked variable as before (same chunk shape, shuffle
//! and deflate filters, so any reader sees an ordinary file), then the chunks are
//! shuffled and zlib-compressed in parallel with rayon and handed to
//! `H5Dwrite_chunk`, which only stores them.

use super::PData;
use crate::io::IoError;
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;

/// One chunked, filtered variable whose data the writer left for this module.
pub(super) struct Deferred<'a> {
    pub name: &'a str,
    pub data: &'a PData,
    /// Values per record (product of the non-record dimensions).
    pub inner: usize,
    /// Records per chunk, as the dataset was defined.
    pub chunk_rows: usize,
}

/// Whether [`store`] can write this variable: numeric data on a little-endian host
/// (the datasets are native, i.e. little-endian, there).
pub(super) fn applies(data: &PData) -> bool {
    cfg!(target_endian = "little") && !matches!(data, PData::Str(_)) && !data.is_empty()
}

fn elem_size(d: &PData) -> usize {
    match d {
        PData::Tt2000(_) | PData::I64(_) | PData::F64(_) => 8,
        PData::F32(_) | PData::U32(_) => 4,
        PData::U8(_) => 1,
        PData::Str(_) => 0,
    }
}

/// Little-endian bytes of values `a..b` appended to `out`.
fn put_le(d: &PData, a: usize, b: usize, out: &mut Vec<u8>) {
    match d {
        PData::Tt2000(x) | PData::I64(x) => {
            x[a..b].iter().for_each(|v| out.extend(v.to_le_bytes()))
        }
        PData::F64(x) => x[a..b].iter().for_each(|v| out.extend(v.to_le_bytes())),
        PData::F32(x) => x[a..b].iter().for_each(|v| out.extend(v.to_le_bytes())),
        PData::U32(x) => x[a..b].iter().for_each(|v| out.extend(v.to_le_bytes())),
        PData::U8(x) => out.extend_from_slice(&x[a..b]),
        PData::Str(_) => {}
    }
}

/// One chunk as HDF5's shuffle + deflate filters would store it. An edge chunk is
/// padded with zeros to the full chunk shape, as HDF5 stores edge chunks whole.
fn encode_chunk(v: &Deferred, k: usize, level: u32) -> Result<Vec<u8>, std::io::Error> {
    let es = elem_size(v.data);
    let per_chunk = v.chunk_rows * v.inner;
    let a = k * per_chunk;
    let b = (a + per_chunk).min(v.data.len());
    let mut raw = Vec::with_capacity(per_chunk * es);
    put_le(v.data, a, b, &mut raw);
    raw.resize(per_chunk * es, 0);
    // Shuffle: byte j of every element together (a no-op for 1-byte elements).
    let shuffled = if es > 1 {
        let mut s = vec![0u8; raw.len()];
        for (i, e) in raw.chunks_exact(es).enumerate() {
            for (j, &byte) in e.iter().enumerate() {
                s[j * per_chunk + i] = byte;
            }
        }
        s
    } else {
        raw
    };
    let mut z = flate2::write::ZlibEncoder::new(
        Vec::with_capacity(shuffled.len() / 2),
        flate2::Compression::new(level.min(9)),
    );
    z.write_all(&shuffled)?;
    z.finish()
}

/// Compress every chunk of `v` in parallel and store them in dataset `ds`, whose
/// layout (chunk shape, shuffle, deflate) matches `v.chunk_rows` and `v.inner`.
pub(super) fn store(
    path: &Path,
    ds: &hdf5::Dataset,
    v: &Deferred,
    level: u32,
) -> Result<(), IoError> {
    let per_chunk = v.chunk_rows * v.inner;
    if per_chunk == 0 {
        return Ok(());
    }
    let n_chunks = v.data.len().div_ceil(per_chunk);
    let chunks: Vec<Vec<u8>> = (0..n_chunks)
        .into_par_iter()
        .map(|k| encode_chunk(v, k, level))
        .collect::<Result<_, _>>()
        .map_err(|e| IoError::Schema(format!("{}: {}: deflate: {e}", path.display(), v.name)))?;
    let rank = ds.ndim();
    for (k, c) in chunks.iter().enumerate() {
        let mut offset = vec![0u64; rank.max(1)];
        offset[0] = (k * v.chunk_rows) as u64;
        let rc = hdf5::sync::sync(|| unsafe {
            // SAFETY: `offset` has one entry per dataset dimension and `c` is a live
            // buffer of `c.len()` bytes; HDF5 copies it before returning.
            hdf5_sys::h5d::H5Dwrite_chunk(
                ds.id(),
                hdf5_sys::h5p::H5P_DEFAULT,
                0,
                offset.as_ptr(),
                c.len(),
                c.as_ptr().cast(),
            )
        });
        if rc < 0 {
            return Err(IoError::Schema(format!(
                "{}: {}: HDF5 refused chunk {k} of {n_chunks} (H5Dwrite_chunk)",
                path.display(),
                v.name
            )));
        }
    }
    Ok(())
}

/// Open `path` (closed by its writer) and store the deferred variables.
pub(super) fn store_all(path: &Path, vars: &[Deferred], level: u32) -> Result<(), IoError> {
    if vars.is_empty() {
        return Ok(());
    }
    let e = |x: hdf5::Error| IoError::Schema(format!("{}: HDF5: {x}", path.display()));
    let f = hdf5::File::open_rw(path).map_err(e)?;
    for v in vars {
        // libnetcdf renames a variable that shares a dimension's name without being
        // its coordinate variable.
        let ds = f
            .dataset(v.name)
            .or_else(|_| f.dataset(&format!("_nc4_non_coord_{}", v.name)))
            .map_err(e)?;
        store(path, &ds, v, level)?;
    }
    f.close().map_err(e)
}
