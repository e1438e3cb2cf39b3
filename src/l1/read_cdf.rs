//! The L1 daily file as CDF (contract §2a): the same checks as the NetCDF-4
//! reader, with the same rule for the same fault. Records take the place of
//! the first NetCDF dimension and `DEPEND_0` names it; the CDF encoding's
//! types and attribute names come from `schemas/l1.json` (key `cdf`).

use super::decoded::{is_field, Cols, Ctx, Header, Part, Values};
use super::error::{L1Errors, L1Rule};
use crate::io::cdf::{CdfError, CdfFile, CdfValues, DataType};
use crate::schema::{self, CdfEncoding, DType, FileSchema, VarSpec};
use std::path::Path;

fn encoding(schema: &FileSchema) -> &CdfEncoding {
    schema
        .cdf
        .as_ref()
        .expect("schemas/l1.json defines its CDF encoding (key cdf)")
}

/// The CDF types a schema type may be stored as; the first is the one written.
pub(super) fn cdf_types(schema: &FileSchema, t: DType) -> Vec<DataType> {
    encoding(schema)
        .types
        .get(t.as_str())
        .map(|v| v.iter().filter_map(|n| DataType::from_name(n)).collect())
        .unwrap_or_default()
}

/// The container's faults in the rules the NetCDF-4 reader uses for them.
fn container_error(cx: &mut Ctx, e: CdfError) {
    match e {
        CdfError::OutOfBounds { .. } => cx.err(
            "(file)",
            L1Rule::Truncated,
            format!("the file ends inside a CDF record: {e}"),
        ),
        CdfError::Io(x) if x.kind() == std::io::ErrorKind::UnexpectedEof => cx.err(
            "(file)",
            L1Rule::Truncated,
            format!("the file ends early: {x}"),
        ),
        CdfError::NotCdf(..) => cx.err(
            "(file)",
            L1Rule::NotHdf5,
            format!("not a CDF nor a NetCDF-4 file: {e}"),
        ),
        e => cx.err("(file)", L1Rule::Unreadable, format!("CDF: {e}")),
    }
}

fn open(cx: &mut Ctx, path: &Path) -> Result<CdfFile, L1Errors> {
    let f = match CdfFile::open(path) {
        Ok(f) => f,
        Err(e) => {
            container_error(cx, e);
            return Err(L1Errors(std::mem::take(&mut cx.errors)));
        }
    };
    let i = f.info();
    // The MD5 checksum, where the CDR announces one, follows the GDR's eof.
    let want = i.eof + if i.md5 { 16 } else { 0 };
    if !i.file_compressed && want > f.file_len() {
        cx.err(
            "(file)",
            L1Rule::Truncated,
            format!(
                "{} bytes on disk, the CDF header says {want}{}",
                f.file_len(),
                if i.md5 { " with its checksum" } else { "" }
            ),
        );
        return Err(L1Errors(std::mem::take(&mut cx.errors)));
    }
    Ok(f)
}

/// A global attribute's one entry.
fn global<'a>(cx: &mut Ctx, f: &'a CdfFile, key: &str) -> Option<&'a CdfValues> {
    let Some(a) = f.global_attr(key) else {
        cx.err(key, L1Rule::MissingAttribute, "global attribute is missing");
        return None;
    };
    match a.entries.as_slice() {
        [(_, v)] => Some(v),
        e => {
            cx.err(
                key,
                L1Rule::AttributeType,
                format!("{} entries, expected one", e.len()),
            );
            None
        }
    }
}

fn text(cx: &mut Ctx, f: &CdfFile, key: &str) -> Option<String> {
    let v = global(cx, f, key)?;
    match v.as_text() {
        Some(s) => Some(s),
        None => {
            cx.err(
                key,
                L1Rule::AttributeType,
                format!(
                    "expected a string (CDF_CHAR), found {} {}",
                    v.data_type(),
                    v.format_all(4)
                ),
            );
            None
        }
    }
}

fn azimuth(cx: &mut Ctx, f: &CdfFile) -> f64 {
    let key = "sensor1_azimuth_deg";
    let Some(v) = global(cx, f, key) else {
        return 0.0;
    };
    match v {
        CdfValues::Real8(x) | CdfValues::Double(x) if x.len() == 1 => {
            if x[0].is_finite() {
                x[0]
            } else {
                cx.err(key, L1Rule::NotANumber, format!("{} is not finite", x[0]));
                0.0
            }
        }
        other => {
            cx.err(
                key,
                L1Rule::AttributeType,
                format!(
                    "expected one double (CDF_REAL8), found {} {}",
                    other.data_type(),
                    other.format_all(4)
                ),
            );
            0.0
        }
    }
}

/// A CDF day: its global attributes and the variables of `part`.
pub(super) fn decode(cx: &mut Ctx, path: &Path, part: Part) -> Result<(Header, Cols), L1Errors> {
    let schema = schema::l1();
    let f = open(cx, path)?;
    let h = Header {
        sc: text(cx, &f, "spacecraft"),
        inst: text(cx, &f, "instrument"),
        level: text(cx, &f, "data_level"),
        ver: text(cx, &f, "data_version"),
        alpha: azimuth(cx, &f),
        source: text(cx, &f, "source"),
    };
    let mut cols = Cols::default();
    for spec in &schema.variables {
        if part == Part::Aux && is_field(spec) {
            continue;
        }
        if let Some(v) = read_var(cx, &f, schema, spec) {
            cols.insert(spec.name.clone(), v);
        }
    }
    Ok((h, cols))
}

/// A few variables of a CDF day (see `read::read_some`).
pub(super) fn read_some(path: &Path, names: &[&str]) -> Result<Vec<Values>, L1Errors> {
    let mut cx = Ctx::new(path);
    let f = open(&mut cx, path)?;
    cx.read_named(names, |cx, schema, spec| read_var(cx, &f, schema, spec))
}

fn read_var(cx: &mut Ctx, f: &CdfFile, schema: &FileSchema, spec: &VarSpec) -> Option<Values> {
    let enc = encoding(schema);
    let name = spec.name.as_str();
    let Ok(v) = f.variable(name) else {
        cx.err(name, L1Rule::MissingVariable, "variable is missing");
        return None;
    };
    let types = cdf_types(schema, spec.dtype);
    if !types.contains(&v.data_type) {
        let want: Vec<&str> = types.iter().map(|t| t.name()).collect();
        cx.err(
            name,
            L1Rule::VariableType,
            format!("type {}, expected {}", v.data_type, want.join(" or ")),
        );
        return None;
    }
    // Records along the time variable of the first dimension, the rest as CDF dims.
    let tdim = spec.dims.first().map(String::as_str).unwrap_or("");
    let tvar = schema.time_var(tdim).map_or("", |t| t.name.as_str());
    if !v.record_vary {
        cx.err(
            name,
            L1Rule::VariableDims,
            format!("not record-varying: its records must follow {tvar}"),
        );
        return None;
    }
    let want: Vec<usize> = spec.dims[1..]
        .iter()
        .map(|d| schema.dim(d).and_then(|s| s.length).unwrap_or(0))
        .collect();
    if v.dims.len() != want.len() {
        cx.err(
            name,
            L1Rule::VariableDims,
            format!(
                "record dimensions {:?}, expected {want:?} (records along {tvar})",
                v.dims
            ),
        );
        return None;
    }
    for (k, (&got, &w)) in v.dims.iter().zip(&want).enumerate() {
        if got != w {
            // A dimension of the wrong length, as NetCDF-4 reports it (once).
            let dim = &spec.dims[k + 1];
            if !cx.errors.iter().any(|e| &e.variable == dim) {
                cx.err(
                    dim,
                    L1Rule::VariableDims,
                    format!("length {got} (in {name}), expected {w}"),
                );
            }
            return None;
        }
    }
    let dep = v.attr(&enc.time_attribute).map(|a| a.as_text());
    let own = name == tvar;
    match dep {
        None if own => {}
        Some(Some(t)) if t.trim() == tvar => {}
        Some(Some(t)) if own && t.trim() == name => {}
        None => {
            cx.err(
                name,
                L1Rule::VariableDims,
                format!("no {} attribute; it must name {tvar}", enc.time_attribute),
            );
            return None;
        }
        Some(t) => {
            cx.err(
                name,
                L1Rule::VariableDims,
                format!(
                    "{} is {}, expected '{tvar}'",
                    enc.time_attribute,
                    t.map_or("not a string".into(), |t| format!("'{t}'"))
                ),
            );
            return None;
        }
    }
    if let Some(u) = &spec.units {
        let key = &enc.units_attribute;
        match v.attr(key) {
            None => {
                cx.err(
                    name,
                    L1Rule::Units,
                    format!("no '{key}' attribute, expected '{u}'"),
                );
                return None;
            }
            Some(a) => match a.as_text() {
                Some(s) if s.trim() == u => {}
                _ => {
                    cx.err(
                        name,
                        L1Rule::Units,
                        format!("{key} {}, expected '{u}'", a.format_all(4)),
                    );
                    return None;
                }
            },
        }
    }
    let r = match spec.dtype {
        DType::Int64 => f.read::<i64>(name).map(Values::I64),
        DType::Float32 => f.read::<f32>(name).map(Values::F32),
        DType::Float64 => f.read::<f64>(name).map(Values::F64),
        DType::Uint8 => f.read::<u8>(name).map(Values::U8),
        DType::Uint32 | DType::Char => {
            cx.err(name, L1Rule::VariableType, "type not used by L1");
            return None;
        }
    };
    match r {
        Ok(v) => Some(v),
        Err(CdfError::OutOfBounds { .. }) => {
            cx.err(
                "(file)",
                L1Rule::Truncated,
                format!("the data of {name} lie beyond the end of the file"),
            );
            None
        }
        Err(e) => {
            cx.unreadable(name, e);
            None
        }
    }
}
