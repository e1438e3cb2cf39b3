//! An L1 day as CDF (contract §2a), written atomically: the simulator's
//! `--l1-format cdf` and the tests' conversions of NetCDF-4 archives.

use super::read_cdf::cdf_types;
use super::L1Day;
use crate::io::atomic::AtomicPath;
use crate::io::cdf::{CdfError, CdfValues, CdfWriter, VarSpec, WriterOptions};
use crate::io::nc::Column;
use crate::io::IoError;
use crate::schema;
use std::path::Path;

/// Write `day` as the CDF form of its file; `deflate` is the GZIP level of
/// every variable (None: uncompressed).
pub fn write_day_cdf(path: &Path, day: &L1Day, deflate: Option<i32>) -> Result<(), IoError> {
    let schema = schema::l1();
    let enc = schema
        .cdf
        .as_ref()
        .ok_or_else(|| IoError::Schema("schemas/l1.json has no CDF encoding".into()))?;
    let tmp = AtomicPath::new(path)?;
    let e = |x: CdfError| IoError::Schema(format!("{}: CDF: {x}", path.display()));
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(tmp.path())
        .map_err(|x| IoError::io(tmp.path(), x))?;
    let mut w = CdfWriter::new(file, WriterOptions::default()).map_err(e)?;
    for (k, v) in [
        ("spacecraft", CdfValues::text(&day.spacecraft.to_string())),
        ("instrument", CdfValues::text(&day.instrument.to_string())),
        ("data_level", CdfValues::text("l1")),
        ("data_version", CdfValues::text(&day.version.to_string())),
        (
            "sensor1_azimuth_deg",
            CdfValues::Real8(vec![day.sensor1_azimuth_deg]),
        ),
        ("source", CdfValues::text(&day.source)),
    ] {
        w.global_attr(k, vec![v]).map_err(e)?;
    }
    let mut ids = Vec::new();
    for spec in &schema.variables {
        let dt = *cdf_types(schema, spec.dtype)
            .first()
            .ok_or_else(|| IoError::Schema(format!("no CDF type for {}", spec.dtype.as_str())))?;
        let dims: Vec<usize> = spec.dims[1..]
            .iter()
            .map(|d| schema.dim(d).and_then(|s| s.length).unwrap_or(1))
            .collect();
        let mut vs = VarSpec::new(&spec.name, dt).dims(&dims);
        if let Some(l) = deflate.filter(|&l| l > 0) {
            vs = vs.gzip(l.clamp(1, 9) as u32);
        }
        let id = w.add_var(vs).map_err(e)?;
        if let Some(u) = &spec.units {
            w.var_attr(id, &enc.units_attribute, CdfValues::text(u))
                .map_err(e)?;
        }
        let tvar = schema.time_var(&spec.dims[0]).map(|t| t.name.as_str());
        if let Some(t) = tvar.filter(|t| *t != spec.name) {
            w.var_attr(id, &enc.time_attribute, CdfValues::text(t))
                .map_err(e)?;
        }
        if let Some(fill) = spec.fill_value {
            w.var_attr_own_type(id, &enc.fill_attribute, CdfValues::Real8(vec![fill]))
                .map_err(e)?;
        }
        ids.push((id, spec.name.as_str()));
    }
    for (id, name) in ids {
        match day.column(name) {
            Some(Column::I64(x)) => w.append_records(id, x).map_err(e)?,
            Some(Column::F32(x)) => w.append_records(id, x).map_err(e)?,
            Some(Column::F64(x)) => w.append_records(id, x).map_err(e)?,
            Some(Column::U8(x)) => w.append_records(id, x).map_err(e)?,
            _ => return Err(IoError::Schema(format!("no L1 column {name}"))),
        }
    }
    w.finish().map_err(e)?;
    tmp.commit()
}
