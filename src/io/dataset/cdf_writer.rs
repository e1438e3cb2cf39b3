//! CDF form of a product, as the real MMS files are laid out: zVariables,
//! TT2000 epochs, GZIP-compressed record-varying variables, CDF_CHAR label
//! variables that do not vary with the record, the optional MD5 checksum.

use super::{PData, Product, WriteOptions};
use crate::io::cdf::{CdfError, CdfValues, CdfWriter, DataType, VarSpec, WriterOptions};
use crate::io::IoError;
use std::path::Path;

fn ce(path: &Path, e: CdfError) -> IoError {
    IoError::Schema(format!("{}: CDF: {e}", path.display()))
}

/// Attributes that must carry the variable's own CDF type.
const OWN_TYPE: [&str; 3] = ["FILLVAL", "VALIDMIN", "VALIDMAX"];

pub(super) fn write_cdf(path: &Path, p: &Product, opts: &WriteOptions) -> Result<(), IoError> {
    let e = |x| ce(path, x);
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(path)
        .map_err(|x| IoError::io(path, x))?;
    let mut w = CdfWriter::new(
        file,
        WriterOptions {
            checksum: opts.cdf_checksum,
            ..WriterOptions::default()
        },
    )
    .map_err(e)?;
    for (k, entries) in &p.globals {
        w.global_attr(k, entries.clone()).map_err(e)?;
    }
    let mut ids = Vec::with_capacity(p.vars.len());
    for v in &p.vars {
        let dt = match &v.data {
            PData::Tt2000(_) => DataType::TimeTt2000,
            PData::I64(_) => DataType::Int8,
            PData::F32(_) => DataType::Real4,
            PData::F64(_) => DataType::Real8,
            PData::U32(_) => DataType::Uint4,
            PData::U8(_) => DataType::Uint1,
            PData::Str(_) => DataType::Char,
        };
        let inner: Vec<usize> = v
            .dims
            .iter()
            .skip(usize::from(v.record_varying))
            .map(|d| p.dim_len(d).unwrap_or(1))
            .collect();
        let mut spec = VarSpec::new(&v.name, dt).dims(&inner);
        if v.record_varying {
            if opts.cdf_gzip > 0 && !matches!(v.data, PData::Tt2000(_)) {
                spec = spec.gzip(opts.cdf_gzip);
            }
        } else {
            spec = spec.nrv();
        }
        if let PData::Str(_) = v.data {
            spec = spec.num_elems(v.str_width.max(1));
        }
        let id = w.add_var(spec).map_err(e)?;
        for (k, a) in &v.attrs {
            if OWN_TYPE.contains(&k.as_str()) && !matches!(a, CdfValues::Char(_)) {
                w.var_attr_own_type(id, k, a.clone()).map_err(e)?;
            } else {
                w.var_attr(id, k, a.clone()).map_err(e)?;
            }
        }
        ids.push(id);
    }
    for (v, id) in p.vars.iter().zip(ids) {
        match &v.data {
            PData::Tt2000(x) | PData::I64(x) => w.append_records(id, x).map_err(e)?,
            PData::F32(x) => w.append_records(id, x).map_err(e)?,
            PData::F64(x) => w.append_records(id, x).map_err(e)?,
            PData::U32(x) => w.append_records(id, x).map_err(e)?,
            PData::U8(x) => w.append_records(id, x).map_err(e)?,
            PData::Str(s) => {
                let refs: Vec<&str> = s.iter().map(String::as_str).collect();
                w.append_strings(id, &refs).map_err(e)?
            }
        }
    }
    let file = w.finish().map_err(e)?;
    file.sync_all().map_err(|x| IoError::io(path, x))
}
