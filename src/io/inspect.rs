//! `fgmcal inspect`: what a CDF, NetCDF-4 or HDF5 file really holds.

use super::IoError;
use std::fmt::Write as _;
use std::io::Read;
use std::path::Path;

/// File kinds told apart by their first bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Cdf,
    Hdf5,
    NetCdf3,
    Unknown,
}

pub fn kind(path: &Path) -> Result<Kind, IoError> {
    let mut f = std::fs::File::open(path).map_err(|e| IoError::io(path, e))?;
    let mut b = [0u8; 8];
    let n = f.read(&mut b).map_err(|e| IoError::io(path, e))?;
    let b = &b[..n];
    // The codec's own magic test (CDF 3, 2.6 and 2.5 and earlier), so that no file the
    // reader opens is refused here.
    let cdf = b.len() >= 4 && super::cdf::is_cdf_magic([b[0], b[1], b[2], b[3]]);
    Ok(if cdf {
        Kind::Cdf
    } else if b.starts_with(&[0x89, b'H', b'D', b'F']) {
        Kind::Hdf5
    } else if b.starts_with(b"CDF") {
        Kind::NetCdf3
    } else {
        Kind::Unknown
    })
}

/// A text dump: variables, types, dims, attributes and the first `n` records.
pub fn inspect(path: &Path, n: usize) -> Result<String, IoError> {
    if path.extension().is_some_and(|e| e == "csv") {
        return dump_table(path, n);
    }
    match kind(path)? {
        Kind::Cdf => super::cdf::inspect(path, n)
            .map_err(|e| IoError::Schema(format!("{}: {e}", path.display()))),
        Kind::Hdf5 | Kind::NetCdf3 => dump_netcdf(path, n),
        Kind::Unknown => Err(IoError::Schema(format!(
            "{}: neither CDF nor NetCDF/HDF5 (unknown first bytes)",
            path.display()
        ))),
    }
}

fn dump_netcdf(path: &Path, n: usize) -> Result<String, IoError> {
    use netcdf::types::{FloatType, IntType, NcVariableType as T};
    super::quiet_hdf5();
    let e = |x: netcdf::Error| IoError::netcdf(path, x);
    let f = netcdf::open(path).map_err(e)?;
    let mut s = String::new();
    let _ = writeln!(s, "NetCDF-4/HDF5 {}", path.display());
    let _ = writeln!(s, "dimensions:");
    for d in f.dimensions() {
        let _ = writeln!(
            s,
            "  {} = {}{}",
            d.name(),
            d.len(),
            if d.is_unlimited() { " (unlimited)" } else { "" }
        );
    }
    let _ = writeln!(s, "global attributes:");
    for a in f.attributes() {
        let _ = writeln!(
            s,
            "  {} = {}",
            a.name(),
            short(&format!("{:?}", a.value().map_err(e)?))
        );
    }
    let _ = writeln!(s, "variables:");
    for v in f.variables() {
        let dims: Vec<String> = v
            .dimensions()
            .iter()
            .map(|d| format!("{}={}", d.name(), d.len()))
            .collect();
        let _ = writeln!(
            s,
            "  {} {} ({})",
            super::nc::type_name(&v.vartype()),
            v.name(),
            dims.join(", ")
        );
        for a in v.attributes() {
            let _ = writeln!(
                s,
                "    {} = {}",
                a.name(),
                short(&format!("{:?}", a.value().map_err(e)?))
            );
        }
        let inner: usize = v.dimensions().iter().skip(1).map(|d| d.len()).product();
        let rec = v.dimensions().first().map_or(1, |d| d.len()).min(n);
        if rec == 0 {
            continue;
        }
        let ext: Vec<std::ops::Range<usize>> = std::iter::once(0..rec)
            .chain(v.dimensions().iter().skip(1).map(|d| 0..d.len()))
            .collect();
        let ext = if v.dimensions().is_empty() {
            vec![]
        } else {
            ext
        };
        // The first records of a numeric variable, as Rust prints them.
        macro_rules! first {
            ($t:ty) => {
                format!("{:?}", v.get_values::<$t, _>(ext.as_slice()).map_err(e)?)
            };
        }
        let vals = match v.vartype() {
            T::Int(IntType::I64) => first!(i64),
            T::Int(IntType::U32) => first!(u32),
            T::Int(IntType::U8) => first!(u8),
            T::Int(IntType::I32) => first!(i32),
            T::Float(FloatType::F32) => first!(f32),
            T::Float(FloatType::F64) => first!(f64),
            T::String => {
                let mut out = Vec::new();
                for i in 0..rec {
                    out.push(v.get_string([i]).map_err(e)?);
                }
                format!("{out:?}")
            }
            _ => "(values of this type not shown)".into(),
        };
        let _ = writeln!(
            s,
            "    first {rec} record(s) × {}: {}",
            inner.max(1),
            short(&vals)
        );
    }
    Ok(s)
}

/// A calibration table or prior: parsed and checked (bounds, order, data hash).
fn dump_table(path: &Path, n: usize) -> Result<String, IoError> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
    let t = super::calcsv::parse(path, &text).map_err(|e| IoError::Schema(e.to_string()))?;
    let mut s = String::new();
    let _ = writeln!(s, "calibration table {}", path.display());
    for (k, v) in &t.header {
        let _ = writeln!(s, "  {k}: {}", short(v));
    }
    let hash = match t.header_value(super::calcsv::DATA_HASH_KEY) {
        Some(_) => "data_sha256 matches the rows",
        None => "no data_sha256 line (rows not checked against a hash)",
    };
    let _ = writeln!(s, "  {} rows; {hash}", t.rows.len());
    for r in t.rows.iter().take(n) {
        let _ = writeln!(
            s,
            "  {} {} O = {:?}",
            r.valid_from,
            r.range.as_str(),
            r.params.o
        );
    }
    Ok(s)
}

fn short(s: &str) -> String {
    if s.len() > 300 {
        let mut end = 300;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        format!("{}…", &s[..end])
    } else {
        s.to_string()
    }
}
