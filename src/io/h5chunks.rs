//! Reading chunked NetCDF-4/HDF5 variables on all cores.
//!
//! HDF5 inflates a variable's chunks one after the other, under the process-wide
//! lock that it shares with libnetcdf, so reading L1 was serial: zlib and HDF5
//! took a fifth of the offsets stage. Here the chunk index is read through HDF5
//! (under its lock, a few calls per variable), and the chunks themselves with
//! positioned reads of the file, then inflated (libdeflate), unshuffled and
//! decoded in parallel.
//!
//! Only the layouts that libnetcdf writes qualify: a chunked dataset of a
//! little-endian integer or float type, rank 1 or 2 with whole rows per chunk,
//! every chunk written, filters shuffle and deflate only (either, both or none).
//! For anything else [`ChunkedFile::read`] returns None and the caller reads
//! through the library, which then gives the values or the error.

use hdf5::filters::Filter;
use hdf5::types::{FloatSize, IntSize, TypeDescriptor};
use rayon::prelude::*;
use std::os::unix::fs::FileExt;
use std::path::Path;

/// An element type the fast path decodes.
pub trait Elem: Copy + Default + Send + Sync {
    const SIZE: usize;
    fn is(td: &TypeDescriptor) -> bool;
    fn from_le(b: &[u8]) -> Self;
}

macro_rules! elem {
    ($t:ty, $n:expr, $pat:pat) => {
        impl Elem for $t {
            const SIZE: usize = $n;
            fn is(td: &TypeDescriptor) -> bool {
                matches!(td, $pat)
            }
            #[inline]
            fn from_le(b: &[u8]) -> Self {
                let mut a = [0u8; $n];
                a.copy_from_slice(b);
                <$t>::from_le_bytes(a)
            }
        }
    };
}
elem!(i64, 8, TypeDescriptor::Integer(IntSize::U8));
elem!(u8, 1, TypeDescriptor::Unsigned(IntSize::U1));
elem!(f32, 4, TypeDescriptor::Float(FloatSize::U4));
elem!(f64, 8, TypeDescriptor::Float(FloatSize::U8));

/// One file open for chunk reads.
pub struct ChunkedFile {
    h5: hdf5::File,
    raw: std::fs::File,
}

/// Where a chunk is and which of its filters were applied.
struct Chunk {
    addr: u64,
    size: usize,
    deflated: bool,
    shuffled: bool,
}

/// Most chunks per variable that the fast path takes (an L1 day at 8/16 S/s
/// written by `fgmcal simulate` has 67 per sample variable).
const MAX_CHUNKS: usize = 4096;

impl ChunkedFile {
    /// Open `path` read-only (None where HDF5 cannot: the caller's library read
    /// then reports why).
    pub fn open(path: &Path) -> Option<ChunkedFile> {
        super::quiet_hdf5();
        let h5 = hdf5::File::open(path).ok()?;
        let raw = std::fs::File::open(path).ok()?;
        Some(ChunkedFile { h5, raw })
    }

    /// All values of dataset `name`, row-major, if its layout qualifies and it
    /// holds exactly `len` values (a shorter dataset on a shared unlimited
    /// dimension reads as padded through libnetcdf: that is left to it).
    pub fn read<T: Elem>(&self, name: &str, len: usize) -> Option<Vec<T>> {
        let ds = self.h5.dataset(name).ok()?;
        let shape = ds.shape();
        if shape.is_empty() || shape.len() > 2 || shape.iter().product::<usize>() != len {
            return None;
        }
        let dt = ds.dtype().ok()?;
        if T::SIZE > 1 && dt.byte_order() != hdf5::datatype::ByteOrder::LittleEndian {
            return None;
        }
        if !T::is(&dt.to_descriptor().ok()?) {
            return None;
        }
        let chunk = ds.chunk()?;
        let inner = shape.get(1).copied().unwrap_or(1);
        if chunk.len() != shape.len() || chunk.get(1).is_some_and(|&c| c != inner) {
            return None;
        }
        let (mut shuffle, mut deflate) = (None, None);
        for (i, f) in ds.filters().iter().enumerate() {
            match f {
                Filter::Shuffle => shuffle = Some(i),
                Filter::Deflate(_) => deflate = Some(i),
                _ => return None,
            }
        }
        // Written shuffle first, then deflate (read in the reverse order).
        if matches!((shuffle, deflate), (Some(s), Some(d)) if s > d) {
            return None;
        }
        if len == 0 {
            return Some(Vec::new());
        }
        let rows_per = chunk[0];
        if rows_per == 0 {
            return None;
        }
        let n = shape[0].div_ceil(rows_per);
        // Each chunk lookup of HDF5 1.10 walks the chunk index (measured: 40 003
        // chunks of one row took 36-66 s in a debug build): with that many chunks
        // the library's own read is faster.
        if n > MAX_CHUNKS {
            return None;
        }
        if ds.num_chunks()? != n {
            return None;
        }
        let rank = shape.len();
        let mut chunks: Vec<Chunk> = Vec::with_capacity(n);
        let id = ds.id();
        for k in 0..n {
            let mut coord = vec![0u64; rank];
            coord[0] = (k * rows_per) as u64;
            let (mut mask, mut addr, mut size) = (0u32, 0u64, 0u64);
            // SAFETY: `coord` has the dataset's rank, the outputs are plain
            // integers, and the call runs under the library's lock.
            let rc = hdf5::sync::sync(|| unsafe {
                hdf5_sys::h5d::H5Dget_chunk_info_by_coord(
                    id,
                    coord.as_ptr(),
                    &mut mask,
                    &mut addr,
                    &mut size,
                )
            });
            // A chunk never written has no address: libnetcdf fills it; decline.
            if rc < 0 || addr == hdf5_sys::h5::HADDR_UNDEF || size == 0 {
                return None;
            }
            let bit = |p: Option<usize>| p.is_some_and(|p| mask & (1 << p) == 0);
            chunks.push(Chunk {
                addr,
                size: usize::try_from(size).ok()?,
                deflated: bit(deflate),
                shuffled: bit(shuffle),
            });
        }
        let per = rows_per * inner;
        let bytes = per * T::SIZE;
        let mut out = vec![T::default(); len];
        let ok = out
            .par_chunks_mut(per)
            .zip(chunks.par_iter())
            .all(|(dst, c)| self.decode(c, bytes, dst).is_some());
        ok.then_some(out)
    }

    /// One chunk into `dst` (the chunk's values inside the dataset).
    fn decode<T: Elem>(&self, c: &Chunk, bytes: usize, dst: &mut [T]) -> Option<()> {
        let mut raw = vec![0u8; c.size];
        self.raw.read_exact_at(&mut raw, c.addr).ok()?;
        let plain = if c.deflated {
            let mut v = vec![0u8; bytes];
            let n = libdeflater::Decompressor::new()
                .zlib_decompress(&raw, &mut v)
                .ok()?;
            (n == bytes).then_some(v)?
        } else {
            (raw.len() == bytes).then_some(raw)?
        };
        let m = bytes / T::SIZE;
        if c.shuffled && T::SIZE > 1 {
            // Byte j of element i is at j·m + i.
            let mut e = [0u8; 8];
            for (i, d) in dst.iter_mut().enumerate() {
                for (j, b) in e[..T::SIZE].iter_mut().enumerate() {
                    *b = plain[j * m + i];
                }
                *d = T::from_le(&e[..T::SIZE]);
            }
        } else {
            for (d, b) in dst.iter_mut().zip(plain.chunks_exact(T::SIZE)) {
                *d = T::from_le(b);
            }
        }
        Some(())
    }
}
