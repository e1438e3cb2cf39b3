//! Datasets: one format-neutral, in-memory model of a file (variables and
//! attributes, [`Product`]), written by the NetCDF-4, HDF5 and CDF writers alike.
//! What goes into an L2 product is `crate::products`; how it is stored is here. Attribute values carry their CDF type
//! ([`CdfValues`]), so FILLVAL, VALIDMIN and VALIDMAX keep the variable's own type
//! in every format.

mod cdf_writer;
mod chunks;
mod h5_writer;
mod nc_io;

pub use nc_io::{read_nc, read_nc_vars};

use super::cdf::CdfValues;
use super::IoError;
use std::path::Path;

/// The values of a variable, flattened row-major.
#[derive(Clone, Debug, PartialEq)]
pub enum PData {
    Tt2000(Vec<i64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    U32(Vec<u32>),
    U8(Vec<u8>),
    I64(Vec<i64>),
    Str(Vec<String>),
}

impl PData {
    pub fn len(&self) -> usize {
        match self {
            PData::Tt2000(v) | PData::I64(v) => v.len(),
            PData::F32(v) => v.len(),
            PData::F64(v) => v.len(),
            PData::U32(v) => v.len(),
            PData::U8(v) => v.len(),
            PData::Str(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn type_name(&self) -> &'static str {
        match self {
            PData::Tt2000(_) => "tt2000",
            PData::I64(_) => "int64",
            PData::F32(_) => "float32",
            PData::F64(_) => "float64",
            PData::U32(_) => "uint32",
            PData::U8(_) => "uint8",
            PData::Str(_) => "string",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct PVar {
    pub name: String,
    /// Dimension names; the first is the record dimension for record-varying variables.
    pub dims: Vec<String>,
    pub data: PData,
    pub attrs: Vec<(String, CdfValues)>,
    /// Varies with the record (false for the ISTP label variables).
    pub record_varying: bool,
    /// Character width of string values in CDF (NumElements).
    pub str_width: usize,
}

impl PVar {
    pub fn attr(&self, name: &str) -> Option<&CdfValues> {
        self.attrs.iter().find(|(k, _)| k == name).map(|(_, v)| v)
    }
}

#[derive(Clone, Debug, PartialEq, Default)]
pub struct Product {
    /// Global attributes; several entries where real MMS files have several (Parents).
    pub globals: Vec<(String, Vec<CdfValues>)>,
    /// Dimension names and lengths, in order.
    pub dims: Vec<(String, usize)>,
    pub vars: Vec<PVar>,
}

impl Product {
    pub fn var(&self, name: &str) -> Option<&PVar> {
        self.vars.iter().find(|v| v.name == name)
    }
    pub fn global(&self, name: &str) -> Option<&[CdfValues]> {
        self.globals
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_slice())
    }
    /// A global attribute's entries as text, joined by newlines.
    pub fn global_text(&self, name: &str) -> Option<String> {
        self.global(name).map(|e| {
            e.iter()
                .filter_map(|v| v.as_text())
                .collect::<Vec<_>>()
                .join("\n")
        })
    }
    pub fn dim_len(&self, name: &str) -> Option<usize> {
        self.dims.iter().find(|(n, _)| n == name).map(|(_, l)| *l)
    }
    /// Number of values per record of a variable (product of its non-record dims).
    pub fn inner_len(&self, v: &PVar) -> usize {
        v.dims
            .iter()
            .skip(usize::from(v.record_varying))
            .map(|d| self.dim_len(d).unwrap_or(1))
            .product()
    }
}

/// File formats of a product.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Nc,
    H5,
    Cdf,
}

impl Format {
    pub fn ext(self) -> &'static str {
        match self {
            Format::Nc => "nc",
            Format::H5 => "h5",
            Format::Cdf => "cdf",
        }
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "nc" => Ok(Format::Nc),
            "h5" => Ok(Format::H5),
            "cdf" => Ok(Format::Cdf),
            _ => Err(format!("'{s}' is not a product format (nc, h5 or cdf)")),
        }
    }
}

/// Compression settings of the writers.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WriteOptions {
    /// zlib level for NetCDF-4 and HDF5 data variables (0 = none).
    pub deflate: u32,
    /// GZIP level for CDF record-varying variables (the real MMS files use 6).
    pub cdf_gzip: u32,
    /// Write the optional CDF MD5 checksum.
    pub cdf_checksum: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            deflate: 1,
            cdf_gzip: 6,
            cdf_checksum: true,
        }
    }
}

/// Write a product atomically: to a temporary sibling, then renamed into place.
pub fn write(path: &Path, p: &Product, format: Format, opts: &WriteOptions) -> Result<(), IoError> {
    check(p).map_err(|e| IoError::Schema(format!("{}: {e}", path.display())))?;
    let tmp = super::atomic::AtomicPath::new(path)?;
    match format {
        Format::Nc => nc_io::write_nc(tmp.path(), p, opts)?,
        Format::H5 => h5_writer::write_h5(tmp.path(), p, opts)?,
        Format::Cdf => cdf_writer::write_cdf(tmp.path(), p, opts)?,
    }
    tmp.commit()
}

/// The model is consistent: every dim known, every length a whole number of records.
fn check(p: &Product) -> Result<(), String> {
    for v in &p.vars {
        for d in &v.dims {
            if p.dim_len(d).is_none() {
                return Err(format!("variable {} uses unknown dimension {d}", v.name));
            }
        }
        let expect: usize = v.dims.iter().map(|d| p.dim_len(d).unwrap_or(0)).product();
        if v.data.len() != expect {
            return Err(format!(
                "variable {} holds {} values, its dims ({}) say {expect}",
                v.name,
                v.data.len(),
                v.dims.join(", ")
            ));
        }
    }
    Ok(())
}

/// Whether a product file is whole: a CDF with an MD5 checksum must match it.
/// NetCDF-4 and HDF5 products carry no checksum (their data hash is in the
/// provenance record); they pass.
pub fn intact(path: &Path) -> bool {
    match super::inspect::kind(path) {
        Ok(super::inspect::Kind::Cdf) => match super::cdf::CdfFile::open(path) {
            Ok(f) => !matches!(
                f.verify_checksum(),
                Err(e) if !matches!(e, super::cdf::CdfError::NoChecksum)
            ),
            Err(_) => false,
        },
        Ok(_) => true,
        Err(_) => false,
    }
}

/// Read a product file of any format into the model, told by its first bytes:
/// NetCDF and HDF5 through libnetcdf (`read_nc`), CDF through the in-house reader.
pub fn read(path: &Path) -> Result<Product, IoError> {
    use super::inspect::Kind;
    match super::inspect::kind(path)? {
        Kind::Cdf => read_cdf(path),
        Kind::Hdf5 | Kind::NetCdf3 => {
            let mut p = read_nc(path)?;
            name_h5_dims(&mut p);
            Ok(p)
        }
        Kind::Unknown => Err(IoError::Schema(format!(
            "{}: neither NetCDF/HDF5 nor CDF (unknown first bytes)",
            path.display()
        ))),
    }
}

/// The HDF5 writer stores dimension names in a DIMENSION_NAMES attribute (libnetcdf
/// sees phony dimensions); put them back, so the model is the one written.
fn name_h5_dims(p: &mut Product) {
    let named = p.vars.iter().any(|v| v.attr("DIMENSION_NAMES").is_some());
    if !named {
        return;
    }
    let phony = std::mem::take(&mut p.dims);
    let len_of = |d: &str| phony.iter().find(|(n, _)| n == d).map(|(_, l)| *l);
    let mut dims: Vec<(String, usize)> = Vec::new();
    for v in &mut p.vars {
        let Some(pos) = v.attrs.iter().position(|(k, _)| k == "DIMENSION_NAMES") else {
            continue;
        };
        let names = v.attrs.remove(pos).1.as_text().unwrap_or_default();
        let names: Vec<String> = names.split_whitespace().map(str::to_string).collect();
        if names.len() != v.dims.len() {
            continue;
        }
        for (old, new) in v.dims.iter().zip(&names) {
            if let Some(l) = len_of(old) {
                if !dims.iter().any(|(n, _)| n == new) {
                    dims.push((new.clone(), l));
                }
            }
        }
        v.dims = names;
    }
    // Dimensions no variable named keep their phony names.
    for (n, l) in phony {
        if p.vars.iter().any(|v| v.dims.contains(&n)) {
            dims.push((n, l));
        }
    }
    p.dims = dims;
}

/// Read a CDF product into the model. CDF has no dimension names: a record dimension
/// is named after the variable's DEPEND_0 (a time variable's after itself), the
/// others `dim<len>`.
fn read_cdf(path: &Path) -> Result<Product, IoError> {
    use super::cdf::{CdfFile, DataType as D, Scope};
    let e = |x: super::cdf::CdfError| IoError::Schema(format!("{}: CDF: {x}", path.display()));
    let f = CdfFile::open(path).map_err(e)?;
    let mut p = Product::default();
    for a in f.attributes().iter().filter(|a| a.scope == Scope::Global) {
        let entries = a.entries.iter().map(|(_, v)| v.clone()).collect();
        p.globals.push((a.name.clone(), entries));
    }
    for v in f.variables() {
        let data = match v.data_type {
            D::TimeTt2000 => PData::Tt2000(f.read_i64(&v.name).map_err(e)?),
            D::Int8 => PData::I64(f.read_i64(&v.name).map_err(e)?),
            D::Real4 | D::Float => PData::F32(f.read_f32(&v.name).map_err(e)?),
            D::Real8 | D::Double => PData::F64(f.read_f64(&v.name).map_err(e)?),
            D::Uint4 => PData::U32(f.read_u32(&v.name).map_err(e)?),
            D::Uint1 => PData::U8(f.read_u8(&v.name).map_err(e)?),
            D::Char | D::Uchar => PData::Str(f.read_strings(&v.name).map_err(e)?),
            other => {
                return Err(IoError::Schema(format!(
                    "{}: variable {} has type {}, which no product uses",
                    path.display(),
                    v.name,
                    other.name()
                )))
            }
        };
        let mut dims = Vec::new();
        if v.record_vary {
            let own = format!("{}_records", v.name);
            let rec = match v.attr("DEPEND_0").and_then(|x| x.as_text()) {
                Some(d) => d,
                None if v.data_type == D::TimeTt2000 => v.name.clone(),
                None => own.clone(),
            };
            let n = v.num_records as usize;
            // A name already taken with another length would make the model
            // inconsistent: then the variable gets a record dimension of its own.
            let rec = match p.dim_len(&rec) {
                Some(l) if l != n => own,
                _ => rec,
            };
            if p.dim_len(&rec).is_none() {
                p.dims.push((rec.clone(), n));
            }
            dims.push(rec);
        }
        for &len in &v.dims {
            let d = format!("dim{len}");
            if p.dim_len(&d).is_none() {
                p.dims.push((d.clone(), len));
            }
            dims.push(d);
        }
        p.vars.push(PVar {
            name: v.name.clone(),
            dims,
            data,
            attrs: v.attributes.clone(),
            record_varying: v.record_vary,
            str_width: if v.data_type.is_char() {
                v.num_elems
            } else {
                0
            },
        });
    }
    Ok(p)
}

/// One global text attribute of a product file of any format, without reading the
/// data (None where the file or the attribute is missing or unreadable).
pub fn read_global_text(path: &Path, name: &str) -> Option<String> {
    match super::inspect::kind(path).ok()? {
        super::inspect::Kind::Cdf => {
            let f = super::cdf::CdfFile::open(path).ok()?;
            let a = f.global_attr(name)?;
            let parts: Vec<String> = a.entries.iter().filter_map(|(_, v)| v.as_text()).collect();
            Some(parts.join("\n"))
        }
        super::inspect::Kind::Hdf5 => {
            super::quiet_hdf5();
            let f = netcdf::open(path).ok()?;
            match f.attribute(name)?.value().ok()? {
                netcdf::AttributeValue::Str(s) => Some(s),
                netcdf::AttributeValue::Strs(s) => Some(s.join("\n")),
                _ => None,
            }
        }
        _ => None,
    }
}
