//! HDF5 form of a product: one dataset per variable, the attributes typed as in
//! the model, global attributes on the root group. Read it with h5py.

use super::{PData, Product, WriteOptions};
use crate::io::cdf::CdfValues;
use crate::io::IoError;
use hdf5::types::VarLenUnicode;
use std::path::Path;

const CHUNK: usize = 16_384;

fn h5e(path: &Path, e: hdf5::Error) -> IoError {
    IoError::Schema(format!("{}: HDF5: {e}", path.display()))
}

fn vlu(path: &Path, s: &str) -> Result<VarLenUnicode, IoError> {
    s.parse::<VarLenUnicode>()
        .map_err(|e| IoError::Schema(format!("{}: HDF5 string: {e}", path.display())))
}

fn put_attr(path: &Path, loc: &hdf5::Location, name: &str, v: &CdfValues) -> Result<(), IoError> {
    let e = |x| h5e(path, x);
    macro_rules! arr {
        ($t:ty, $x:expr) => {{
            let x: &[$t] = $x;
            if x.len() == 1 {
                loc.new_attr::<$t>()
                    .create(name)
                    .map_err(e)?
                    .write_scalar(&x[0])
                    .map_err(e)?;
            } else {
                loc.new_attr::<$t>()
                    .shape([x.len()])
                    .create(name)
                    .map_err(e)?
                    .write_raw(x)
                    .map_err(e)?;
            }
        }};
    }
    match v {
        CdfValues::Char(_) | CdfValues::Uchar(_) => {
            let s = vlu(path, &v.as_text().unwrap_or_default())?;
            loc.new_attr::<VarLenUnicode>()
                .create(name)
                .map_err(e)?
                .write_scalar(&s)
                .map_err(e)?;
        }
        CdfValues::Real4(x) | CdfValues::Float(x) => arr!(f32, x),
        CdfValues::Real8(x) | CdfValues::Double(x) | CdfValues::Epoch(x) => arr!(f64, x),
        CdfValues::Int8(x) | CdfValues::TimeTt2000(x) => arr!(i64, x),
        CdfValues::Int4(x) => arr!(i32, x),
        CdfValues::Int2(x) => arr!(i16, x),
        CdfValues::Int1(x) | CdfValues::Byte(x) => arr!(i8, x),
        CdfValues::Uint4(x) => arr!(u32, x),
        CdfValues::Uint2(x) => arr!(u16, x),
        CdfValues::Uint1(x) => arr!(u8, x),
        CdfValues::Epoch16(x) => {
            let flat: Vec<f64> = x.iter().flatten().copied().collect();
            arr!(f64, &flat)
        }
    }
    Ok(())
}

pub(super) fn write_h5(path: &Path, p: &Product, opts: &WriteOptions) -> Result<(), IoError> {
    let e = |x| h5e(path, x);
    crate::io::quiet_hdf5();
    let f = hdf5::File::create(path).map_err(e)?;
    for (k, entries) in &p.globals {
        if entries.len() == 1 {
            put_attr(path, &f, k, &entries[0])?;
        } else {
            let s: Vec<VarLenUnicode> = entries
                .iter()
                .map(|x| vlu(path, &x.as_text().unwrap_or_default()))
                .collect::<Result<_, _>>()?;
            f.new_attr::<VarLenUnicode>()
                .shape([s.len()])
                .create(k.as_str())
                .map_err(e)?
                .write_raw(&s)
                .map_err(e)?;
        }
    }
    for v in &p.vars {
        let shape: Vec<usize> = v.dims.iter().map(|d| p.dim_len(d).unwrap_or(0)).collect();
        let n_rec = shape.first().copied().unwrap_or(0);
        let chunked = v.record_varying && n_rec > 0 && opts.deflate > 0;
        let mut chunk = vec![CHUNK.min(n_rec.max(1))];
        chunk.extend(shape.iter().skip(1));
        macro_rules! ds {
            ($t:ty, $x:expr) => {{
                let b = f.new_dataset::<$t>().shape(shape.clone());
                let b = if chunked {
                    b.chunk(chunk.clone())
                        .shuffle()
                        .deflate(opts.deflate.min(9) as u8)
                } else {
                    b
                };
                let ds = b.create(v.name.as_str()).map_err(e)?;
                if chunked && super::chunks::applies(&v.data) {
                    let d = super::chunks::Deferred {
                        name: &v.name,
                        data: &v.data,
                        inner: p.inner_len(v),
                        chunk_rows: chunk[0],
                    };
                    super::chunks::store(path, &ds, &d, opts.deflate.min(9))?;
                } else if !$x.is_empty() {
                    ds.write_raw($x).map_err(e)?;
                }
                ds
            }};
        }
        let ds = match &v.data {
            PData::Tt2000(x) | PData::I64(x) => ds!(i64, x.as_slice()),
            PData::F32(x) => ds!(f32, x.as_slice()),
            PData::F64(x) => ds!(f64, x.as_slice()),
            PData::U32(x) => ds!(u32, x.as_slice()),
            PData::U8(x) => ds!(u8, x.as_slice()),
            PData::Str(s) => {
                let s: Vec<VarLenUnicode> =
                    s.iter().map(|x| vlu(path, x)).collect::<Result<_, _>>()?;
                ds!(VarLenUnicode, s.as_slice())
            }
        };
        for (k, a) in &v.attrs {
            put_attr(path, &ds, k, a)?;
        }
        // Dimension names, so that a reader can line variables up without the schema.
        let names = v.dims.join(" ");
        put_attr(path, &ds, "DIMENSION_NAMES", &CdfValues::text(&names))?;
    }
    f.close().map_err(e)
}
