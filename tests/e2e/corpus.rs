//! Bad-input corpus: every bad input of L1 contract §5 in several variants, and
//! more (truncations, HDF5 that is not NetCDF-4, wrong ranks and attribute types,
//! time tags of another day, spin-rate jumps, an hour without sun pulses, stuck
//! temperatures, bad priors). Each case writes one file and says what fgmcal
//! must answer. The files are written by an independent, model-based NetCDF-4
//! writer (not the project's), so that a broken rule is the only difference.
#![allow(dead_code)]

use fgmcal::l1::L1Day;
use std::path::Path;

/// Values of one variable, flattened row-major.
#[derive(Clone, Debug)]
pub enum Data {
    I64(Vec<i64>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
}

impl Data {
    pub fn len(&self) -> usize {
        match self {
            Data::I64(v) => v.len(),
            Data::I32(v) => v.len(),
            Data::F32(v) => v.len(),
            Data::F64(v) => v.len(),
            Data::U8(v) => v.len(),
        }
    }
    /// The same values as f64 (for retyping).
    pub fn as_f64(&self) -> Vec<f64> {
        match self {
            Data::I64(v) => v.iter().map(|&x| x as f64).collect(),
            Data::I32(v) => v.iter().map(|&x| x as f64).collect(),
            Data::F32(v) => v.iter().map(|&x| x as f64).collect(),
            Data::F64(v) => v.clone(),
            Data::U8(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }
}

/// An attribute value of any type the cases need.
#[derive(Clone, Debug)]
pub enum AttrV {
    Str(String),
    F64(f64),
    F32(f32),
    I32(i32),
    F64s(Vec<f64>),
}

impl AttrV {
    fn value(&self) -> netcdf::AttributeValue {
        use netcdf::AttributeValue as A;
        match self {
            AttrV::Str(s) => A::Str(s.clone()),
            AttrV::F64(x) => A::Double(*x),
            AttrV::F32(x) => A::Float(*x),
            AttrV::I32(x) => A::Int(*x),
            AttrV::F64s(x) => A::Doubles(x.clone()),
        }
    }
}

#[derive(Clone, Debug)]
pub struct VarModel {
    pub name: String,
    pub dims: Vec<String>,
    pub data: Data,
    pub attrs: Vec<(String, AttrV)>,
}

/// A NetCDF-4 file as a plain model: globals, dims (name, length, unlimited), vars.
#[derive(Clone, Debug)]
pub struct FileModel {
    pub globals: Vec<(String, AttrV)>,
    pub dims: Vec<(String, usize, bool)>,
    pub vars: Vec<VarModel>,
}

fn s(x: &str) -> String {
    x.to_string()
}

impl FileModel {
    /// The day as L1 contract §2 lays it out.
    pub fn from_day(d: &L1Day) -> FileModel {
        let var = |name: &str, dims: &[&str], data: Data, units: Option<&str>| VarModel {
            name: s(name),
            dims: dims.iter().map(|x| s(x)).collect(),
            data,
            attrs: units
                .map(|u| vec![(s("units"), AttrV::Str(s(u)))])
                .unwrap_or_default(),
        };
        let mut b123 = var(
            "b_123",
            &["time", "comp"],
            Data::F32(d.b_123.as_flattened().to_vec()),
            Some("nT"),
        );
        b123.attrs.push((s("FILLVAL"), AttrV::F32(-1e31)));
        b123.attrs.push((s("_FillValue"), AttrV::F32(-1e31)));
        FileModel {
            globals: vec![
                (s("spacecraft"), AttrV::Str(d.spacecraft.to_string())),
                (s("instrument"), AttrV::Str(d.instrument.to_string())),
                (s("data_level"), AttrV::Str(s("l1"))),
                (s("data_version"), AttrV::Str(d.version.to_string())),
                (s("sensor1_azimuth_deg"), AttrV::F64(d.sensor1_azimuth_deg)),
                (s("source"), AttrV::Str(s("fgmcal reliability corpus"))),
            ],
            dims: vec![
                (s("time"), d.epoch.len(), true),
                (s("hk_time"), d.hk_epoch.len(), false),
                (s("sun_time"), d.sun_epoch.len(), false),
                (s("state_time"), d.state_epoch.len(), false),
                (s("comp"), 3, false),
            ],
            vars: vec![
                var("epoch", &["time"], Data::I64(d.epoch.clone()), Some("ns")),
                b123,
                var("range", &["time"], Data::U8(d.range.clone()), None),
                var(
                    "hk_epoch",
                    &["hk_time"],
                    Data::I64(d.hk_epoch.clone()),
                    Some("ns"),
                ),
                var(
                    "temp_sensor",
                    &["hk_time"],
                    Data::F32(d.temp_sensor.clone()),
                    Some("degC"),
                ),
                var(
                    "temp_electronics",
                    &["hk_time"],
                    Data::F32(d.temp_electronics.clone()),
                    Some("degC"),
                ),
                var(
                    "sun_epoch",
                    &["sun_time"],
                    Data::I64(d.sun_epoch.clone()),
                    Some("ns"),
                ),
                var(
                    "state_epoch",
                    &["state_time"],
                    Data::I64(d.state_epoch.clone()),
                    Some("ns"),
                ),
                var(
                    "pos_gse",
                    &["state_time", "comp"],
                    Data::F64(d.pos_gse.as_flattened().to_vec()),
                    Some("km"),
                ),
                var(
                    "spin_axis_gse",
                    &["state_time", "comp"],
                    Data::F64(d.spin_axis_gse.as_flattened().to_vec()),
                    None,
                ),
            ],
        }
    }

    pub fn var_mut(&mut self, name: &str) -> &mut VarModel {
        self.vars
            .iter_mut()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("no variable {name} in the model"))
    }
    pub fn drop_var(&mut self, name: &str) {
        self.vars.retain(|v| v.name != name);
    }
    pub fn set_global(&mut self, name: &str, v: AttrV) {
        self.globals.retain(|(k, _)| k != name);
        self.globals.push((s(name), v));
    }
    pub fn drop_global(&mut self, name: &str) {
        self.globals.retain(|(k, _)| k != name);
    }
    pub fn set_dim(&mut self, name: &str, len: usize) {
        match self.dims.iter_mut().find(|d| d.0 == name) {
            Some(d) => d.1 = len,
            None => self.dims.push((s(name), len, false)),
        }
    }

    /// Write as CDF (L1 contract §2a) through the in-house codec's generic
    /// writer: a variable whose first dimension is a time dimension (`*time*`)
    /// is record-varying with `DEPEND_0` naming the time variable of that
    /// dimension (the dimension's own name where there is none), the other
    /// dimensions are CDF dimensions; `units` becomes `UNITS`, `_FillValue` is
    /// dropped; int64 is CDF_TIME_TT2000. GZIP level 1, MD5 checksum.
    pub fn write_cdf(&self, path: &Path) {
        use fgmcal::io::cdf::{CdfValues as V, CdfWriter, DataType, VarSpec, WriterOptions};
        let _ = std::fs::remove_file(path);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .unwrap();
        let mut w = CdfWriter::new(file, WriterOptions::default()).unwrap();
        let val = |a: &AttrV| match a {
            AttrV::Str(x) => V::text(x),
            AttrV::F64(x) => V::Real8(vec![*x]),
            AttrV::F32(x) => V::Real4(vec![*x]),
            AttrV::I32(x) => V::Int4(vec![*x]),
            AttrV::F64s(x) => V::Real8(x.clone()),
        };
        for (k, a) in &self.globals {
            w.global_attr(k, vec![val(a)]).unwrap();
        }
        let dim_len = |n: &str| self.dims.iter().find(|d| d.0 == n).map(|d| d.1).unwrap();
        let is_rec = |d: &str| d.contains("time");
        let time_var = |d: &str| {
            self.vars
                .iter()
                .find(|v| v.dims == [d.to_string()] && v.name.ends_with("epoch"))
                .map_or(d.to_string(), |v| v.name.clone())
        };
        let mut ids = Vec::new();
        for v in &self.vars {
            let dt = match &v.data {
                Data::I64(_) => DataType::TimeTt2000,
                Data::I32(_) => DataType::Int4,
                Data::F32(_) => DataType::Real4,
                Data::F64(_) => DataType::Real8,
                Data::U8(_) => DataType::Uint1,
            };
            let rec = v.dims.first().is_some_and(|d| is_rec(d));
            let dims: Vec<usize> = v
                .dims
                .iter()
                .skip(usize::from(rec))
                .map(|d| dim_len(d))
                .collect();
            let mut spec = VarSpec::new(&v.name, dt).dims(&dims).gzip(1);
            if !rec {
                spec = spec.nrv();
            }
            let id = w.add_var(spec).unwrap();
            if rec && !v.name.ends_with("epoch") {
                w.var_attr(id, "DEPEND_0", V::text(&time_var(&v.dims[0])))
                    .unwrap();
            }
            for (k, a) in &v.attrs {
                match k.as_str() {
                    "units" => w.var_attr(id, "UNITS", val(a)).unwrap(),
                    "_FillValue" => {}
                    "FILLVAL" => w.var_attr_own_type(id, k, val(a)).unwrap(),
                    _ => w.var_attr(id, k, val(a)).unwrap(),
                }
            }
            ids.push(id);
        }
        for (v, id) in self.vars.iter().zip(ids) {
            if v.data.len() == 0 {
                continue;
            }
            match &v.data {
                Data::I64(x) => w.append_records(id, x).unwrap(),
                Data::I32(x) => w.append_records(id, x).unwrap(),
                Data::F32(x) => w.append_records(id, x).unwrap(),
                Data::F64(x) => w.append_records(id, x).unwrap(),
                Data::U8(x) => w.append_records(id, x).unwrap(),
            }
        }
        w.finish().unwrap();
    }

    /// Write as NetCDF-4 (deflate 1). Panics on a model the library cannot write:
    /// that is a bug in the case, not in fgmcal.
    pub fn write(&self, path: &Path) {
        let _ = std::fs::remove_file(path);
        let mut f = netcdf::create(path).unwrap();
        for (k, v) in &self.globals {
            f.add_attribute(k, v.value()).unwrap();
        }
        for (name, len, unlimited) in &self.dims {
            if *unlimited {
                f.add_unlimited_dimension(name).unwrap();
            } else {
                f.add_dimension(name, *len).unwrap();
            }
        }
        let dim_len = |n: &str| {
            self.dims
                .iter()
                .find(|d| d.0 == n)
                .map(|d| d.1)
                .unwrap_or_else(|| panic!("no dim {n}"))
        };
        for v in &self.vars {
            let dims: Vec<&str> = v.dims.iter().map(String::as_str).collect();
            let ext: Vec<std::ops::Range<usize>> = v.dims.iter().map(|d| 0..dim_len(d)).collect();
            let n: usize = ext.iter().map(|r| r.len()).product();
            assert_eq!(n, v.data.len(), "case bug: {} size", v.name);
            let chunk: Vec<usize> = ext.iter().map(|r| r.len().clamp(1, 4096)).collect();
            macro_rules! put {
                ($t:ty, $x:expr) => {{
                    let mut var = f.add_variable::<$t>(&v.name, &dims).unwrap();
                    if !dims.is_empty() {
                        var.set_chunking(&chunk).unwrap();
                        var.set_compression(1, true).unwrap();
                    }
                    for (k, a) in &v.attrs {
                        var.put_attribute(k, a.value()).unwrap();
                    }
                    if n > 0 {
                        var.put_values::<$t, _>($x, ext.as_slice()).unwrap();
                    }
                }};
            }
            match &v.data {
                Data::I64(x) => put!(i64, x),
                Data::I32(x) => put!(i32, x),
                Data::F32(x) => put!(f32, x),
                Data::F64(x) => put!(f64, x),
                Data::U8(x) => put!(u8, x),
            }
        }
        f.close().unwrap();
    }
}

/// What fgmcal must answer for a case.
#[derive(Clone, Debug, PartialEq)]
pub enum Expect {
    /// `validate` fails with this rule id on this variable; `reprocess` refuses the
    /// file (error naming file, variable, rule) and processes the other days.
    Rejected {
        rule: &'static str,
        variable: &'static str,
    },
    /// Accepted with this warning; `flag` bits set in that day's products where given.
    Warned {
        rule: &'static str,
        variable: &'static str,
        flag: u32,
    },
    /// Accepted without any warning.
    Accepted,
    /// The file alone is accepted; with its neighbours it disagrees, which
    /// `reprocess` reports (naming this file) and flags in this day's products.
    CrossFile {
        rule: &'static str,
        variable: &'static str,
        flag: u32,
    },
    /// Not taken as an L1 file: listed as ignored, never fatal.
    Ignored,
    /// The prior calibration is refused: rule id `prior_calibration` on this column;
    /// nothing of the instrument can be processed.
    PriorRejected { variable: &'static str },
}

/// Where the case's file goes.
#[derive(Clone, Debug, PartialEq)]
pub enum Place {
    /// Replaces the L1 file of the bad day.
    BadDay,
    /// Replaces the prior calibration.
    Prior,
    /// An extra file at this path relative to the archive root.
    Extra(String),
}

pub type Build = Box<dyn Fn(&Path) + Send + Sync>;

pub struct Case {
    pub name: String,
    pub place: Place,
    pub expect: Expect,
    pub build: Build,
    /// The same fault in the CDF encoding (L1 contract §2a), where it has one;
    /// its file goes at the place with `.cdf` for `.nc`.
    pub build_cdf: Option<Build>,
}

fn case(name: impl Into<String>, place: Place, expect: Expect, build: Build) -> Case {
    Case {
        name: name.into(),
        place,
        expect,
        build,
        build_cdf: None,
    }
}

/// Faults that only NetCDF-4 can hold (a CDF has no dimension names).
const NETCDF_ONLY: [&str; 1] = ["variable/missing-dimension-comp"];

/// The good file's bytes in each encoding.
struct Goods {
    nc: Vec<u8>,
    cdf: Vec<u8>,
}

fn rej(rule: &'static str, variable: &'static str) -> Expect {
    Expect::Rejected { rule, variable }
}

/// A case that writes the model after `f` changed it.
fn model_case(
    name: impl Into<String>,
    day: &L1Day,
    expect: Expect,
    f: impl Fn(&mut FileModel) + Send + Sync + 'static,
) -> Case {
    let base = FileModel::from_day(day);
    let f = std::sync::Arc::new(f);
    let (b2, f2) = (base.clone(), f.clone());
    let mut c = case(
        name,
        Place::BadDay,
        expect,
        Box::new(move |p| {
            let mut m = base.clone();
            f(&mut m);
            m.write(p)
        }),
    );
    c.build_cdf = Some(Box::new(move |p| {
        let mut m = b2.clone();
        f2(&mut m);
        m.write_cdf(p)
    }));
    c
}

/// A case that writes the day after `f` changed its values.
fn day_case(
    name: impl Into<String>,
    day: &L1Day,
    expect: Expect,
    f: impl Fn(&mut L1Day) + Send + Sync + 'static,
) -> Case {
    let base = day.clone();
    let f = std::sync::Arc::new(f);
    let (b2, f2) = (base.clone(), f.clone());
    let mut c = case(
        name,
        Place::BadDay,
        expect,
        Box::new(move |p| {
            let mut d = base.clone();
            f(&mut d);
            FileModel::from_day(&d).write(p)
        }),
    );
    c.build_cdf = Some(Box::new(move |p| {
        let mut d = b2.clone();
        f2(&mut d);
        FileModel::from_day(&d).write_cdf(p)
    }));
    c
}

/// A case that writes the good file's bytes after `f` changed them.
fn bytes_case(
    name: impl Into<String>,
    good: &Goods,
    expect: Expect,
    f: impl Fn(Vec<u8>) -> Vec<u8> + Send + Sync + 'static,
) -> Case {
    let (bytes, cdf) = (good.nc.clone(), good.cdf.clone());
    let f = std::sync::Arc::new(f);
    let f2 = f.clone();
    let mut c = case(
        name,
        Place::BadDay,
        expect,
        Box::new(move |p| std::fs::write(p, f(bytes.clone())).unwrap()),
    );
    c.build_cdf = Some(Box::new(move |p| {
        std::fs::write(p, f2(cdf.clone())).unwrap()
    }));
    c
}

fn prior_case(name: &str, prior: &str, variable: &'static str, f: fn(&str) -> String) -> Case {
    let text = f(prior);
    case(
        format!("prior/{name}"),
        Place::Prior,
        Expect::PriorRejected { variable },
        Box::new(move |p| std::fs::write(p, &text).unwrap()),
    )
}

const NS: i64 = 1_000_000_000;
const DAY_NS: i64 = 86_400 * NS;

/// Keep only the first component of a (n, 3) variable: rank 1.
fn first_comp(m: &mut FileModel, name: &str) {
    let v = m.var_mut(name);
    v.dims.truncate(1);
    v.data = match &v.data {
        Data::F32(x) => Data::F32(x.iter().step_by(3).copied().collect()),
        Data::F64(x) => Data::F64(x.iter().step_by(3).copied().collect()),
        other => other.clone(),
    };
}

/// Retype a variable, keeping its values.
fn retype(m: &mut FileModel, name: &str, to: &str) {
    let v = m.var_mut(name);
    // A _FillValue must have the variable's type.
    v.attrs.retain(|(k, _)| k != "_FillValue");
    let x = v.data.as_f64();
    v.data = match to {
        "f64" => Data::F64(x),
        "f32" => Data::F32(x.iter().map(|&y| y as f32).collect()),
        "i32" => Data::I32(x.iter().map(|&y| y as i32).collect()),
        "i64" => Data::I64(x.iter().map(|&y| y as i64).collect()),
        _ => unreachable!(),
    };
}

fn set_units(m: &mut FileModel, name: &str, u: Option<AttrV>) {
    let v = m.var_mut(name);
    v.attrs.retain(|(k, _)| k != "units");
    if let Some(u) = u {
        v.attrs.push((s("units"), u));
    }
}

/// Drop the sun pulses in [t0, t1).
fn drop_pulses(d: &mut L1Day, t0: i64, t1: i64) {
    d.sun_epoch.retain(|&t| t < t0 || t >= t1);
}

/// What a physically consistent change of the day needs: the simulator's truth.
#[derive(Clone)]
pub struct Truth {
    /// True offsets per sample of the day (nT).
    pub offsets: Vec<[f32; 3]>,
    /// The sensor model of each range (0 low, 1 high), as the prior gives it.
    pub params: [fgmcal::sensor::CalParams; 2],
}

/// Every case. `day` is the bad day's good data (its file `good`), `prior` the
/// archive's prior calibration text, `truth` the simulator's truth of the day.
pub fn cases(day: &L1Day, good: &Path, prior: &str, truth: &Truth) -> Vec<Case> {
    let mut v: Vec<Case> = Vec::new();
    let goods = {
        let tmp = std::env::temp_dir().join(format!(
            "fgmcal-corpus-good-{}-{:?}.cdf",
            std::process::id(),
            std::thread::current().id()
        ));
        FileModel::from_day(day).write_cdf(&tmp);
        let cdf = std::fs::read(&tmp).unwrap();
        let _ = std::fs::remove_file(&tmp);
        Goods {
            nc: std::fs::read(good).unwrap(),
            cdf,
        }
    };
    let t0 = fgmcal::time::Tt2000::from_date(day.date).unwrap().0;

    // Control: the same day through this independent writer is accepted.
    v.push(day_case("control/rewritten", day, Expect::Accepted, |_| {}));

    // --- Container: truncated, empty, not HDF5, HDF5 but not NetCDF-4.
    let len = std::fs::metadata(good).unwrap().len() as usize;
    // Cut at a share of the file's own length (the CDF form is shorter), or at a size.
    let at = |k: usize, n: usize| [n / 2, n - 1, n / 10, 4096, 100, 20, 8][k].min(n);
    for k in 0..7 {
        v.push(bytes_case(
            format!("container/truncated-{}", at(k, len)),
            &goods,
            rej("truncated", "(file)"),
            move |b| b[..at(k, b.len())].to_vec(),
        ));
    }
    v.push(bytes_case(
        "container/zero-length",
        &goods,
        rej("truncated", "(file)"),
        |_| Vec::new(),
    ));
    v.push(bytes_case(
        "container/text",
        &goods,
        rej("not_hdf5", "(file)"),
        |_| b"epoch,b1,b2,b3\n0,1,2,3\n".to_vec(),
    ));
    v.push(bytes_case(
        "container/random-bytes",
        &goods,
        rej("not_hdf5", "(file)"),
        |b| {
            let mut x = 0x2545_f491_4f6c_dd1du64;
            (0..b.len().min(50_000))
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    (x >> 24) as u8
                })
                .collect()
        },
    ));
    // A CDF magic number and nothing of a CDF after it.
    v.push(bytes_case(
        "container/cdf-file",
        &goods,
        rej("unreadable", "(file)"),
        |_| {
            let mut b = vec![0xCD, 0xF3, 0x00, 0x01, 0x00, 0x00, 0xFF, 0xFF];
            b.resize(4096, 0);
            b
        },
    ));
    v.push(case(
        "container/netcdf3-classic",
        Place::BadDay,
        rej("not_hdf5", "(file)"),
        Box::new(|p| {
            let _ = std::fs::remove_file(p);
            let mut f = netcdf::create_with(p, netcdf::Options::CLASSIC).unwrap();
            f.add_dimension("time", 1).unwrap();
            f.close().unwrap();
        }),
    ));
    // HDF5 written with the hdf5 library directly: no NetCDF dimension scales.
    v.push(case(
        "container/hdf5-empty",
        Place::BadDay,
        rej("missing_attribute", "spacecraft"),
        Box::new(|p| {
            let _ = std::fs::remove_file(p);
            hdf5::File::create(p).unwrap();
        }),
    ));
    {
        let d = day.clone();
        v.push(case(
            "container/hdf5-plain-datasets",
            Place::BadDay,
            rej("missing_dimension", "time"),
            Box::new(move |p| write_plain_hdf5(p, &d)),
        ));
    }
    // A deflated chunk with its bytes scrambled: the container is whole, the data not.
    v.push(bytes_case(
        "container/corrupt-chunk",
        &goods,
        rej("unreadable", "b_123"),
        scramble_middle,
    ));

    // --- Missing variables, each of them.
    for name in [
        "epoch",
        "b_123",
        "range",
        "hk_epoch",
        "temp_sensor",
        "temp_electronics",
        "sun_epoch",
        "state_epoch",
        "pos_gse",
        "spin_axis_gse",
    ] {
        v.push(model_case(
            format!("variable/missing-{name}"),
            day,
            rej("missing_variable", name),
            move |m| m.drop_var(name),
        ));
    }
    // --- Mistyped variables.
    for (name, to) in [
        ("epoch", "f64"),
        ("epoch", "i32"),
        ("b_123", "f64"),
        ("range", "i32"),
        ("hk_epoch", "f64"),
        ("temp_sensor", "f64"),
        ("temp_electronics", "i32"),
        ("sun_epoch", "f64"),
        ("pos_gse", "f32"),
        ("spin_axis_gse", "f32"),
    ] {
        v.push(model_case(
            format!("variable/type-{name}-{to}"),
            day,
            rej("variable_type", name),
            move |m| retype(m, name, to),
        ));
    }
    // --- Wrong rank or size.
    for name in ["b_123", "pos_gse", "spin_axis_gse"] {
        v.push(model_case(
            format!("variable/rank1-{name}"),
            day,
            rej("variable_dims", name),
            move |m| first_comp(m, name),
        ));
    }
    v.push(model_case(
        "variable/rank2-epoch",
        day,
        rej("variable_dims", "epoch"),
        |m| {
            let v = m.var_mut("epoch");
            v.dims.push(s("comp"));
            let Data::I64(x) = &v.data else {
                unreachable!()
            };
            v.data = Data::I64(x.iter().flat_map(|&t| [t, t, t]).collect());
        },
    ));
    v.push(model_case(
        "variable/dims-swapped-b_123",
        day,
        rej("variable_dims", "b_123"),
        |m| {
            m.var_mut("b_123").dims = vec![s("comp"), s("time")];
        },
    ));
    v.push(model_case(
        "variable/comp-of-4",
        day,
        rej("variable_dims", "comp"),
        |m| {
            m.set_dim("comp", 4);
            for name in ["b_123", "pos_gse", "spin_axis_gse"] {
                let v = m.var_mut(name);
                v.data = match &v.data {
                    Data::F32(x) => {
                        Data::F32(x.chunks(3).flat_map(|c| [c[0], c[1], c[2], 0.0]).collect())
                    }
                    Data::F64(x) => {
                        Data::F64(x.chunks(3).flat_map(|c| [c[0], c[1], c[2], 0.0]).collect())
                    }
                    o => o.clone(),
                };
            }
        },
    ));
    v.push(model_case(
        "variable/other-dim-name",
        day,
        rej("variable_dims", "temp_sensor"),
        |m| {
            let n = m.dims.iter().find(|d| d.0 == "hk_time").unwrap().1;
            m.dims.push((s("hk_time2"), n, false));
            m.var_mut("temp_sensor").dims = vec![s("hk_time2")];
        },
    ));
    v.push(model_case(
        "variable/missing-dimension-comp",
        day,
        rej("missing_dimension", "comp"),
        |m| {
            m.dims.retain(|d| d.0 != "comp");
            m.dims.push((s("xyz"), 3, false));
            for name in ["b_123", "pos_gse", "spin_axis_gse"] {
                m.var_mut(name).dims[1] = s("xyz");
            }
        },
    ));
    // --- Units.
    v.push(model_case(
        "units/pos_gse-in-m",
        day,
        rej("units", "pos_gse"),
        |m| set_units(m, "pos_gse", Some(AttrV::Str(s("m")))),
    ));
    v.push(model_case(
        "units/temp_sensor-in-K",
        day,
        rej("units", "temp_sensor"),
        |m| set_units(m, "temp_sensor", Some(AttrV::Str(s("K")))),
    ));
    v.push(model_case(
        "units/epoch-missing",
        day,
        rej("units", "epoch"),
        |m| set_units(m, "epoch", None),
    ));
    v.push(model_case(
        "units/b_123-numeric",
        day,
        rej("units", "b_123"),
        |m| set_units(m, "b_123", Some(AttrV::F64(1.0))),
    ));

    // --- Global attributes: missing, wrong type, disagreeing with the name.
    for a in [
        "spacecraft",
        "instrument",
        "data_level",
        "data_version",
        "sensor1_azimuth_deg",
        "source",
    ] {
        v.push(model_case(
            format!("attribute/missing-{a}"),
            day,
            rej("missing_attribute", a),
            move |m| m.drop_global(a),
        ));
    }
    for (a, val, tag) in [
        ("sensor1_azimuth_deg", AttrV::F32(12.5), "f32"),
        ("sensor1_azimuth_deg", AttrV::Str(s("12.5")), "string"),
        ("sensor1_azimuth_deg", AttrV::I32(12), "int"),
        (
            "sensor1_azimuth_deg",
            AttrV::F64s(vec![12.5, 13.0]),
            "array",
        ),
        ("spacecraft", AttrV::I32(1), "int"),
        ("data_version", AttrV::F64(1.0), "double"),
        ("source", AttrV::F32(0.0), "float"),
    ] {
        v.push(model_case(
            format!("attribute/type-{a}-{tag}"),
            day,
            rej("attribute_type", a),
            move |m| m.set_global(a, val.clone()),
        ));
    }
    for (a, val) in [
        ("spacecraft", "mms2"),
        ("instrument", "dfg"),
        ("data_version", "1.0.1"),
        ("data_level", "l2"),
        ("spacecraft", ""),
    ] {
        v.push(model_case(
            format!("attribute/mismatch-{a}-{val}"),
            day,
            rej("attribute_mismatch", a),
            move |m| m.set_global(a, AttrV::Str(s(val))),
        ));
    }
    v.push(model_case(
        "attribute/azimuth-nan",
        day,
        rej("nan", "sensor1_azimuth_deg"),
        |m| m.set_global("sensor1_azimuth_deg", AttrV::F64(f64::NAN)),
    ));

    // --- Time order.
    v.push(day_case(
        "time/epoch-swapped",
        day,
        rej("not_increasing", "epoch"),
        |d| d.epoch.swap(100, 101),
    ));
    v.push(day_case(
        "time/epoch-duplicate",
        day,
        rej("not_increasing", "epoch"),
        |d| d.epoch[2000] = d.epoch[1999],
    ));
    v.push(day_case(
        "time/epoch-reversed",
        day,
        rej("not_increasing", "epoch"),
        |d| d.epoch.reverse(),
    ));
    v.push(day_case(
        "time/hk-duplicate",
        day,
        rej("not_increasing", "hk_epoch"),
        |d| d.hk_epoch[5] = d.hk_epoch[4],
    ));
    v.push(day_case(
        "time/sun-swapped",
        day,
        rej("not_increasing", "sun_epoch"),
        |d| d.sun_epoch.swap(40, 41),
    ));
    v.push(day_case(
        "time/state-duplicate",
        day,
        rej("not_increasing", "state_epoch"),
        |d| d.state_epoch[10] = d.state_epoch[9],
    ));
    // --- Samples outside the day; time tags of another day.
    v.push(day_case(
        "time/last-sample-next-day",
        day,
        rej("outside_day", "epoch"),
        |d| *d.epoch.last_mut().unwrap() += DAY_NS,
    ));
    v.push(day_case(
        "time/first-sample-previous-day",
        day,
        rej("outside_day", "epoch"),
        |d| d.epoch[0] -= DAY_NS,
    ));
    v.push(day_case(
        "time/epoch-of-next-day",
        day,
        rej("outside_day", "epoch"),
        |d| d.epoch.iter_mut().for_each(|t| *t += DAY_NS),
    ));
    v.push(day_case(
        "time/epoch-of-2015",
        day,
        rej("outside_day", "epoch"),
        |d| d.epoch.iter_mut().for_each(|t| *t -= 300 * DAY_NS),
    ));
    for name in ["hk_epoch", "sun_epoch", "state_epoch"] {
        v.push(day_case(
            format!("time/{name}-of-another-day"),
            day,
            rej("outside_day", name),
            move |d| {
                let t = match name {
                    "hk_epoch" => &mut d.hk_epoch,
                    "sun_epoch" => &mut d.sun_epoch,
                    _ => &mut d.state_epoch,
                };
                t.iter_mut().for_each(|x| *x += 3 * DAY_NS);
            },
        ));
    }
    v.push(day_case(
        "time/epoch-fill",
        day,
        rej("fill_value", "epoch"),
        |d| d.epoch[7] = i64::MIN,
    ));
    v.push(day_case(
        "time/epoch-near-i64-max",
        day,
        rej("outside_day", "epoch"),
        |d| {
            let n = d.epoch.len() as i64;
            d.epoch
                .iter_mut()
                .enumerate()
                .for_each(|(i, t)| *t = i64::MAX - n + i as i64);
        },
    ));
    v.push(day_case(
        "time/all-series-near-i64-min",
        day,
        rej("outside_day", "epoch"),
        |d| {
            let c = &mut d.columns;
            for t in [
                &mut c.epoch,
                &mut c.hk_epoch,
                &mut c.sun_epoch,
                &mut c.state_epoch,
            ] {
                t.iter_mut()
                    .enumerate()
                    .for_each(|(i, x)| *x = i64::MIN + 1 + i as i64);
            }
        },
    ));

    // --- NaN and infinities in any series.
    v.push(day_case("nan/b_123", day, rej("nan", "b_123"), |d| {
        d.b_123[10][1] = f32::NAN
    }));
    v.push(day_case("nan/b_123-inf", day, rej("nan", "b_123"), |d| {
        d.b_123[11][0] = f32::INFINITY
    }));
    v.push(day_case(
        "nan/temp_sensor",
        day,
        rej("nan", "temp_sensor"),
        |d| d.temp_sensor[3] = f32::NAN,
    ));
    v.push(day_case(
        "nan/temp_electronics",
        day,
        rej("nan", "temp_electronics"),
        |d| d.temp_electronics[30] = f32::NAN,
    ));
    v.push(day_case("nan/pos_gse", day, rej("nan", "pos_gse"), |d| {
        d.pos_gse[7][2] = f64::NAN
    }));
    v.push(day_case(
        "nan/pos_gse-inf",
        day,
        rej("nan", "pos_gse"),
        |d| d.pos_gse[8][0] = f64::INFINITY,
    ));
    v.push(day_case(
        "nan/spin_axis_gse",
        day,
        rej("nan", "spin_axis_gse"),
        |d| d.spin_axis_gse[2][0] = f64::NAN,
    ));
    v.push(day_case(
        "nan/spin_axis_gse-inf",
        day,
        rej("nan", "spin_axis_gse"),
        |d| d.spin_axis_gse[3][1] = f64::NEG_INFINITY,
    ));
    // --- Fill values: errors outside b_123.
    v.push(day_case(
        "fill/temp_sensor",
        day,
        rej("fill_value", "temp_sensor"),
        |d| d.temp_sensor[9] = -1e31,
    ));
    v.push(day_case(
        "fill/temp_electronics",
        day,
        rej("fill_value", "temp_electronics"),
        |d| d.temp_electronics[9] = -1e31,
    ));
    v.push(day_case(
        "fill/pos_gse",
        day,
        rej("fill_value", "pos_gse"),
        |d| d.pos_gse[1][0] = -1e31,
    ));
    v.push(day_case(
        "fill/spin_axis_gse",
        day,
        rej("fill_value", "spin_axis_gse"),
        |d| d.spin_axis_gse[1] = [-1e31; 3],
    ));
    v.push(day_case(
        "fill/sun_epoch-first",
        day,
        rej("fill_value", "sun_epoch"),
        |d| d.sun_epoch[0] = i64::MIN,
    ));
    for name in ["hk_epoch", "sun_epoch", "state_epoch"] {
        v.push(day_case(
            format!("fill/{name}"),
            day,
            rej("fill_value", name),
            move |d| match name {
                "hk_epoch" => d.hk_epoch[4] = i64::MIN,
                "sun_epoch" => d.sun_epoch[4] = i64::MIN,
                _ => d.state_epoch[4] = i64::MIN,
            },
        ));
    }
    // In b_123 the fill value is legitimate: flagged, not an error.
    v.push(day_case(
        "fill/b_123-legitimate",
        day,
        Expect::Warned {
            rule: "filled_samples",
            variable: "b_123",
            flag: fgmcal::calibrate::flag::FILL,
        },
        |d| {
            for i in (5000..5100).step_by(3) {
                d.b_123[i] = [-1e31; 3];
            }
            d.b_123[9000][2] = -1e31;
        },
    ));
    // --- Range codes.
    for (i, code) in [(77usize, 2u8), (500, 255)] {
        v.push(day_case(
            format!("range/code-{code}"),
            day,
            rej("range_code", "range"),
            move |d| d.range[i] = code,
        ));
    }
    // --- Sun pulses.
    v.push(day_case(
        "sun/every-7s",
        day,
        rej("sun_pulse_spacing", "sun_epoch"),
        |d| {
            let (a, b) = (d.sun_epoch[0], *d.sun_epoch.last().unwrap());
            d.sun_epoch = (a..b).step_by(7 * NS as usize).collect();
        },
    ));
    v.push(day_case(
        "sun/every-30s",
        day,
        rej("sun_pulse_spacing", "sun_epoch"),
        |d| {
            let (a, b) = (d.sun_epoch[0], *d.sun_epoch.last().unwrap());
            d.sun_epoch = (a..b).step_by(30 * NS as usize).collect();
        },
    ));
    v.push(day_case(
        "sun/one-odd-spacing",
        day,
        rej("sun_pulse_spacing", "sun_epoch"),
        |d| d.sun_epoch.iter_mut().skip(300).for_each(|t| *t += 7 * NS),
    ));
    v.push(day_case(
        "sun/spurious-extra-pulse",
        day,
        rej("sun_pulse_spacing", "sun_epoch"),
        |d| {
            let m = (d.sun_epoch[1000] + d.sun_epoch[1001]) / 2;
            d.sun_epoch.insert(1001, m);
        },
    ));
    v.push(day_case(
        "sun/only-two-pulses",
        day,
        rej("sun_pulse_spacing", "sun_epoch"),
        |d| d.sun_epoch.truncate(2),
    ));
    v.push(day_case(
        "sun/empty",
        day,
        rej("empty_series", "sun_epoch"),
        |d| d.sun_epoch.clear(),
    ));
    v.push(day_case(
        "sun/spin-rate-jumps-out-of-limits",
        day,
        rej("sun_pulse_spacing", "sun_epoch"),
        move |d| spin_jump(d, t0 + 12 * 3600 * NS, 32.0),
    ));
    // Usable: a few missing pulses, an hour without pulses, a spin-rate step.
    let warn_sun = Expect::Warned {
        rule: "missing_sun_pulses",
        variable: "sun_epoch",
        flag: fgmcal::calibrate::flag::NO_SPIN_PHASE,
    };
    v.push(day_case("sun/two-missing", day, warn_sun.clone(), |d| {
        d.sun_epoch.drain(2000..2002);
    }));
    v.push(day_case(
        "sun/missing-for-an-hour",
        day,
        warn_sun,
        move |d| drop_pulses(d, t0 + 9 * 3600 * NS, t0 + 10 * 3600 * NS),
    ));
    {
        // The field turned with the new spin too, so the day stays consistent.
        let truth = truth.clone();
        // Its pulses no longer meet the next day's at midnight (that file spins on).
        v.push(day_case(
            "sun/spin-rate-jumps-within-limits",
            day,
            Expect::CrossFile {
                rule: "neighbour_mismatch",
                variable: "sun_epoch",
                flag: fgmcal::calibrate::flag::NO_SPIN_PHASE,
            },
            move |d| {
                let before = d.sun_epoch.clone();
                spin_jump(d, t0 + 12 * 3600 * NS, 22.5);
                respin(d, &before, &truth);
            },
        ));
    }
    // --- Spin axis.
    v.push(day_case(
        "axis/not-unit",
        day,
        rej("spin_axis_not_unit", "spin_axis_gse"),
        |d| d.spin_axis_gse[11] = [0.0, 0.1, 1.0],
    ));
    v.push(day_case(
        "axis/zero",
        day,
        rej("spin_axis_not_unit", "spin_axis_gse"),
        |d| d.spin_axis_gse[12] = [0.0; 3],
    ));
    v.push(day_case(
        "axis/scaled",
        day,
        rej("spin_axis_not_unit", "spin_axis_gse"),
        |d| {
            d.spin_axis_gse
                .iter_mut()
                .flatten()
                .for_each(|x| *x *= 1.01)
        },
    ));
    // --- Physical bounds.
    v.push(day_case(
        "bounds/temp_sensor-500C",
        day,
        rej("out_of_bounds", "temp_sensor"),
        |d| d.temp_sensor[20] = 500.0,
    ));
    v.push(day_case(
        "bounds/pos-inside-earth",
        day,
        rej("out_of_bounds", "pos_gse"),
        |d| d.pos_gse[20] = [100.0, 0.0, 0.0],
    ));
    v.push(day_case(
        "bounds/pos-in-metres",
        day,
        rej("out_of_bounds", "pos_gse"),
        |d| d.pos_gse.iter_mut().flatten().for_each(|x| *x *= 1000.0),
    ));
    // --- Empty and short series.
    v.push(day_case(
        "series/hk-empty",
        day,
        rej("empty_series", "hk_epoch"),
        |d| {
            d.hk_epoch.clear();
            d.temp_sensor.clear();
            d.temp_electronics.clear();
        },
    ));
    v.push(day_case(
        "series/state-empty",
        day,
        rej("empty_series", "state_epoch"),
        |d| {
            d.state_epoch.clear();
            d.pos_gse.clear();
            d.spin_axis_gse.clear();
        },
    ));
    v.push(day_case(
        "series/no-field-samples",
        day,
        Expect::Warned {
            rule: "no_samples",
            variable: "epoch",
            flag: 0,
        },
        |d| {
            d.epoch.clear();
            d.b_123.clear();
            d.range.clear();
        },
    ));
    v.push(day_case(
        "series/hk-ends-at-noon",
        day,
        Expect::Warned {
            rule: "aux_coverage",
            variable: "hk_epoch",
            flag: 0,
        },
        move |d| {
            let keep = d.hk_epoch.partition_point(|&t| t < t0 + 12 * 3600 * NS);
            d.hk_epoch.truncate(keep);
            d.temp_sensor.truncate(keep);
            d.temp_electronics.truncate(keep);
        },
    ));
    v.push(day_case(
        "series/state-ends-at-noon",
        day,
        Expect::Warned {
            rule: "aux_coverage",
            variable: "state_epoch",
            flag: fgmcal::calibrate::flag::NO_ATTITUDE,
        },
        move |d| {
            let keep = d.state_epoch.partition_point(|&t| t < t0 + 12 * 3600 * NS);
            d.state_epoch.truncate(keep);
            d.pos_gse.truncate(keep);
            d.spin_axis_gse.truncate(keep);
        },
    ));
    v.push(day_case(
        "series/hk-beyond-margin",
        day,
        Expect::Warned {
            rule: "aux_beyond_margin",
            variable: "hk_epoch",
            flag: 0,
        },
        |d| {
            // Three samples an hour into the next day.
            let last = *d.hk_epoch.last().unwrap();
            for k in 1..=3 {
                d.hk_epoch.push(last + 3600 * NS + k * 10 * NS);
                let c = &mut d.columns;
                c.temp_sensor.push(*c.temp_sensor.last().unwrap());
                c.temp_electronics.push(*c.temp_electronics.last().unwrap());
            }
        },
    ));
    v.push(day_case(
        "series/temperatures-stuck",
        day,
        Expect::Warned {
            rule: "stuck_values",
            variable: "temp_sensor",
            flag: 0,
        },
        |d| {
            let x = d.temp_sensor[d.temp_sensor.len() / 2];
            d.temp_sensor.iter_mut().for_each(|t| *t = x);
        },
    ));

    // --- Not L1 files of the layout: ignored, never fatal.
    let date = day.date.format("%Y%m%d").to_string();
    let dir = format!(
        "{}/{}/srvy/l1/{}",
        day.spacecraft,
        day.instrument,
        day.date.format("%Y/%m")
    );
    {
        let b = std::fs::read(good).unwrap();
        let c = goods.cdf.clone();
        let mut x = case(
            "archive/name-without-version",
            Place::Extra(format!(
                "{dir}/{}_{}_srvy_l1_{date}.nc",
                day.spacecraft, day.instrument
            )),
            Expect::Ignored,
            Box::new(move |p| std::fs::write(p, &b).unwrap()),
        );
        x.build_cdf = Some(Box::new(move |p| std::fs::write(p, &c).unwrap()));
        v.push(x);
        let b = std::fs::read(good).unwrap();
        let name = good.file_name().unwrap().to_string_lossy().into_owned();
        let c = goods.cdf.clone();
        let mut x = case(
            "archive/misplaced-l1-file",
            Place::Extra(format!("{}/{}/{name}", day.spacecraft, day.instrument)),
            Expect::Ignored,
            Box::new(move |p| std::fs::write(p, &b).unwrap()),
        );
        x.build_cdf = Some(Box::new(move |p| std::fs::write(p, &c).unwrap()));
        v.push(x);
        v.push(case(
            "archive/stray-text-file",
            Place::Extra(format!("{dir}/README.txt")),
            Expect::Ignored,
            Box::new(|p| std::fs::write(p, "notes").unwrap()),
        ));
    }

    // --- Prior calibration.
    v.push(prior_case("missing-high-rows", prior, "range", |p| {
        p.lines()
            .filter(|l| !l.contains(",high,"))
            .map(|l| format!("{l}\n"))
            .collect()
    }));
    v.push(prior_case("unknown-column", prior, "Q", |p| {
        let mut out = String::new();
        for l in p.lines() {
            if l.starts_with('#') {
                out += &format!("{l}\n");
            } else if l.starts_with("valid_from_utc") {
                out += &format!("{l},Q\n");
            } else {
                out += &format!("{l},1\n");
            }
        }
        out
    }));
    v.push(prior_case("duplicate-column", prior, "G1", |p| {
        let mut out = String::new();
        for l in p.lines() {
            if l.starts_with('#') {
                out += &format!("{l}\n");
            } else if l.starts_with("valid_from_utc") {
                out += &format!("{l},G1\n");
            } else {
                out += &format!("{l},1.5\n");
            }
        }
        out
    }));
    {
        // A Latin-1 degree sign in a header line: not UTF-8.
        let mut b = prior.as_bytes().to_vec();
        b.splice(2..2, [0xB0u8, b' ']);
        v.push(case(
            "prior/not-utf8",
            Place::Prior,
            Expect::PriorRejected {
                variable: "(prior)",
            },
            Box::new(move |p| std::fs::write(p, &b).unwrap()),
        ));
    }
    v.push(prior_case("gain-out-of-bounds", prior, "G2", |p| {
        replace_field(p, ",low,", 3, "1.9")
    }));
    v.push(prior_case("u3b-out-of-bounds", prior, "U3b", |p| {
        replace_field(p, ",high,", 10, "0.7")
    }));
    v.push(prior_case("value-nan", prior, "O1", |p| {
        replace_field(p, ",low,", 11, "NaN")
    }));
    v.push(prior_case("value-text", prior, "dTheta1", |p| {
        replace_field(p, ",low,", 5, "abc")
    }));
    v.push(prior_case("version-mismatch", prior, "version", |p| {
        p.replace("# version: 1.0.0", "# version: 1.0.1")
    }));
    v.push(prior_case("sc-mismatch", prior, "sc", |p| {
        p.replace("# sc: mms1", "# sc: mms2")
    }));
    v.push(prior_case("missing-header-key", prior, "inst", |p| {
        p.lines()
            .filter(|l| !l.starts_with("# inst:"))
            .map(|l| format!("{l}\n"))
            .collect()
    }));
    v.push(prior_case(
        "overlapping-rows",
        prior,
        "valid_from_utc",
        |p| {
            // A second low row from the same time: two calibrations at once.
            let low = p.lines().find(|l| l.contains(",low,")).unwrap().to_string();
            p.replacen(&format!("{low}\n"), &format!("{low}\n{low}\n"), 1)
        },
    ));
    v.push(prior_case("unsorted-rows", prior, "valid_from_utc", |p| {
        let low = p.lines().find(|l| l.contains(",low,")).unwrap().to_string();
        let later = low.replacen("2016-", "2017-", 1);
        p.replacen(&format!("{low}\n"), &format!("{later}\n{low}\n"), 1)
    }));
    v.push(prior_case("wrong-field-count", prior, "*", |p| {
        let low = p.lines().find(|l| l.contains(",low,")).unwrap().to_string();
        let short = low.rsplit_once(',').unwrap().0.to_string();
        p.replace(&low, &short)
    }));
    v.push(prior_case("empty", prior, "sc", |_| String::new()));
    v.push(prior_case("binary", prior, "#", |_| {
        "# \u{1}\u{2}\u{3}\n".into()
    }));
    for c in &mut v {
        if NETCDF_ONLY.contains(&c.name.as_str()) {
            c.build_cdf = None;
        }
    }
    v
}

/// `prior` with field `k` (0-based) of the first row containing `tag` set to `val`.
fn replace_field(prior: &str, tag: &str, k: usize, val: &str) -> String {
    let row = prior.lines().find(|l| l.contains(tag)).unwrap();
    let mut f: Vec<&str> = row.split(',').collect();
    f[k] = val;
    prior.replacen(row, &f.join(","), 1)
}

/// From `at` on, sun pulses every `period_s` (a spin-rate step).
fn spin_jump(d: &mut L1Day, at: i64, period_s: f64) {
    let k = d.sun_epoch.partition_point(|&t| t < at);
    let end = *d.sun_epoch.last().unwrap();
    d.sun_epoch.truncate(k);
    let mut t = *d.sun_epoch.last().unwrap();
    let step = (period_s * 1e9) as i64;
    while t + step <= end {
        t += step;
        d.sun_epoch.push(t);
    }
}

/// Spin phase from pulses (linear between them, L1 contract §3).
fn phase(pulses: &[i64], t: i64) -> Option<f64> {
    let k = pulses.partition_point(|&p| p <= t).checked_sub(1)?;
    let (a, b) = (pulses[k], *pulses.get(k + 1)?);
    Some(std::f64::consts::TAU * (t - a) as f64 / (b - a) as f64)
}

/// Re-measure b_123 as if the spacecraft had spun by the pulses it has now, not
/// by `before`: B_OMB turns by ψ_before − ψ_now about z; b = M·B_OMB + O.
fn respin(d: &mut L1Day, before: &[i64], truth: &Truth) {
    use fgmcal::sensor::mat_vec;
    let m = truth.params.map(|p| p.matrix());
    let minv = truth.params.map(|p| p.inverse_matrix().unwrap());
    for i in 0..d.epoch.len() {
        let t = d.epoch[i];
        let (Some(p0), Some(p1)) = (phase(before, t), phase(&d.sun_epoch, t)) else {
            continue;
        };
        let b = d.b_123[i];
        if b.iter().any(|&x| x <= -1e30) || (p0 - p1).abs() < 1e-12 {
            continue;
        }
        let r = usize::from(d.range[i] == 1);
        let o = truth.offsets[i].map(|x| x as f64);
        let omb = mat_vec(
            &minv[r],
            [b[0] as f64 - o[0], b[1] as f64 - o[1], b[2] as f64 - o[2]],
        );
        let (c, s) = ((p0 - p1).cos(), (p0 - p1).sin());
        let turned = [c * omb[0] - s * omb[1], s * omb[0] + c * omb[1], omb[2]];
        let out = mat_vec(&m[r], turned);
        d.b_123[i] = [
            (out[0] + o[0]) as f32,
            (out[1] + o[1]) as f32,
            (out[2] + o[2]) as f32,
        ];
    }
}

/// The day's datasets with the right names and types, written through the hdf5
/// library: no dimension scales, no NetCDF metadata.
fn write_plain_hdf5(p: &Path, d: &L1Day) {
    use hdf5::types::VarLenUnicode;
    let _ = std::fs::remove_file(p);
    let f = hdf5::File::create(p).unwrap();
    for (k, val) in [
        ("spacecraft", d.spacecraft.to_string()),
        ("instrument", d.instrument.to_string()),
        ("data_level", "l1".to_string()),
        ("data_version", d.version.to_string()),
        ("source", "plain hdf5".to_string()),
    ] {
        let v: VarLenUnicode = val.parse().unwrap();
        f.new_attr::<VarLenUnicode>()
            .create(k)
            .unwrap()
            .write_scalar(&v)
            .unwrap();
    }
    f.new_attr::<f64>()
        .create("sensor1_azimuth_deg")
        .unwrap()
        .write_scalar(&d.sensor1_azimuth_deg)
        .unwrap();
    let n = d.epoch.len();
    f.new_dataset_builder()
        .with_data(&d.epoch)
        .create("epoch")
        .unwrap();
    f.new_dataset_builder()
        .with_data(
            &ndarray::Array2::from_shape_vec((n, 3), d.b_123.as_flattened().to_vec()).unwrap(),
        )
        .create("b_123")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&d.range)
        .create("range")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&d.hk_epoch)
        .create("hk_epoch")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&d.temp_sensor)
        .create("temp_sensor")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&d.sun_epoch)
        .create("sun_epoch")
        .unwrap();
}

/// Scramble 64 bytes in the middle of the file (inside a deflated chunk of `b_123`
/// in these files), leaving the superblock and the metadata whole.
fn scramble_middle(mut b: Vec<u8>) -> Vec<u8> {
    let mid = b.len() / 2;
    for (i, x) in b[mid..mid + 64].iter_mut().enumerate() {
        *x = x.wrapping_mul(31).wrapping_add(i as u8) ^ 0xA5;
    }
    b
}
