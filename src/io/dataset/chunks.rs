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

/// Values `a..b` as HDF5's shuffle filter lays them out in a chunk of `n` values:
/// plane j holds byte j (little-endian) of every value; values past `b - a` (an edge
/// chunk, stored whole by HDF5) are zero.
fn shuffled_le(d: &PData, a: usize, b: usize, n: usize) -> Vec<u8> {
    macro_rules! planes {
        ($x:expr, $es:expr) => {{
            let x = &$x[a..b];
            let mut s = vec![0u8; n * $es];
            for (j, plane) in s.chunks_exact_mut(n).enumerate() {
                for (o, v) in plane.iter_mut().zip(x) {
                    *o = v.to_le_bytes()[j];
                }
            }
            s
        }};
    }
    match d {
        PData::Tt2000(x) | PData::I64(x) => planes!(x, 8),
        PData::F64(x) => planes!(x, 8),
        PData::F32(x) => planes!(x, 4),
        PData::U32(x) => planes!(x, 4),
        PData::U8(x) => {
            let mut s = x[a..b].to_vec();
            s.resize(n, 0);
            s
        }
        PData::Str(_) => Vec::new(),
    }
}

/// One chunk as HDF5's shuffle + deflate filters would store it.
fn encode_chunk(v: &Deferred, k: usize, level: u32) -> Result<Vec<u8>, flate2::CompressError> {
    let per_chunk = v.chunk_rows * v.inner;
    let a = k * per_chunk;
    let b = (a + per_chunk).min(v.data.len());
    let shuffled = shuffled_le(v.data, a, b, per_chunk);
    zlib_by_plane(&shuffled, per_chunk, level)
}

/// Bytes of a plane tried before deciding how to store it.
const SAMPLE: usize = 4096;

/// A zlib stream of `data`, whose byte planes (runs of `plane` bytes: after the
/// shuffle, byte j of every element) are deflated or, where a sample of the plane
/// does not compress, kept as stored blocks. The low mantissa bytes of measured
/// float32 values are noise: deflate spends half its time on them and gains
/// nothing. Any zlib decoder reads the result; back-references never cross a
/// plane left stored, since each deflated run is a compressor of its own.
fn zlib_by_plane(data: &[u8], plane: usize, level: u32) -> Result<Vec<u8>, flate2::CompressError> {
    let level = flate2::Compression::new(level.clamp(1, 9));
    let mut out = Vec::with_capacity(data.len() / 2 + 64);
    // CMF 0x78 (deflate, 32 KiB window), FLG 0x01 (fastest, FCHECK valid).
    out.extend([0x78, 0x01]);
    let plane = plane.max(1);
    // Each plane's decision, sampled once.
    let stored: Vec<bool> = data
        .chunks(plane)
        .map(|p| p.len() >= 4 * SAMPLE && !pays(&p[..SAMPLE], level))
        .collect();
    let mut k = 0;
    while k < stored.len() {
        // A run of planes that take the same decision.
        let mut e = k + 1;
        while e < stored.len() && stored[e] == stored[k] {
            e += 1;
        }
        let (i, j) = (k * plane, (e * plane).min(data.len()));
        if stored[k] {
            for b in data[i..j].chunks(65_535) {
                let n = b.len() as u16;
                out.push(0x00); // BFINAL 0, BTYPE 00 (stored); byte-aligned here
                out.extend(n.to_le_bytes());
                out.extend((!n).to_le_bytes());
                out.extend_from_slice(b);
            }
        } else {
            deflate_sync(&data[i..j], level, &mut out)?;
        }
        k = e;
    }
    // An empty final stored block ends the stream; then the Adler-32 of all data.
    out.extend([0x01, 0x00, 0x00, 0xff, 0xff]);
    out.extend(adler2::adler32_slice(data).to_be_bytes());
    Ok(out)
}

/// Whether deflate shrinks `sample` by at least 3 %.
fn pays(sample: &[u8], level: flate2::Compression) -> bool {
    let mut c = flate2::Compress::new(level, false);
    let mut out = Vec::with_capacity(sample.len() + 64);
    match c.compress_vec(sample, &mut out, flate2::FlushCompress::Finish) {
        Ok(flate2::Status::StreamEnd) => out.len() * 100 < sample.len() * 97,
        _ => false,
    }
}

/// Raw deflate blocks of `data`, ended by a sync flush (non-final, byte-aligned),
/// appended to `out`.
fn deflate_sync(
    data: &[u8],
    level: flate2::Compression,
    out: &mut Vec<u8>,
) -> Result<(), flate2::CompressError> {
    let mut c = flate2::Compress::new(level, false);
    let mut pos = 0usize;
    loop {
        out.reserve(data.len() - pos + data.len() / 64 + 64);
        let before = c.total_in();
        c.compress_vec(&data[pos..], out, flate2::FlushCompress::Sync)?;
        pos += (c.total_in() - before) as usize;
        // The flush is complete once all input is taken and output room is left.
        if pos >= data.len() && out.len() < out.capacity() {
            return Ok(());
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn inflate(z: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        flate2::read::ZlibDecoder::new(z)
            .read_to_end(&mut out)
            .unwrap();
        out
    }

    /// Planes of noise, of a constant, and of a short period, in every order, so
    /// that stored and deflated runs alternate; each stream must decode (with its
    /// Adler-32 checked) to the input.
    #[test]
    fn mixed_planes_decode_to_the_input() {
        let plane = 5 * SAMPLE;
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut noise = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        };
        let kinds: Vec<Vec<u8>> = vec![
            (0..plane).map(|_| noise()).collect(),
            vec![0x42; plane],
            (0..plane).map(|i| (i % 16) as u8 * 17).collect(),
        ];
        for order in [[0, 1, 2, 0], [1, 0, 0, 2], [2, 2, 1, 1], [0, 0, 0, 0]] {
            let data: Vec<u8> = order.iter().flat_map(|&k| kinds[k].clone()).collect();
            let z = zlib_by_plane(&data, plane, 1).unwrap();
            assert_eq!(inflate(&z), data, "order {order:?}");
            let noisy = order.iter().filter(|&&k| k == 0).count();
            // Noise planes are stored (5 bytes per 64 KiB block), the rest shrinks.
            assert!(z.len() < noisy * (plane + 10) + (4 - noisy) * plane / 20 + 64);
        }
        // Shorter than a plane's sample threshold, and empty.
        for data in [kinds[0][..100].to_vec(), Vec::new()] {
            assert_eq!(inflate(&zlib_by_plane(&data, 4, 1).unwrap()), data);
        }
    }
}
