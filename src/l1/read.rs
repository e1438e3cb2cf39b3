//! Reading one L1 daily file: by its container (NetCDF-4 in `read_nc`, CDF in
//! `read_cdf`), then every rule (`validate`); and a few variables of a day alone.

use super::archive::parse_l1_name;
use super::decoded::{Ctx, Header, Part, Values};
use super::error::{L1Error, L1Errors, L1Rule, L1Warning};
use super::read_nc::{check_hdf5_container, decode_nc, read_var};
use super::validate::validate;
use super::{L1Columns, L1Day};
use std::io::Read;
use std::path::Path;

/// A file that passed validation, with the warnings about what it still flags.
#[derive(Debug)]
pub struct L1Read {
    pub day: L1Day,
    pub warnings: Vec<L1Warning>,
    /// Number of `b_123` samples with the fill value (flagged in the products).
    pub n_fill: usize,
}

/// Read and validate an L1 daily file. All rule violations are collected.
pub fn read_day(path: &Path) -> Result<L1Read, L1Errors> {
    read_day_part(path, Part::All)
}

/// [`read_day`] without the field series: the day's aux series and attributes,
/// checked by every rule that applies to them. `epoch`, `b_123` and `range` are
/// left empty and `n_fill` is 0.
pub fn read_day_aux(path: &Path) -> Result<L1Read, L1Errors> {
    read_day_part(path, Part::Aux)
}

fn read_day_part(path: &Path, part: Part) -> Result<L1Read, L1Errors> {
    let mut cx = Ctx::new(path);
    let fname = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let Some(name) = parse_l1_name(&fname) else {
        return Err(cx.fatal(
            "(file name)",
            L1Rule::BadFileName,
            format!("'{fname}' is not <sc>_<inst>_srvy_l1_<YYYYMMDD>_v<X>.<Y>.<Z>.nc (or .cdf)"),
        ));
    };
    check_unambiguous(path)?;
    let (h, mut cols) = match sniff(path) {
        Container::Cdf => super::read_cdf::decode(&mut cx, path, part)?,
        Container::Other => decode_nc(&mut cx, path, part)?,
    };
    let Header {
        sc,
        inst,
        level,
        ver,
        source,
        alpha,
    } = h;
    let source = source.unwrap_or_default();
    let mismatch = |cx: &mut Ctx, key: &str, got: &Option<String>, want: String| {
        if let Some(g) = got {
            if *g != want {
                cx.err(
                    key,
                    L1Rule::AttributeMismatch,
                    format!("'{g}' but the file name says '{want}'"),
                );
            }
        }
    };
    mismatch(&mut cx, "spacecraft", &sc, name.spacecraft.to_string());
    mismatch(&mut cx, "instrument", &inst, name.instrument.to_string());
    mismatch(&mut cx, "data_version", &ver, name.version.to_string());
    if let Some(l) = &level {
        if l != "l1" {
            cx.err(
                "data_level",
                L1Rule::AttributeMismatch,
                format!("'{l}', expected 'l1'"),
            );
        }
    }
    if !cx.errors.is_empty() {
        return Err(L1Errors(cx.errors));
    }
    let day = L1Day {
        spacecraft: name.spacecraft,
        instrument: name.instrument,
        date: name.date,
        version: name.version,
        sensor1_azimuth_deg: alpha,
        source,
        columns: L1Columns::from_decoded(&mut cols),
    };
    let (warnings, n_fill) = validate(path, &day, part).map_err(L1Errors)?;
    cx.warnings.extend(warnings);
    Ok(L1Read {
        day,
        warnings: cx.warnings,
        n_fill,
    })
}

/// A day that exists in both encodings with one version is refused (§2a).
/// The rule that reads beside the file: no other encoding of its day and version
/// (§2a). A remembered screening must still check it: a sibling may have come.
pub fn check_unambiguous(path: &Path) -> Result<(), L1Errors> {
    match super::archive::same_version_other_format(path) {
        None => Ok(()),
        Some(other) => Err(L1Errors(vec![L1Error {
            file: path.to_path_buf(),
            variable: "(file)".into(),
            rule: L1Rule::AmbiguousVersion,
            detail: format!(
                "{} holds the same day and version in the other encoding: the day is ambiguous",
                other.display()
            ),
        }])),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Container {
    Cdf,
    /// HDF5 or anything else: the NetCDF-4 path reports what it is.
    Other,
}

/// The container by its first bytes, not by its name (§2a).
fn sniff(path: &Path) -> Container {
    let mut head = [0u8; 4];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .unwrap_or(0);
    if n == 4 && crate::io::cdf::is_cdf_magic(head) {
        Container::Cdf
    } else {
        Container::Other
    }
}

/// A few variables of a day without reading the rest (planning and fitting read
/// the ephemeris, the housekeeping or the sample times alone; the full validation
/// happens when the day is calibrated).
fn read_some(path: &Path, names: &[&str]) -> Result<Vec<Values>, L1Errors> {
    let cx = Ctx::new(path);
    check_unambiguous(path)?;
    if sniff(path) == Container::Cdf {
        return super::read_cdf::read_some(path, names);
    }
    check_hdf5_container(path).map_err(|e| L1Errors(vec![e]))?;
    crate::io::quiet_hdf5();
    let file = match netcdf::open(path) {
        Ok(f) => f,
        Err(e) => return Err(cx.fatal("(file)", L1Rule::Unreadable, e.to_string())),
    };
    // The values themselves are read on all cores where the layout allows.
    let fast = crate::io::h5chunks::ChunkedFile::open(path);
    cx.read_named(names, |cx, schema, spec| {
        read_var(cx, &file, fast.as_ref(), schema, spec)
    })
}

fn len_mismatch(path: &Path, var: &str) -> L1Errors {
    L1Errors(vec![L1Error {
        file: path.to_path_buf(),
        variable: var.into(),
        rule: L1Rule::VariableDims,
        detail: "length differs from its time variable".into(),
    }])
}

/// The ephemeris of a day: state_epoch, pos_gse.
pub fn read_state(path: &Path) -> Result<(Vec<i64>, Vec<[f64; 3]>), L1Errors> {
    match read_some(path, &["state_epoch", "pos_gse"])?.as_mut_slice() {
        [Values::I64(t), Values::F64(p)] if p.len() == 3 * t.len() => Ok((
            std::mem::take(t),
            p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        )),
        _ => Err(len_mismatch(path, "pos_gse")),
    }
}

/// Epoch, b_123, range of a day.
pub type FieldSeries = (Vec<i64>, Vec<[f32; 3]>, Vec<u8>);

/// The field of a day: epoch, b_123 (the fill value kept), range.
pub fn read_field(path: &Path) -> Result<FieldSeries, L1Errors> {
    match read_some(path, &["epoch", "b_123", "range"])?.as_mut_slice() {
        [Values::I64(t), Values::F32(b), Values::U8(r)]
            if b.len() == 3 * t.len() && r.len() == t.len() =>
        {
            Ok((
                std::mem::take(t),
                b.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
                std::mem::take(r),
            ))
        }
        _ => Err(len_mismatch(path, "b_123")),
    }
}

/// The sensor temperature of a day: hk_epoch, temp_sensor.
pub fn read_hk(path: &Path) -> Result<(Vec<i64>, Vec<f32>), L1Errors> {
    match read_some(path, &["hk_epoch", "temp_sensor"])?.as_mut_slice() {
        [Values::I64(t), Values::F32(v)] if v.len() == t.len() => {
            Ok((std::mem::take(t), std::mem::take(v)))
        }
        _ => Err(len_mismatch(path, "temp_sensor")),
    }
}

/// The sun-pulse times of a day: sun_epoch.
pub fn read_sun(path: &Path) -> Result<Vec<i64>, L1Errors> {
    match read_some(path, &["sun_epoch"])?.as_mut_slice() {
        [Values::I64(t)] => Ok(std::mem::take(t)),
        _ => Err(len_mismatch(path, "sun_epoch")),
    }
}

/// The sample times and ranges of a day: epoch, range.
pub fn read_epoch_range(path: &Path) -> Result<(Vec<i64>, Vec<u8>), L1Errors> {
    match read_some(path, &["epoch", "range"])?.as_mut_slice() {
        [Values::I64(t), Values::U8(v)] if v.len() == t.len() => {
            Ok((std::mem::take(t), std::mem::take(v)))
        }
        _ => Err(len_mismatch(path, "range")),
    }
}
