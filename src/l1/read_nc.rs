//! The NetCDF-4 container of a day (contract §2): the HDF5 check before libnetcdf
//! opens it, the global attributes, and each variable against the schema.

use super::decoded::{is_field, Cols, Ctx, Header, Part, Values};
use super::error::{L1Error, L1Errors, L1Rule};
use crate::io::nc::{dtype_of, type_name};
use crate::schema::{self, DType, FileSchema, VarSpec};
use netcdf::AttributeValue;
use std::io::Read;
use std::path::Path;

const HDF5_SIGNATURE: [u8; 8] = [0x89, b'H', b'D', b'F', b'\r', b'\n', 0x1a, b'\n'];

/// Check that `path` is a complete HDF5 container before libnetcdf sees it, so that a
/// truncated or foreign file gives a precise error instead of a library message.
pub fn check_hdf5_container(path: &Path) -> Result<(), L1Error> {
    let e = |rule, detail: String| L1Error {
        file: path.to_path_buf(),
        variable: "(file)".into(),
        rule,
        detail,
    };
    let mut f = std::fs::File::open(path).map_err(|x| e(L1Rule::Unreadable, x.to_string()))?;
    let len = f
        .metadata()
        .map_err(|x| e(L1Rule::Unreadable, x.to_string()))?
        .len();
    if len == 0 {
        return Err(e(L1Rule::Truncated, "the file is empty (0 bytes)".into()));
    }
    // The superblock sits at 0, 512, 1024, 2048, … bytes.
    let mut head = vec![0u8; (len.min(1 << 16)) as usize];
    f.read_exact(&mut head)
        .map_err(|x| e(L1Rule::Unreadable, x.to_string()))?;
    let mut base = None;
    let mut off = 0usize;
    while off + 8 <= head.len() {
        if head[off..off + 8] == HDF5_SIGNATURE {
            base = Some(off);
            break;
        }
        off = if off == 0 { 512 } else { off * 2 };
    }
    let Some(sb) = base else {
        return Err(e(
            L1Rule::NotHdf5,
            "no HDF5 signature and no CDF magic number: neither NetCDF-4 nor CDF (a NetCDF-3 or other file?)".into(),
        ));
    };
    let b = &head[sb..];
    let short = || {
        e(
            L1Rule::Truncated,
            "the file ends inside the HDF5 superblock".into(),
        )
    };
    let version = *b.get(8).ok_or_else(short)?;
    // Offsets of (size of offsets) and the end-of-file address per superblock version.
    let (size_off_at, eof_at) = match version {
        0 => (13, 24 + 2 * 8),
        1 => (13, 28 + 2 * 8),
        2 | 3 => (9, 12 + 2 * 8),
        v => {
            return Err(e(
                L1Rule::NotHdf5,
                format!("unknown HDF5 superblock version {v}"),
            ))
        }
    };
    let so = *b.get(size_off_at).ok_or_else(short)? as usize;
    if so != 8 {
        // Other offset sizes are legal HDF5 but never written by libnetcdf; skip the check.
        return Ok(());
    }
    let eof_at = match version {
        0 => 24 + 2 * so,
        1 => 28 + 2 * so,
        _ => 12 + 2 * so,
    }
    .max(eof_at - 16 + 2 * so);
    let bytes: [u8; 8] = b
        .get(eof_at..eof_at + 8)
        .ok_or_else(short)?
        .try_into()
        .map_err(|_| short())?;
    let eof = u64::from_le_bytes(bytes);
    if eof != u64::MAX && (sb as u64).saturating_add(eof) > len {
        return Err(e(
            L1Rule::Truncated,
            format!(
                "{len} bytes on disk, the HDF5 superblock says {}",
                sb as u64 + eof
            ),
        ));
    }
    Ok(())
}

/// A NetCDF-4 day: its global attributes and the variables of `part`.
pub(super) fn decode_nc(cx: &mut Ctx, path: &Path, part: Part) -> Result<(Header, Cols), L1Errors> {
    let schema = schema::l1();
    check_hdf5_container(path).map_err(|e| L1Errors(vec![e]))?;
    crate::io::quiet_hdf5();
    let file = match netcdf::open(path) {
        Ok(f) => f,
        Err(e) => {
            cx.err("(file)", L1Rule::Unreadable, e.to_string());
            return Err(L1Errors(std::mem::take(&mut cx.errors)));
        }
    };
    // The values themselves are read on all cores where the layout allows.
    let fast = crate::io::h5chunks::ChunkedFile::open(path);

    // Global attributes.
    let text = |cx: &mut Ctx, key: &str| -> Option<String> {
        match file.attribute(key).map(|a| a.value()) {
            None => {
                cx.err(key, L1Rule::MissingAttribute, "global attribute is missing");
                None
            }
            Some(Ok(AttributeValue::Str(s))) => Some(s),
            Some(Ok(other)) => {
                cx.err(
                    key,
                    L1Rule::AttributeType,
                    format!("expected a string, found {other:?}"),
                );
                None
            }
            Some(Err(e)) => {
                cx.err(key, L1Rule::AttributeType, e.to_string());
                None
            }
        }
    };
    let sc = text(cx, "spacecraft");
    let inst = text(cx, "instrument");
    let level = text(cx, "data_level");
    let ver = text(cx, "data_version");
    let source = text(cx, "source");
    let alpha = match file.attribute("sensor1_azimuth_deg").map(|a| a.value()) {
        None => {
            cx.err(
                "sensor1_azimuth_deg",
                L1Rule::MissingAttribute,
                "global attribute is missing",
            );
            0.0
        }
        Some(Ok(AttributeValue::Double(x))) if x.is_finite() => x,
        Some(Ok(AttributeValue::Double(x))) => {
            cx.err(
                "sensor1_azimuth_deg",
                L1Rule::NotANumber,
                format!("{x} is not finite"),
            );
            0.0
        }
        Some(Ok(other)) => {
            cx.err(
                "sensor1_azimuth_deg",
                L1Rule::AttributeType,
                format!("expected a double, found {other:?}"),
            );
            0.0
        }
        Some(Err(e)) => {
            cx.err("sensor1_azimuth_deg", L1Rule::AttributeType, e.to_string());
            0.0
        }
    };

    // Fixed-length dimensions.
    for d in &schema.dimensions {
        match file.dimension(&d.name) {
            None => cx.err(&d.name, L1Rule::MissingDimension, "dimension is missing"),
            Some(dim) => {
                if let Some(n) = d.length {
                    if dim.len() != n {
                        cx.err(
                            &d.name,
                            L1Rule::VariableDims,
                            format!("length {}, expected {n}", dim.len()),
                        );
                    }
                }
            }
        }
    }

    // Variables: presence, type, dims, units; then the values.
    let mut cols = Cols::default();
    for spec in &schema.variables {
        if part == Part::Aux && is_field(spec) {
            continue;
        }
        if let Some(v) = read_var(cx, &file, fast.as_ref(), schema, spec) {
            cols.insert(spec.name.clone(), v);
        }
    }
    Ok((
        Header {
            sc,
            inst,
            level,
            ver,
            source,
            alpha,
        },
        cols,
    ))
}

pub(super) fn read_var(
    cx: &mut Ctx,
    file: &netcdf::File,
    fast: Option<&crate::io::h5chunks::ChunkedFile>,
    schema: &FileSchema,
    spec: &VarSpec,
) -> Option<Values> {
    let name = spec.name.as_str();
    let Some(var) = file.variable(name) else {
        cx.err(name, L1Rule::MissingVariable, "variable is missing");
        return None;
    };
    let t = var.vartype();
    if dtype_of(&t) != Some(spec.dtype) {
        cx.err(
            name,
            L1Rule::VariableType,
            format!("type {}, expected {}", type_name(&t), spec.dtype.as_str()),
        );
        return None;
    }
    let dims: Vec<String> = var.dimensions().iter().map(|d| d.name()).collect();
    if dims != spec.dims {
        cx.err(
            name,
            L1Rule::VariableDims,
            format!(
                "dims ({}), expected ({})",
                dims.join(", "),
                spec.dims.join(", ")
            ),
        );
        return None;
    }
    for d in var.dimensions().iter().skip(1) {
        let want = schema.dim(&d.name()).and_then(|s| s.length);
        if want.is_some_and(|w| w != d.len()) {
            // Already reported as a dimension error.
            return None;
        }
    }
    if let Some(u) = &spec.units {
        match var.attribute("units").map(|a| a.value()) {
            None => {
                cx.err(
                    name,
                    L1Rule::Units,
                    format!("no 'units' attribute, expected '{u}'"),
                );
                return None;
            }
            Some(Ok(AttributeValue::Str(s))) if s.trim() == u => {}
            Some(Ok(other)) => {
                cx.err(
                    name,
                    L1Rule::Units,
                    format!("units {other:?}, expected '{u}'"),
                );
                return None;
            }
            Some(Err(e)) => {
                cx.err(name, L1Rule::Units, e.to_string());
                return None;
            }
        }
    }
    let len = var.len();
    macro_rules! get {
        ($t:ty, $v:ident) => {
            match fast.and_then(|f| f.read::<$t>(name, len)) {
                Some(x) => Ok(Values::$v(x)),
                None => var.get_values::<$t, _>(..).map(Values::$v),
            }
        };
    }
    let r = match spec.dtype {
        DType::Int64 => get!(i64, I64),
        DType::Float32 => get!(f32, F32),
        DType::Float64 => get!(f64, F64),
        DType::Uint8 => get!(u8, U8),
        DType::Uint32 | DType::Char => {
            cx.err(name, L1Rule::VariableType, "type not used by L1");
            return None;
        }
    };
    match r {
        Ok(v) => Some(v),
        Err(e) => {
            cx.unreadable(name, e);
            None
        }
    }
}
