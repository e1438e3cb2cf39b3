//! NetCDF-4 form of a product, and reading one back into the model.

use super::chunks::{self, Deferred};
use super::{PData, PVar, Product, WriteOptions};
use crate::io::cdf::CdfValues;
use crate::io::IoError;
use netcdf::AttributeValue as A;
use std::path::Path;

const CHUNK: usize = 16_384;

pub(crate) fn to_nc_attr(v: &CdfValues) -> A {
    fn one<T: Clone>(v: &[T], s: fn(T) -> A, m: fn(Vec<T>) -> A) -> A {
        if v.len() == 1 {
            s(v[0].clone())
        } else {
            m(v.to_vec())
        }
    }
    match v {
        CdfValues::Char(_) | CdfValues::Uchar(_) => A::Str(v.as_text().unwrap_or_default()),
        CdfValues::Real4(x) | CdfValues::Float(x) => one(x, A::Float, A::Floats),
        CdfValues::Real8(x) | CdfValues::Double(x) | CdfValues::Epoch(x) => {
            one(x, A::Double, A::Doubles)
        }
        CdfValues::Int8(x) | CdfValues::TimeTt2000(x) => one(x, A::Longlong, A::Longlongs),
        CdfValues::Int4(x) => one(x, A::Int, A::Ints),
        CdfValues::Int2(x) => one(x, A::Short, A::Shorts),
        CdfValues::Int1(x) | CdfValues::Byte(x) => one(x, A::Schar, A::Schars),
        CdfValues::Uint4(x) => one(x, A::Uint, A::Uints),
        CdfValues::Uint2(x) => one(x, A::Ushort, A::Ushorts),
        CdfValues::Uint1(x) => one(x, A::Uchar, A::Uchars),
        CdfValues::Epoch16(x) => A::Doubles(x.iter().flatten().copied().collect()),
    }
}

fn from_nc_attr(v: A) -> CdfValues {
    match v {
        A::Str(s) => CdfValues::text(&s),
        A::Strs(s) => CdfValues::text(&s.join("\n")),
        A::Float(x) => CdfValues::Real4(vec![x]),
        A::Floats(x) => CdfValues::Real4(x),
        A::Double(x) => CdfValues::Real8(vec![x]),
        A::Doubles(x) => CdfValues::Real8(x),
        A::Longlong(x) => CdfValues::Int8(vec![x]),
        A::Longlongs(x) => CdfValues::Int8(x),
        A::Int(x) => CdfValues::Int4(vec![x]),
        A::Ints(x) => CdfValues::Int4(x),
        A::Short(x) => CdfValues::Int2(vec![x]),
        A::Shorts(x) => CdfValues::Int2(x),
        A::Schar(x) => CdfValues::Int1(vec![x]),
        A::Schars(x) => CdfValues::Int1(x),
        A::Uint(x) => CdfValues::Uint4(vec![x]),
        A::Uints(x) => CdfValues::Uint4(x),
        A::Ushort(x) => CdfValues::Uint2(vec![x]),
        A::Ushorts(x) => CdfValues::Uint2(x),
        A::Uchar(x) => CdfValues::Uint1(vec![x]),
        A::Uchars(x) => CdfValues::Uint1(x),
        A::Ulonglong(x) => CdfValues::Int8(vec![x as i64]),
        A::Ulonglongs(x) => CdfValues::Int8(x.into_iter().map(|v| v as i64).collect()),
    }
}

pub(super) fn write_nc(path: &Path, p: &Product, opts: &WriteOptions) -> Result<(), IoError> {
    let e = |x: netcdf::Error| IoError::netcdf(path, x);
    crate::io::quiet_hdf5();
    let mut f = netcdf::create(path).map_err(e)?;
    // Chunked, deflated variables: defined here, their chunks stored after close.
    let mut deferred: Vec<Deferred> = Vec::new();
    for (k, entries) in &p.globals {
        let v = if entries.len() == 1 {
            to_nc_attr(&entries[0])
        } else {
            A::Strs(
                entries
                    .iter()
                    .map(|x| x.as_text().unwrap_or_default())
                    .collect(),
            )
        };
        f.add_attribute(k, v).map_err(e)?;
    }
    for (name, len) in &p.dims {
        f.add_dimension(name, *len).map_err(e)?;
    }
    for v in &p.vars {
        let dims: Vec<&str> = v.dims.iter().map(String::as_str).collect();
        let inner = p.inner_len(v);
        let n_rec = if v.record_varying {
            v.data.len() / inner.max(1)
        } else {
            1
        };
        let ext: Vec<std::ops::Range<usize>> = v
            .dims
            .iter()
            .map(|d| 0..p.dim_len(d).unwrap_or(0))
            .collect();
        if let PData::Str(s) = &v.data {
            let mut var = f.add_string_variable(&v.name, &dims).map_err(e)?;
            for (i, x) in s.iter().enumerate() {
                var.put_string(x, [i]).map_err(e)?;
            }
            for (k, a) in &v.attrs {
                var.put_attribute(k, to_nc_attr(a)).map_err(e)?;
            }
            continue;
        }
        macro_rules! put {
            ($t:ty, $vals:expr, $float:expr) => {{
                let mut var = f.add_variable::<$t>(&v.name, &dims).map_err(e)?;
                let mut defer = false;
                if n_rec > 0 && v.record_varying {
                    let mut chunk = vec![CHUNK.min(n_rec)];
                    chunk.extend(v.dims.iter().skip(1).map(|d| p.dim_len(d).unwrap_or(1)));
                    var.set_chunking(&chunk).map_err(e)?;
                    if opts.deflate > 0 {
                        var.set_compression(opts.deflate as i32, true).map_err(e)?;
                        defer = chunks::applies(&v.data);
                    }
                }
                // xarray masks float fill values through _FillValue; integer variables
                // keep their type (a _FillValue would make xarray turn them into floats).
                if $float {
                    if let Some(CdfValues::Real4(fv)) = v.attr("FILLVAL") {
                        if let Some(x) = fv.first() {
                            var.set_fill_value(*x as $t).map_err(e)?;
                        }
                    }
                }
                for (k, a) in &v.attrs {
                    var.put_attribute(k, to_nc_attr(a)).map_err(e)?;
                }
                if defer {
                    deferred.push(Deferred {
                        name: &v.name,
                        data: &v.data,
                        inner,
                        chunk_rows: CHUNK.min(n_rec),
                    });
                } else if !$vals.is_empty() {
                    var.put_values($vals, ext.as_slice()).map_err(e)?;
                }
            }};
        }
        match &v.data {
            PData::Tt2000(x) | PData::I64(x) => put!(i64, x.as_slice(), false),
            PData::F32(x) => put!(f32, x.as_slice(), true),
            PData::F64(x) => put!(f64, x.as_slice(), false),
            PData::U32(x) => put!(u32, x.as_slice(), false),
            PData::U8(x) => put!(u8, x.as_slice(), false),
            PData::Str(_) => {}
        }
    }
    f.close().map_err(e)?;
    chunks::store_all(path, &deferred, opts.deflate)
}

/// Read a NetCDF-4 product (or any NetCDF-4 file of such variables) into the model.
pub fn read_nc(path: &Path) -> Result<Product, IoError> {
    read_nc_vars(path, &|_| true)
}

/// [`read_nc`] of the variables `keep` names only (every global attribute and
/// dimension): what a figure or a summary needs, without inflating the rest.
pub fn read_nc_vars(path: &Path, keep: &dyn Fn(&str) -> bool) -> Result<Product, IoError> {
    use netcdf::types::{FloatType, IntType, NcVariableType as T};
    let e = |x: netcdf::Error| IoError::netcdf(path, x);
    crate::io::quiet_hdf5();
    let f = netcdf::open(path).map_err(e)?;
    let mut p = Product::default();
    for a in f.attributes() {
        let name = a.name().to_string();
        let v = match a.value().map_err(e)? {
            A::Strs(s) => s.iter().map(|x| CdfValues::text(x)).collect(),
            other => vec![from_nc_attr(other)],
        };
        p.globals.push((name, v));
    }
    for d in f.dimensions() {
        p.dims.push((d.name(), d.len()));
    }
    for var in f.variables() {
        let name = var.name();
        if !keep(&name) {
            continue;
        }
        let dims: Vec<String> = var.dimensions().iter().map(|d| d.name()).collect();
        let mut attrs = Vec::new();
        for a in var.attributes() {
            if a.name() == "_FillValue" {
                continue;
            }
            attrs.push((a.name().to_string(), from_nc_attr(a.value().map_err(e)?)));
        }
        let is_time = attrs
            .iter()
            .any(|(k, v)| k == "TIME_BASE" && v.as_text().as_deref() == Some("J2000"));
        let data = match var.vartype() {
            T::Int(IntType::I64) => {
                let x = var.get_values::<i64, _>(..).map_err(e)?;
                if is_time {
                    PData::Tt2000(x)
                } else {
                    PData::I64(x)
                }
            }
            T::Float(FloatType::F32) => PData::F32(var.get_values::<f32, _>(..).map_err(e)?),
            T::Float(FloatType::F64) => PData::F64(var.get_values::<f64, _>(..).map_err(e)?),
            T::Int(IntType::U32) => PData::U32(var.get_values::<u32, _>(..).map_err(e)?),
            T::Int(IntType::U8) => PData::U8(var.get_values::<u8, _>(..).map_err(e)?),
            T::String => {
                let n = var.len();
                let mut s = Vec::with_capacity(n);
                for i in 0..n {
                    s.push(var.get_string([i]).map_err(e)?);
                }
                PData::Str(s)
            }
            other => {
                return Err(IoError::Schema(format!(
                    "{}: variable {name} has type {}, which no product uses",
                    path.display(),
                    crate::io::nc::type_name(&other)
                )))
            }
        };
        let record_varying = !matches!(data, PData::Str(_));
        let str_width = match &data {
            PData::Str(s) => s.iter().map(|x| x.len()).max().unwrap_or(1),
            _ => 0,
        };
        p.vars.push(PVar {
            name,
            dims,
            data,
            attrs,
            record_varying,
            str_width,
        });
    }
    Ok(p)
}
