//! The simulator's truth files, a format like any other: the daily files
//! (`schemas/truth.json`, written with the schema-driven NetCDF writer, read back
//! by [`read_truth_day`]) and the umbra intervals of its events file. The simulator
//! writes them; tests and figures read them here, without the simulator.

use super::nc::{self, Attr, Column};
use super::IoError;
use crate::schema;
use crate::sensor::CalParams;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use std::path::{Path, PathBuf};

/// One truth day in memory, variable for variable as `schemas/truth.json`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TruthDay {
    pub spacecraft: String,
    pub instrument: String,
    pub date: String,
    pub seed: String,
    pub phase: String,
    pub epoch: Vec<i64>,
    pub b_dmpa: Vec<[f32; 3]>,
    pub offsets: Vec<[f32; 3]>,
    pub range: Vec<u8>,
    pub active: Vec<u8>,
    pub eclipse: Vec<u8>,
    pub sheath: Vec<u8>,
    pub invalid: Vec<u8>,
    pub hk_epoch: Vec<i64>,
    pub temp_sensor_true: Vec<f64>,
    pub dtemp_dt_true: Vec<f64>,
    pub temp_electronics_true: Vec<f64>,
    pub hk_eclipse: Vec<u8>,
    pub o12_low: Vec<[f64; 2]>,
    pub o12_adiabatic: Vec<[f64; 2]>,
    /// True G1 G2 G3 dTheta1 dTheta2 dPhi1 dPhi2 U3a U3b per hk time (empty in files
    /// of schema 1.1.0); see [`TruthDay::cal`].
    pub cal_low: Vec<[f64; 9]>,
    pub cal_high: Vec<[f64; 9]>,
}

impl TruthDay {
    fn column(&self, name: &str) -> Option<Column<'_>> {
        Some(match name {
            "epoch" => Column::I64(&self.epoch),
            "b_dmpa" => Column::F32(self.b_dmpa.as_flattened()),
            "offsets" => Column::F32(self.offsets.as_flattened()),
            "range" => Column::U8(&self.range),
            "active" => Column::U8(&self.active),
            "eclipse" => Column::U8(&self.eclipse),
            "sheath" => Column::U8(&self.sheath),
            "invalid" => Column::U8(&self.invalid),
            "hk_epoch" => Column::I64(&self.hk_epoch),
            "temp_sensor_true" => Column::F64(&self.temp_sensor_true),
            "dtemp_dt_true" => Column::F64(&self.dtemp_dt_true),
            "temp_electronics_true" => Column::F64(&self.temp_electronics_true),
            "hk_eclipse" => Column::U8(&self.hk_eclipse),
            "o12_low" => Column::F64(self.o12_low.as_flattened()),
            "o12_adiabatic" => Column::F64(self.o12_adiabatic.as_flattened()),
            "cal_low" => Column::F64(self.cal_low.as_flattened()),
            "cal_high" => Column::F64(self.cal_high.as_flattened()),
            _ => return None,
        })
    }

    /// The true sensor parameters of a range at hk sample `k` with the offsets `o`
    /// (None past the end or in a file without them).
    pub fn cal(&self, high: bool, k: usize, o: [f64; 3]) -> Option<CalParams> {
        let c = if high { &self.cal_high } else { &self.cal_low }.get(k)?;
        Some(CalParams {
            g: [c[0], c[1], c[2]],
            dtheta: [c[3], c[4]],
            dphi: [c[5], c[6]],
            u3: [c[7], c[8]],
            o,
        })
    }
}

/// `<truth>/<sc>/<inst>/<sc>_<inst>_truth_<YYYYMMDD>.nc`
pub fn truth_path(root: &Path, sc: Spacecraft, inst: Instrument, date: NaiveDate) -> PathBuf {
    root.join(sc.to_string())
        .join(inst.as_str())
        .join(format!("{sc}_{inst}_truth_{}.nc", date.format("%Y%m%d")))
}

/// `<truth>/<sc>/<inst>/<sc>_<inst>_truth_events.json`
pub fn events_path(root: &Path, sc: Spacecraft, inst: Instrument) -> PathBuf {
    root.join(sc.to_string())
        .join(inst.as_str())
        .join(format!("{sc}_{inst}_truth_events.json"))
}

pub fn write_truth_day(path: &Path, t: &TruthDay, deflate: Option<i32>) -> Result<(), IoError> {
    let globals = [
        ("spacecraft", Attr::Str(t.spacecraft.clone())),
        ("instrument", Attr::Str(t.instrument.clone())),
        ("date", Attr::Str(t.date.clone())),
        ("seed", Attr::Str(t.seed.clone())),
        ("phase", Attr::Str(t.phase.clone())),
    ];
    nc::write_file(path, schema::truth(), &globals, &|n| t.column(n), deflate)?;
    Ok(())
}

/// Read a daily truth file.
pub fn read_truth_day(path: &Path) -> Result<TruthDay, IoError> {
    let err = |detail: String| IoError::Read {
        path: path.to_path_buf(),
        detail,
    };
    let f = netcdf::open(path).map_err(|e| err(e.to_string()))?;
    let text = |k: &str| -> Result<String, IoError> {
        match f.attribute(k).map(|a| a.value()) {
            Some(Ok(netcdf::AttributeValue::Str(s))) => Ok(s),
            _ => Err(err(format!("global attribute {k} missing or not a string"))),
        }
    };
    macro_rules! get {
        ($t:ty, $name:expr) => {{
            let v = f
                .variable($name)
                .ok_or_else(|| err(format!("variable {} missing", $name)))?;
            v.get_values::<$t, _>(..)
                .map_err(|e| err(format!("variable {}: {e}", $name)))?
        }};
    }
    // A variable the schema marks optional may be missing (a file written before it).
    macro_rules! get_optional {
        ($t:ty, $name:expr) => {{
            let optional = schema::truth().var($name).is_some_and(|v| v.optional);
            if optional && f.variable($name).is_none() {
                Vec::new()
            } else {
                get!($t, $name)
            }
        }};
    }
    let nines = |v: Vec<f64>| {
        v.chunks_exact(9)
            .map(|c| std::array::from_fn(|i| c[i]))
            .collect()
    };
    let triples = |v: Vec<f32>| v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let pairs = |v: Vec<f64>| v.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    let t = TruthDay {
        spacecraft: text("spacecraft")?,
        instrument: text("instrument")?,
        date: text("date")?,
        seed: text("seed")?,
        phase: text("phase")?,
        epoch: get!(i64, "epoch"),
        b_dmpa: triples(get!(f32, "b_dmpa")),
        offsets: triples(get!(f32, "offsets")),
        range: get!(u8, "range"),
        active: get!(u8, "active"),
        eclipse: get!(u8, "eclipse"),
        sheath: get!(u8, "sheath"),
        invalid: get!(u8, "invalid"),
        hk_epoch: get!(i64, "hk_epoch"),
        temp_sensor_true: get!(f64, "temp_sensor_true"),
        dtemp_dt_true: get!(f64, "dtemp_dt_true"),
        temp_electronics_true: get!(f64, "temp_electronics_true"),
        hk_eclipse: get!(u8, "hk_eclipse"),
        o12_low: pairs(get!(f64, "o12_low")),
        o12_adiabatic: pairs(get!(f64, "o12_adiabatic")),
        cal_low: nines(get_optional!(f64, "cal_low")),
        cal_high: nines(get_optional!(f64, "cal_high")),
    };
    let n = t.epoch.len();
    let m = t.hk_epoch.len();
    if t.b_dmpa.len() != n || t.offsets.len() != n || t.range.len() != n || t.eclipse.len() != n {
        return Err(err("time variables differ in length".into()));
    }
    if t.temp_sensor_true.len() != m || t.o12_low.len() != m || t.o12_adiabatic.len() != m {
        return Err(err("hk variables differ in length".into()));
    }
    if t.cal_low.len() != t.cal_high.len() || !(t.cal_low.is_empty() || t.cal_low.len() == m) {
        return Err(err("cal_low/cal_high differ in length from hk_epoch".into()));
    }
    Ok(t)
}

/// The true umbra intervals `(start, end)` (TT2000 ns) of an events file
/// (`eclipses[].start_tt2000/end_tt2000`); the rest of the file is the simulator's.
pub fn read_eclipses(path: &Path) -> Result<Vec<(i64, i64)>, IoError> {
    #[derive(serde::Deserialize)]
    struct Span {
        start_tt2000: i64,
        end_tt2000: i64,
    }
    #[derive(serde::Deserialize)]
    struct Events {
        eclipses: Vec<Span>,
    }
    let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
    let ev: Events = serde_json::from_str(&text).map_err(|e| IoError::Read {
        path: path.to_path_buf(),
        detail: format!("events file: {e}"),
    })?;
    Ok(ev
        .eclipses
        .into_iter()
        .map(|s| (s.start_tt2000, s.end_tt2000))
        .collect())
}
