//! The one support module of the tests (`tests/it`, `tests/e2e` and the binaries that
//! need a process of their own): a small valid L1 day built by hand (independent of
//! the simulator), a contract-following writer that can break one rule at a time,
//! temporary trees, and the submodules below.
#![allow(dead_code)]

pub mod prov;
pub mod sensor_model;
pub mod sim;
pub mod spawn;
pub mod truth;

use chrono::NaiveDate;
use fgmcal::l1::{L1Columns, L1Day};
use fgmcal::time::Tt2000;
use fgmcal::types::{Instrument, Spacecraft, Version};
use std::path::{Path, PathBuf};

/// The test venv's Python (made by `make test`, or FGMCAL_PYTHON); the tests
/// that run Python readers or writers cannot pass without it.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("FGMCAL_PYTHON") {
        return PathBuf::from(p);
    }
    let local = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        local.exists(),
        "no test Python: run 'make test' (it creates the venv) or set FGMCAL_PYTHON"
    );
    local
}

pub const DATE: (i32, u32, u32) = (2016, 7, 2);

/// A valid day: 2 h of 8 S/s data in low range, a constant field seen by a spinning
/// sensor, sun pulses every 20 s, hk every 10 s, state every 30 s, all covering the day.
pub fn good_day() -> L1Day {
    let date = NaiveDate::from_ymd_opt(DATE.0, DATE.1, DATE.2).unwrap();
    let t0 = Tt2000::from_date(date).unwrap().0;
    let t1 = Tt2000::from_date(date.succ_opt().unwrap()).unwrap().0;
    let ns = 1_000_000_000i64;
    let spin = 20 * ns;
    let margin = 300 * ns;
    let n = 2 * 3600 * 8;
    let start = t0 + 6 * 3600 * ns;
    let epoch: Vec<i64> = (0..n).map(|i| start + i as i64 * ns / 8).collect();
    let b_123 = epoch
        .iter()
        .map(|&t| {
            let phi = ((t - t0) % spin) as f64 / spin as f64 * std::f64::consts::TAU;
            [
                (20.0 * phi.cos()) as f32,
                (-20.0 * phi.sin()) as f32,
                5.0f32,
            ]
        })
        .collect();
    let hk_epoch: Vec<i64> = ((t0 - margin)..(t1 + margin))
        .step_by(10 * ns as usize)
        .collect();
    let sun_epoch: Vec<i64> = ((t0 - margin)..(t1 + margin))
        .step_by(spin as usize)
        .collect();
    let state_epoch: Vec<i64> = ((t0 - margin)..(t1 + margin))
        .step_by(30 * ns as usize)
        .collect();
    L1Day {
        spacecraft: Spacecraft::new(1).unwrap(),
        instrument: Instrument::Afg,
        date,
        version: Version(1, 0, 0),
        sensor1_azimuth_deg: 12.5,
        source: "fgmcal test fixture".into(),
        columns: L1Columns {
            range: vec![0; n],
            epoch,
            b_123,
            // Quantised readings that move (a value held for hours is a stuck sensor).
            temp_sensor: (0..hk_epoch.len())
                .map(|i| 10.0 + 0.1 * ((i / 6) % 5) as f32)
                .collect(),
            temp_electronics: (0..hk_epoch.len())
                .map(|i| 20.0 + 0.1 * ((i / 9) % 4) as f32)
                .collect(),
            hk_epoch,
            sun_epoch,
            pos_gse: state_epoch
                .iter()
                .map(|_| [-60000.0, 1000.0, 2000.0])
                .collect(),
            spin_axis_gse: state_epoch.iter().map(|_| [0.0, 0.0, 1.0]).collect(),
            state_epoch,
        },
    }
}

/// The days of July 2016 that `four_days` copies: three orbits and both tables.
pub const FOUR_DAYS: [u32; 4] = [1, 2, 3, 4];

/// A four-day subset of the committed archive under `root/l1`: one instrument.
pub fn four_days(root: &Path) -> PathBuf {
    let src = truth::testdata().join("l1");
    let l1 = root.join("l1");
    let rel = Path::new("mms1/afg/srvy/l1/2016/07");
    std::fs::create_dir_all(l1.join(rel)).unwrap();
    std::fs::create_dir_all(l1.join("mms1/afg/cal")).unwrap();
    for d in FOUR_DAYS {
        let n = format!("mms1_afg_srvy_l1_2016070{d}_v1.0.0.nc");
        std::fs::copy(src.join(rel).join(&n), l1.join(rel).join(&n)).unwrap();
    }
    let prior = "mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv";
    std::fs::copy(src.join(prior), l1.join(prior)).unwrap();
    l1
}

/// Every file under `dir` (links followed), sorted by path; nothing for a missing
/// directory. The one tree walk of the tests.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    walkdir::WalkDir::new(dir)
        .follow_links(true)
        .sort_by_file_name()
        .into_iter()
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_file())
        .map(walkdir::DirEntry::into_path)
        .collect()
}

/// The bytes of every file under `root` whose path relative to it passes `keep`,
/// by that relative path.
pub fn contents_under(
    root: &Path,
    keep: impl Fn(&Path) -> bool,
) -> std::collections::BTreeMap<PathBuf, Vec<u8>> {
    files_under(root)
        .into_iter()
        .filter_map(|p| {
            let rel = p.strip_prefix(root).ok()?.to_path_buf();
            keep(&rel).then(|| (rel, std::fs::read(&p).unwrap()))
        })
        .collect()
}

/// A fresh `fgmcal-test-{tag}-{pid}` under the temp dir. Test outputs are kept for
/// inspection after a run, so the ones left by earlier runs (whose process is gone)
/// are removed here, keeping /tmp from filling up over many runs.
pub fn tmpdir(tag: &str) -> PathBuf {
    let tmp = std::env::temp_dir();
    if let Ok(rd) = std::fs::read_dir(&tmp) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(pid) = name
                .strip_prefix("fgmcal-test-")
                .and_then(|r| r.rsplit('-').next())
                .and_then(|p| p.parse::<u32>().ok())
            else {
                continue;
            };
            if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    let d = tmp.join(format!("fgmcal-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// How to break the contract when writing.
#[derive(Default, Clone)]
pub struct Variant {
    pub drop_var: Option<&'static str>,
    /// Write this float32 variable as float64 instead.
    pub widen_var: Option<&'static str>,
    /// Give this variable other dims (the first dim only).
    pub flat_var: Option<&'static str>,
    pub units: Option<(&'static str, &'static str)>,
    pub drop_global: Option<&'static str>,
    /// Override a global string attribute.
    pub global_str: Option<(&'static str, &'static str)>,
    /// Write sensor1_azimuth_deg as float32.
    pub azimuth_f32: bool,
}

/// Write a day following the contract text, with the variant's one broken rule.
pub fn write_variant(path: &Path, d: &L1Day, v: &Variant) {
    let mut f = netcdf::create(path).unwrap();
    let globals: Vec<(&str, String)> = vec![
        ("spacecraft", d.spacecraft.to_string()),
        ("instrument", d.instrument.to_string()),
        ("data_level", "l1".into()),
        ("data_version", d.version.to_string()),
        ("source", d.source.clone()),
    ];
    for (k, val) in globals {
        if v.drop_global == Some(k) {
            continue;
        }
        let val = match v.global_str {
            Some((kk, vv)) if kk == k => vv.to_string(),
            _ => val,
        };
        f.add_attribute(k, val.as_str()).unwrap();
    }
    if v.drop_global != Some("sensor1_azimuth_deg") {
        if v.azimuth_f32 {
            f.add_attribute("sensor1_azimuth_deg", d.sensor1_azimuth_deg as f32)
                .unwrap();
        } else {
            f.add_attribute("sensor1_azimuth_deg", d.sensor1_azimuth_deg)
                .unwrap();
        }
    }
    f.add_unlimited_dimension("time").unwrap();
    f.add_dimension("hk_time", d.hk_epoch.len()).unwrap();
    f.add_dimension("sun_time", d.sun_epoch.len()).unwrap();
    f.add_dimension("state_time", d.state_epoch.len()).unwrap();
    f.add_dimension("comp", 3).unwrap();
    let units = |name: &str, default: &'static str| -> &'static str {
        match v.units {
            Some((n, u)) if n == name => u,
            _ => default,
        }
    };
    macro_rules! var {
        ($name:expr, $t:ty, $dims:expr, $data:expr, $unit:expr) => {{
            let name: &str = $name;
            if v.drop_var != Some(name) {
                let dims: Vec<&str> = if v.flat_var == Some(name) {
                    vec![$dims[0]]
                } else {
                    $dims.to_vec()
                };
                let data: Vec<$t> = $data;
                let n0 = if $dims.len() == 2 {
                    data.len() / 3
                } else {
                    data.len()
                };
                let data: Vec<$t> = if dims.len() == 1 && $dims.len() == 2 {
                    data.into_iter().step_by(3).collect()
                } else {
                    data
                };
                let ext: Vec<std::ops::Range<usize>> = if dims.len() == 2 {
                    vec![0..n0, 0..3]
                } else {
                    vec![0..n0]
                };
                // Chunked like a sensible producer (netCDF's default for an
                // unlimited 2-D variable is one record per chunk, which is slow).
                let c = n0.clamp(1, 4096);
                let chunk: Vec<usize> = if dims.len() == 2 { vec![c, 3] } else { vec![c] };
                if v.widen_var == Some(name) {
                    let mut var = f.add_variable::<f64>(name, &dims).unwrap();
                    var.set_chunking(&chunk).unwrap();
                    let u: &str = units(name, $unit);
                    if !u.is_empty() {
                        var.put_attribute("units", u).unwrap();
                    }
                    let w: Vec<f64> = data.iter().map(|x| *x as f64).collect();
                    if n0 > 0 {
                        var.put_values(&w, ext.as_slice()).unwrap();
                    }
                } else {
                    let mut var = f.add_variable::<$t>(name, &dims).unwrap();
                    var.set_chunking(&chunk).unwrap();
                    let u: &str = units(name, $unit);
                    if !u.is_empty() {
                        var.put_attribute("units", u).unwrap();
                    }
                    if n0 > 0 {
                        var.put_values(&data, ext.as_slice()).unwrap();
                    }
                }
            }
        }};
    }
    var!("epoch", i64, ["time"], d.epoch.clone(), "ns");
    var!(
        "b_123",
        f32,
        ["time", "comp"],
        d.b_123.as_flattened().to_vec(),
        "nT"
    );
    var!("range", u8, ["time"], d.range.clone(), "");
    var!("hk_epoch", i64, ["hk_time"], d.hk_epoch.clone(), "ns");
    var!(
        "temp_sensor",
        f32,
        ["hk_time"],
        d.temp_sensor.clone(),
        "degC"
    );
    var!(
        "temp_electronics",
        f32,
        ["hk_time"],
        d.temp_electronics.clone(),
        "degC"
    );
    var!("sun_epoch", i64, ["sun_time"], d.sun_epoch.clone(), "ns");
    var!(
        "state_epoch",
        i64,
        ["state_time"],
        d.state_epoch.clone(),
        "ns"
    );
    var!(
        "pos_gse",
        f64,
        ["state_time", "comp"],
        d.pos_gse.as_flattened().to_vec(),
        "km"
    );
    var!(
        "spin_axis_gse",
        f64,
        ["state_time", "comp"],
        d.spin_axis_gse.as_flattened().to_vec(),
        ""
    );
    f.close().unwrap();
}

pub const PRIOR: &str = "# sc: mms1\n# inst: afg\n# version: 1.0.0\n\
valid_from_utc,range,G1,G2,G3,dTheta1,dTheta2,dPhi1,dPhi2,U3a,U3b,O1,O2,O3\n\
2016-01-01T00:00:00Z,low,1.0012,0.9987,1.0003,0.012,-0.008,0.021,-0.015,0.0011,-0.0007,0.10,-0.20,-1.25\n\
2016-01-01T00:00:00Z,high,1.0020,0.9979,1.0010,0.015,-0.006,0.020,-0.013,0.0012,-0.0006,2.10,-1.40,-3.00\n";

/// A new version of one L1 day beside the old one: b_123 of sensors 1 and 2 moved
/// by 0.05 nT.
pub fn new_l1_version(l1: &Path, day: &str) {
    let dir = l1.join("mms1/afg/srvy/l1/2016/07");
    let old = dir.join(format!("mms1_afg_srvy_l1_{day}_v1.0.0.nc"));
    let new = dir.join(format!("mms1_afg_srvy_l1_{day}_v1.0.1.nc"));
    std::fs::copy(&old, &new).unwrap();
    let mut f = netcdf::append(&new).unwrap();
    f.add_attribute("data_version", "1.0.1").unwrap();
    let mut v = f.variable_mut("b_123").unwrap();
    let mut x: Vec<f32> = v.get_values(..).unwrap();
    for (i, b) in x.iter_mut().enumerate() {
        if i % 3 < 2 && b.is_finite() && b.abs() < 1e30 {
            *b += 0.05;
        }
    }
    let n = x.len() / 3;
    v.put_values(&x, [0..n, 0..3]).unwrap();
}
