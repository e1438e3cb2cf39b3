//! NetCDF-4 files driven by a [`FileSchema`]: one writer for every schema-described
//! file (L1 from the simulator, truth, products), and typed column reads.

use super::atomic::AtomicPath;
use super::IoError;
use crate::schema::{DType, FileSchema, VarSpec};
use std::path::Path;

/// A borrowed column of values, flattened row-major for 2-D variables.
#[derive(Clone, Copy, Debug)]
pub enum Column<'a> {
    I64(&'a [i64]),
    F32(&'a [f32]),
    F64(&'a [f64]),
    U8(&'a [u8]),
    U32(&'a [u32]),
}

impl Column<'_> {
    pub fn len(&self) -> usize {
        match self {
            Column::I64(v) => v.len(),
            Column::F32(v) => v.len(),
            Column::F64(v) => v.len(),
            Column::U8(v) => v.len(),
            Column::U32(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn dtype(&self) -> DType {
        match self {
            Column::I64(_) => DType::Int64,
            Column::F32(_) => DType::Float32,
            Column::F64(_) => DType::Float64,
            Column::U8(_) => DType::Uint8,
            Column::U32(_) => DType::Uint32,
        }
    }
}

/// A global attribute value.
#[derive(Clone, Debug, PartialEq)]
pub enum Attr {
    Str(String),
    F64(f64),
    I64(i64),
}

/// Chunk length along the record dimension: large enough for fast sequential I/O.
const RECORD_CHUNK: usize = 16_384;

/// Write a schema-described NetCDF-4 file through a temporary file and a rename.
/// `column(name)` supplies each schema variable; a variable without data is an error,
/// so a schema change cannot be silently dropped by a producer.
pub fn write_file<'a>(
    path: &Path,
    schema: &FileSchema,
    globals: &[(&str, Attr)],
    column: &dyn Fn(&str) -> Option<Column<'a>>,
    deflate: Option<i32>,
) -> Result<(), IoError> {
    let tmp = AtomicPath::new(path)?;
    super::quiet_hdf5();
    let nc_err = |e: netcdf::Error| IoError::netcdf(path, e);
    {
        let mut f = netcdf::create(tmp.path()).map_err(nc_err)?;
        for (k, v) in globals {
            match v {
                Attr::Str(s) => f.add_attribute(k, s.as_str()),
                Attr::F64(x) => f.add_attribute(k, *x),
                Attr::I64(x) => f.add_attribute(k, *x),
            }
            .map_err(nc_err)?;
        }
        // Dimension lengths come from the data of the first variable that uses them.
        for d in &schema.dimensions {
            if d.unlimited {
                f.add_unlimited_dimension(&d.name).map_err(nc_err)?;
                continue;
            }
            let len = match d.length {
                Some(n) => n,
                None => dim_len_from_data(schema, &d.name, column).ok_or_else(|| {
                    IoError::Schema(format!(
                        "{}: no data for any variable of dimension {}",
                        path.display(),
                        d.name
                    ))
                })?,
            };
            f.add_dimension(&d.name, len).map_err(nc_err)?;
        }
        for spec in &schema.variables {
            let data = column(&spec.name).ok_or_else(|| {
                IoError::Schema(format!(
                    "{}: the producer gives no data for schema variable {}",
                    path.display(),
                    spec.name
                ))
            })?;
            if data.dtype() != spec.dtype {
                return Err(IoError::Schema(format!(
                    "{}: variable {} is {} in the schema but the producer gives {}",
                    path.display(),
                    spec.name,
                    spec.dtype.as_str(),
                    data.dtype().as_str()
                )));
            }
            write_var(&mut f, schema, spec, data, deflate).map_err(nc_err)?;
        }
        f.close().map_err(nc_err)?;
    }
    tmp.commit()
}

fn dim_len_from_data<'a>(
    schema: &FileSchema,
    dim: &str,
    column: &dyn Fn(&str) -> Option<Column<'a>>,
) -> Option<usize> {
    schema
        .variables
        .iter()
        .find(|v| v.dims.first().map(String::as_str) == Some(dim))
        .and_then(|v| {
            let inner = inner_len(schema, v);
            column(&v.name).map(|c| c.len() / inner.max(1))
        })
}

fn inner_len(schema: &FileSchema, v: &VarSpec) -> usize {
    v.dims
        .iter()
        .skip(1)
        .map(|d| schema.dim(d).and_then(|d| d.length).unwrap_or(1))
        .product()
}

fn write_var(
    f: &mut netcdf::FileMut,
    schema: &FileSchema,
    spec: &VarSpec,
    data: Column<'_>,
    deflate: Option<i32>,
) -> Result<(), netcdf::Error> {
    let dims: Vec<&str> = spec.dims.iter().map(String::as_str).collect();
    let inner = inner_len(schema, spec);
    let n_rec = data.len() / inner.max(1);
    macro_rules! put {
        ($t:ty, $vals:expr) => {{
            let mut var = f.add_variable::<$t>(&spec.name, &dims)?;
            let mut chunk = vec![RECORD_CHUNK.min(n_rec.max(1))];
            chunk.extend(
                spec.dims
                    .iter()
                    .skip(1)
                    .map(|d| schema.dim(d).and_then(|d| d.length).unwrap_or(1)),
            );
            var.set_chunking(&chunk)?;
            if let Some(level) = deflate {
                var.set_compression(level, true)?;
            }
            if let Some(fv) = spec.fill_value {
                let fv = fv as $t;
                for a in &spec.fill_attributes {
                    if a == "_FillValue" {
                        var.set_fill_value(fv)?;
                    } else {
                        var.put_attribute(a, fv)?;
                    }
                }
            }
            if let Some(u) = &spec.units {
                var.put_attribute("units", u.as_str())?;
            }
            for (k, v) in &spec.attributes {
                if let Some(s) = v.as_str() {
                    var.put_attribute(k, s)?;
                } else if let Some(x) = v.as_f64() {
                    var.put_attribute(k, x)?;
                }
            }
            if !spec.description.is_empty() {
                var.put_attribute("long_name", spec.description.as_str())?;
            }
            let mut ext: Vec<std::ops::Range<usize>> = vec![0..n_rec];
            ext.extend(
                spec.dims
                    .iter()
                    .skip(1)
                    .map(|d| 0..schema.dim(d).and_then(|d| d.length).unwrap_or(1)),
            );
            if n_rec > 0 {
                var.put_values($vals, ext.as_slice())?;
            }
        }};
    }
    match data {
        Column::I64(v) => put!(i64, v),
        Column::F32(v) => put!(f32, v),
        Column::F64(v) => put!(f64, v),
        Column::U8(v) => put!(u8, v),
        Column::U32(v) => put!(u32, v),
    }
    Ok(())
}

/// The NetCDF type of a variable as a schema [`DType`] (None for types no schema uses).
pub fn dtype_of(t: &netcdf::types::NcVariableType) -> Option<DType> {
    use netcdf::types::{FloatType, IntType, NcVariableType as T};
    Some(match t {
        T::Int(IntType::I64) => DType::Int64,
        T::Int(IntType::U8) => DType::Uint8,
        T::Int(IntType::U32) => DType::Uint32,
        T::Float(FloatType::F32) => DType::Float32,
        T::Float(FloatType::F64) => DType::Float64,
        T::Char => DType::Char,
        _ => return None,
    })
}

/// Human name of any NetCDF type, for error messages.
pub fn type_name(t: &netcdf::types::NcVariableType) -> String {
    use netcdf::types::{FloatType, IntType, NcVariableType as T};
    match t {
        T::Int(i) => match i {
            IntType::U8 => "uint8",
            IntType::U16 => "uint16",
            IntType::U32 => "uint32",
            IntType::U64 => "uint64",
            IntType::I8 => "int8",
            IntType::I16 => "int16",
            IntType::I32 => "int32",
            IntType::I64 => "int64",
        }
        .to_string(),
        T::Float(FloatType::F32) => "float32".into(),
        T::Float(FloatType::F64) => "float64".into(),
        T::Char => "char".into(),
        T::String => "string".into(),
        other => format!("{other:?}"),
    }
}

/// An owned column read back from a schema-described file.
#[derive(Clone, Debug, PartialEq)]
pub enum Owned {
    I64(Vec<i64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
    U32(Vec<u32>),
}

/// A schema-described file read back: global attributes and every schema variable.
#[derive(Clone, Debug, Default)]
pub struct SchemaFile {
    pub globals: std::collections::BTreeMap<String, Attr>,
    pub columns: std::collections::BTreeMap<String, Owned>,
}

/// `pub fn $name(&self, k) -> Option<&[$t]>`: column `k` if it holds `Owned::$v`.
macro_rules! column_as {
    ($($name:ident: $v:ident($t:ty)),*) => {
        $(pub fn $name(&self, k: &str) -> Option<&[$t]> {
            match self.columns.get(k) {
                Some(Owned::$v(v)) => Some(v),
                _ => None,
            }
        })*
    };
}

impl SchemaFile {
    column_as!(i64: I64(i64), f32: F32(f32), f64: F64(f64), u8: U8(u8), u32: U32(u32));
    pub fn text(&self, k: &str) -> Option<&str> {
        match self.globals.get(k) {
            Some(Attr::Str(s)) => Some(s),
            _ => None,
        }
    }
}

/// Read every variable of `schema` (types checked) and the global attributes.
pub fn read_file(path: &Path, schema: &FileSchema) -> Result<SchemaFile, IoError> {
    use netcdf::AttributeValue as A;
    super::quiet_hdf5();
    let e = |x: netcdf::Error| IoError::netcdf(path, x);
    let f = netcdf::open(path).map_err(e)?;
    let mut out = SchemaFile::default();
    for a in f.attributes() {
        let v = match a.value().map_err(e)? {
            A::Str(s) => Attr::Str(s),
            A::Double(x) => Attr::F64(x),
            A::Longlong(x) => Attr::I64(x),
            A::Int(x) => Attr::I64(x as i64),
            _ => continue,
        };
        out.globals.insert(a.name().to_string(), v);
    }
    for spec in &schema.variables {
        if spec.optional && f.variable(&spec.name).is_none() {
            continue;
        }
        let var = f.variable(&spec.name).ok_or_else(|| {
            IoError::Schema(format!(
                "{}: no variable {} (schema {})",
                path.display(),
                spec.name,
                schema.schema
            ))
        })?;
        let t = var.vartype();
        if dtype_of(&t) != Some(spec.dtype) {
            return Err(IoError::Schema(format!(
                "{}: variable {} is {}, the schema says {}",
                path.display(),
                spec.name,
                type_name(&t),
                spec.dtype.as_str()
            )));
        }
        let col = match spec.dtype {
            DType::Int64 => Owned::I64(var.get_values(..).map_err(e)?),
            DType::Float32 => Owned::F32(var.get_values(..).map_err(e)?),
            DType::Float64 => Owned::F64(var.get_values(..).map_err(e)?),
            DType::Uint8 => Owned::U8(var.get_values(..).map_err(e)?),
            DType::Uint32 => Owned::U32(var.get_values(..).map_err(e)?),
            DType::Char => continue,
        };
        out.columns.insert(spec.name.clone(), col);
    }
    Ok(out)
}
