//! Reading and validating one L1 daily file, and the prior calibration.

use super::archive::{parse_l1_name, parse_prior_name};
use super::decoded::{is_field, Cols, Ctx, Header, Part, Values};
use super::error::{L1Error, L1Errors, L1Rule, L1Warning, WarnRule};
use super::{L1Columns, L1Day, B123_FILL};
use crate::io::calcsv;
use crate::io::nc::{dtype_of, type_name};
use crate::schema::{self, DType, FileSchema, VarSpec};
use crate::table::CalTable;
use crate::time::Tt2000;
use netcdf::AttributeValue;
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
    let mut cx = Ctx {
        file: path,
        errors: Vec::new(),
        warnings: Vec::new(),
    };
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

/// A NetCDF-4 day: its global attributes and the variables of `part`.
fn decode_nc(cx: &mut Ctx, path: &Path, part: Part) -> Result<(Header, Cols), L1Errors> {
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

fn read_var(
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
            cx.err(
                name,
                L1Rule::Unreadable,
                format!("values cannot be read: {e}"),
            );
            None
        }
    }
}

/// Check the value rules of a day (also used on in-memory days, e.g. from the simulator).
/// Returns the warnings and the number of filled `b_123` samples.
pub fn validate_day(file: &Path, day: &L1Day) -> Result<(Vec<L1Warning>, usize), Vec<L1Error>> {
    validate(file, day, Part::All)
}

fn validate(file: &Path, day: &L1Day, part: Part) -> Result<(Vec<L1Warning>, usize), Vec<L1Error>> {
    let field = part == Part::All;
    let schema = schema::l1();
    let mut cx = Ctx {
        file,
        errors: Vec::new(),
        warnings: Vec::new(),
    };
    let fill_thr = schema.limit("fill_threshold");
    let (day0, day1) = match (
        Tt2000::from_date(day.date),
        day.date.succ_opt().map(Tt2000::from_date),
    ) {
        (Ok(a), Some(Ok(b))) => (a.0, b.0),
        _ => {
            cx.err(
                "epoch",
                L1Rule::OutsideDay,
                format!("date {} is outside the time table", day.date),
            );
            return Err(cx.errors);
        }
    };
    let margin = (schema.limit("aux_margin_s") * 1e9) as i64;

    // Lengths of companion series.
    if field && (day.b_123.len() != day.epoch.len() || day.range.len() != day.epoch.len()) {
        cx.err(
            "b_123",
            L1Rule::VariableDims,
            "b_123, range and epoch differ in length",
        );
    }
    if day.temp_sensor.len() != day.hk_epoch.len()
        || day.temp_electronics.len() != day.hk_epoch.len()
    {
        cx.err(
            "temp_sensor",
            L1Rule::VariableDims,
            "hk series differ in length",
        );
    }
    if day.pos_gse.len() != day.state_epoch.len()
        || day.spin_axis_gse.len() != day.state_epoch.len()
    {
        cx.err(
            "pos_gse",
            L1Rule::VariableDims,
            "state series differ in length",
        );
    }

    // Times.
    let int_fill = i64::MIN;
    for (name, t) in [
        ("epoch", &day.epoch),
        ("hk_epoch", &day.hk_epoch),
        ("sun_epoch", &day.sun_epoch),
        ("state_epoch", &day.state_epoch),
    ] {
        if !field && name == "epoch" {
            continue;
        }
        if let Some(i) = t.iter().position(|&x| x == int_fill) {
            cx.err(name, L1Rule::FillValue, format!("fill value at index {i}"));
            continue;
        }
        if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
            let what = if t[i + 1] == t[i] {
                "duplicate"
            } else {
                "decreasing"
            };
            cx.err(
                name,
                L1Rule::NotIncreasing,
                format!(
                    "{what} time at index {}: {} after {}",
                    i + 1,
                    Tt2000(t[i + 1]),
                    Tt2000(t[i])
                ),
            );
            continue;
        }
        if name == "epoch" {
            if let Some(i) = t.iter().position(|&x| x < day0 || x >= day1) {
                cx.err(
                    name,
                    L1Rule::OutsideDay,
                    format!("sample {i} at {} is outside {}", Tt2000(t[i]), day.date),
                );
            }
        } else if t.is_empty() {
            cx.err(name, L1Rule::EmptySeries, "no samples");
        } else {
            let beyond = t
                .iter()
                .filter(|&&x| x < day0 - margin || x >= day1 + margin)
                .count();
            // Time tags of another day: nothing of the series is usable for this day.
            if beyond == t.len() {
                cx.err(
                    name,
                    L1Rule::OutsideDay,
                    format!(
                        "all {} samples ({} to {}) lie more than 10 min outside {}",
                        t.len(),
                        Tt2000(t[0]),
                        Tt2000(t[t.len() - 1]),
                        day.date
                    ),
                );
                continue;
            }
            if beyond > 0 {
                cx.warn(
                    name,
                    WarnRule::AuxBeyondMargin,
                    format!("{beyond} samples more than 10 min outside the day are ignored"),
                );
            }
            if let (Some(&e0), Some(&e1)) = (day.epoch.first(), day.epoch.last()) {
                if t[0] > e0 || *t.last().unwrap_or(&0) < e1 {
                    cx.warn(
                        name,
                        WarnRule::AuxCoverage,
                        format!(
                            "covers {} to {}, the samples run {} to {}; samples outside are flagged",
                            Tt2000(t[0]),
                            Tt2000(*t.last().unwrap_or(&0)),
                            Tt2000(e0),
                            Tt2000(e1)
                        ),
                    );
                }
            }
        }
    }
    if field && day.epoch.is_empty() {
        cx.warn(
            "epoch",
            WarnRule::NoSamples,
            "the file holds no field samples",
        );
    }

    // Field: NaN is an error, the fill value marks an invalid sample.
    let mut n_fill = 0;
    for (i, b) in day.b_123.iter().enumerate() {
        if let Some(x) = b.iter().find(|x| !x.is_finite()) {
            cx.err(
                "b_123",
                L1Rule::NotANumber,
                format!("{x} at sample {i} (use the fill value -1e31)"),
            );
            break;
        }
        if b.iter().any(|&x| (x as f64) <= fill_thr) {
            n_fill += 1;
        }
    }
    if n_fill > 0 {
        cx.warn(
            "b_123",
            WarnRule::FilledSamples,
            format!("{n_fill} samples carry the fill value {B123_FILL:e}; they are flagged"),
        );
    }
    if let Some(i) = day.range.iter().position(|&r| r > 1) {
        cx.err(
            "range",
            L1Rule::RangeCode,
            format!("value {} at sample {i}", day.range[i]),
        );
    }

    // Temperatures.
    let (tmin, tmax) = (
        schema.limit("temperature_min_degC"),
        schema.limit("temperature_max_degC"),
    );
    for (name, v) in [
        ("temp_sensor", &day.temp_sensor),
        ("temp_electronics", &day.temp_electronics),
    ] {
        check_floats(
            &mut cx,
            name,
            v.iter().map(|&x| x as f64),
            fill_thr,
            tmin,
            tmax,
            "degC",
        );
        if v.len() == day.hk_epoch.len() {
            check_stuck(&mut cx, name, &day.hk_epoch, v, schema.limit("stuck_run_s"));
        }
    }
    // Ephemeris and attitude.
    let (rmin, rmax) = (
        schema.limit("position_min_km"),
        schema.limit("position_max_km"),
    );
    check_floats(
        &mut cx,
        "pos_gse",
        day.pos_gse.iter().flat_map(|p| p.iter().copied()),
        fill_thr,
        f64::NEG_INFINITY,
        f64::INFINITY,
        "km",
    );
    if let Some(i) = day.pos_gse.iter().position(|p| {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        r.is_finite() && !(rmin..=rmax).contains(&r)
    }) {
        let p = day.pos_gse[i];
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        cx.err(
            "pos_gse",
            L1Rule::OutOfBounds,
            format!("|r| = {r:.1} km at index {i}, outside [{rmin}, {rmax}] km"),
        );
    }
    check_floats(
        &mut cx,
        "spin_axis_gse",
        day.spin_axis_gse.iter().flat_map(|p| p.iter().copied()),
        fill_thr,
        f64::NEG_INFINITY,
        f64::INFINITY,
        "",
    );
    let tol = schema.limit("unit_vector_tolerance");
    if let Some(i) = day.spin_axis_gse.iter().position(|p| {
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        n.is_finite() && (n - 1.0).abs() > tol
    }) {
        let p = day.spin_axis_gse[i];
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        cx.err(
            "spin_axis_gse",
            L1Rule::SpinAxisNotUnit,
            format!("|axis| = {n:.6} at index {i}"),
        );
    }

    check_sun_pulses(&mut cx, &day.sun_epoch, schema);

    if cx.errors.is_empty() {
        Ok((cx.warnings, n_fill))
    } else {
        Err(cx.errors)
    }
}

fn check_floats(
    cx: &mut Ctx,
    name: &str,
    values: impl Iterator<Item = f64>,
    fill_thr: f64,
    lo: f64,
    hi: f64,
    unit: &str,
) {
    for (i, x) in values.enumerate() {
        if !x.is_finite() {
            cx.err(name, L1Rule::NotANumber, format!("{x} at element {i}"));
            return;
        }
        if x <= fill_thr {
            cx.err(
                name,
                L1Rule::FillValue,
                format!("fill value {x:e} at element {i}"),
            );
            return;
        }
        if !(lo..=hi).contains(&x) {
            cx.err(
                name,
                L1Rule::OutOfBounds,
                format!("{x} {unit} at element {i}, outside [{lo}, {hi}]"),
            );
            return;
        }
    }
}

/// A pulse gap of at least this many spins is a gap, not a count of missing pulses:
/// over many spins the spacing drifts off a whole number of periods.
const LONG_GAP_SPINS: f64 = 10.0;

/// A quantised, noisy temperature that keeps one value for hours is a stuck
/// reading: usable, but the temperature model sees no variation there.
fn check_stuck(cx: &mut Ctx, name: &str, t: &[i64], v: &[f32], max_run_s: f64) {
    // Times may hold fill values or be unsorted here (reported elsewhere): no overflow.
    let span = |a: usize, b: usize| t[b].saturating_sub(t[a]);
    let (mut start, mut longest) = (0usize, (0usize, 0usize));
    for i in 1..=v.len() {
        if i == v.len() || v[i] != v[start] {
            if span(start, i - 1) > span(longest.0, longest.1) {
                longest = (start, i - 1);
            }
            start = i;
        }
    }
    if v.is_empty() {
        return;
    }
    let run_s = span(longest.0, longest.1) as f64 * 1e-9;
    if run_s >= max_run_s {
        cx.warn(
            name,
            WarnRule::StuckValues,
            format!(
                "{} degC without change for {:.1} h from {} (a stuck sensor reading?)",
                v[longest.0],
                run_s / 3600.0,
                Tt2000(t[longest.0])
            ),
        );
    }
}

/// Spacings must be one spin of the local spin period (the median of the seven
/// spacings around, as the spin phase uses it), so that a spin-rate step within
/// the period limits is accepted; a spacing of k local spins (k ≥ 2) is k−1
/// missing pulses, and a gap longer than `LONG_GAP_SPINS` is a gap in the pulses
/// whatever its length (its phase is never used).
fn check_sun_pulses(cx: &mut Ctx, t: &[i64], schema: &FileSchema) {
    if t.len() < 3 || t.windows(2).any(|w| w[1] <= w[0]) {
        if t.len() < 3 && !t.is_empty() {
            cx.err(
                "sun_epoch",
                L1Rule::SunPulseSpacing,
                format!("only {} sun pulses", t.len()),
            );
        }
        return;
    }
    let raw: Vec<f64> = t
        .windows(2)
        .map(|w| (w[1] as i128 - w[0] as i128) as f64 * 1e-9)
        .collect();
    let (pmin, pmax) = (
        schema.limit("spin_period_min_s"),
        schema.limit("spin_period_max_s"),
    );
    let tol = schema.limit("missing_pulse_tolerance");
    // The local period: median of the spacings around that are one spin long by
    // the period limits (missing pulses and long gaps left out).
    let single: Vec<(usize, f64)> = raw
        .iter()
        .copied()
        .enumerate()
        .filter(|&(_, s)| s >= pmin * (1.0 - tol) && s <= pmax * (1.0 + tol))
        .collect();
    if single.len() * 2 < raw.len() {
        let mut d = raw.clone();
        d.sort_by(|a, b| a.total_cmp(b));
        let med = d[d.len() / 2];
        cx.err(
            "sun_epoch",
            L1Rule::SunPulseSpacing,
            format!(
                "median spacing {med:.3} s, outside [{pmin}, {pmax}] s of the nominal 20 s spin"
            ),
        );
        return;
    }
    let local = |i: usize| -> f64 {
        let k = single.partition_point(|&(j, _)| j < i);
        let lo = k.saturating_sub(3);
        let hi = (k + 4).min(single.len());
        let mut w: Vec<f64> = single[lo..hi].iter().map(|&(_, s)| s).collect();
        w.sort_by(|a, b| a.total_cmp(b));
        w[w.len() / 2]
    };
    let mut missing = 0usize;
    for (i, &s) in raw.iter().enumerate() {
        let p = local(i);
        if !(pmin..=pmax).contains(&p) {
            cx.err(
                "sun_epoch",
                L1Rule::SunPulseSpacing,
                format!(
                    "spin period {p:.3} s around pulse {i} at {}, outside [{pmin}, {pmax}] s of the nominal 20 s spin",
                    Tt2000(t[i])
                ),
            );
            return;
        }
        if (s - p).abs() <= tol * p {
            continue;
        }
        let k = (s / p).round();
        if k >= LONG_GAP_SPINS || (k >= 2.0 && (s - k * p).abs() <= tol * p) {
            missing += k as usize - 1;
            continue;
        }
        cx.err(
            "sun_epoch",
            L1Rule::SunPulseSpacing,
            format!(
                "spacing {s:.3} s after pulse {i} at {} (local spin period {p:.3} s)",
                Tt2000(t[i])
            ),
        );
        return;
    }
    if missing > 0 {
        cx.warn(
            "sun_epoch",
            WarnRule::MissingSunPulses,
            format!(
                "{missing} sun pulses missing; the spin phase there is interpolated and flagged"
            ),
        );
    }
}

/// Read and validate a prior calibration: its name, header and rows.
pub fn read_prior(path: &Path) -> Result<CalTable, L1Error> {
    let bytes = std::fs::read(path).map_err(|x| L1Error {
        file: path.to_path_buf(),
        variable: "(prior)".into(),
        rule: L1Rule::Prior,
        detail: x.to_string(),
    })?;
    let text = std::str::from_utf8(&bytes).map_err(|x| L1Error {
        file: path.to_path_buf(),
        variable: "(prior)".into(),
        rule: L1Rule::Prior,
        detail: format!("not UTF-8 text: {x}"),
    })?;
    parse_prior(path, text)
}

/// Validate the text of a prior calibration named `path` (its name is checked,
/// the file is not read).
pub fn parse_prior(path: &Path, text: &str) -> Result<CalTable, L1Error> {
    let fname = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (sc, inst, version) = parse_prior_name(&fname).ok_or_else(|| L1Error {
        file: path.to_path_buf(),
        variable: "(file name)".into(),
        rule: L1Rule::BadFileName,
        detail: format!("'{fname}' is not <sc>_<inst>_prior_cal_v<X>.<Y>.<Z>.csv"),
    })?;
    let table = calcsv::parse(path, text).map_err(|c| L1Error {
        file: path.to_path_buf(),
        variable: c.column.clone(),
        rule: L1Rule::Prior,
        detail: format!("line {}: {}: {}", c.line, c.rule, c.detail),
    })?;
    for (k, want) in [
        ("sc", sc.to_string()),
        ("inst", inst.to_string()),
        ("version", version.to_string()),
    ] {
        if table.header_value(k) != Some(want.as_str()) {
            return Err(L1Error {
                file: path.to_path_buf(),
                variable: k.into(),
                rule: L1Rule::Prior,
                detail: format!(
                    "header '{k}: {}' does not match the file name ('{want}')",
                    table.header_value(k).unwrap_or("")
                ),
            });
        }
    }
    Ok(table)
}

/// A few variables of a day without reading the rest (planning and fitting read
/// the ephemeris, the housekeeping or the sample times alone; the full validation
/// happens when the day is calibrated).
fn read_some(path: &Path, names: &[&str]) -> Result<Vec<Values>, L1Errors> {
    let schema = schema::l1();
    let mut cx = Ctx {
        file: path,
        errors: Vec::new(),
        warnings: Vec::new(),
    };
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
    let mut out = Vec::with_capacity(names.len());
    for n in names {
        match schema
            .var(n)
            .and_then(|spec| read_var(&mut cx, &file, fast.as_ref(), schema, spec))
        {
            Some(v) => out.push(v),
            None => {
                if cx.errors.is_empty() {
                    cx.err(n, L1Rule::MissingVariable, "not in the schema");
                }
                return Err(L1Errors(cx.errors));
            }
        }
    }
    Ok(out)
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
