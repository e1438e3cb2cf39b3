//! L2pre and L2 daily products: the calibrated arrays of a day become a
//! [`Product`] whose names, dims, types and ISTP attributes come from
//! `schemas/l2.json`. The writers in `io::dataset` turn it into files.

pub mod dynoff;
pub mod quicklook;

use crate::io::cdf::CdfValues;
use crate::io::dataset::{PData, PVar, Product};
use crate::schema::{self, ProductVarSpec};
use crate::types::{Instrument, Spacecraft, Version};
use chrono::{Datelike, NaiveDate};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Product level.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    L2pre,
    L2,
}

impl Level {
    pub fn as_str(self) -> &'static str {
        match self {
            Level::L2pre => "l2pre",
            Level::L2 => "l2",
        }
    }
}

/// The calibrated arrays of one day (moved into the product, never copied twice).
#[derive(Clone, Debug, Default)]
pub struct DayData {
    pub epoch: Vec<i64>,
    pub b_gse: Vec<[f32; 4]>,
    pub b_gsm: Vec<[f32; 4]>,
    pub b_dmpa: Vec<[f32; 4]>,
    pub b_bcs: Vec<[f32; 4]>,
    pub flag: Vec<u32>,
    pub hirange: Vec<u8>,
    pub bdeltahalf: Vec<f32>,
    pub stemp: Vec<f32>,
    pub etemp: Vec<f32>,
    pub mode: Vec<f32>,
    pub epoch_state: Vec<i64>,
    pub r_gse: Vec<[f32; 4]>,
    pub r_gsm: Vec<[f32; 4]>,
    pub rdeltahalf: Vec<f32>,
}

/// Who the product is and what made it.
#[derive(Clone, Debug)]
pub struct ProductId {
    pub spacecraft: Spacecraft,
    /// The instrument of an L2pre product; for L2 the instrument it was made from.
    pub instrument: Instrument,
    pub level: Level,
    pub date: NaiveDate,
    pub version: Version,
}

impl ProductId {
    /// `<sc>_<inst>` for L2pre, `<sc>_fgm` for L2.
    pub fn prefix(&self) -> String {
        match self.level {
            Level::L2pre => format!("{}_{}", self.spacecraft, self.instrument),
            Level::L2 => format!("{}_fgm", self.spacecraft),
        }
    }
    fn inst_dir(&self) -> &'static str {
        match self.level {
            Level::L2pre => self.instrument.as_str(),
            Level::L2 => "fgm",
        }
    }
    /// The file name up to its version: `<p>_srvy_<lvl>_<YYYYMMDD>`.
    pub fn stem(&self) -> String {
        format!(
            "{}_srvy_{}_{}",
            self.prefix(),
            self.level.as_str(),
            self.date.format("%Y%m%d")
        )
    }
    /// The file name without extension (the ISTP Logical_file_id).
    pub fn logical_file_id(&self) -> String {
        format!("{}_v{}", self.stem(), self.version)
    }
    /// `<out>/<sc>/<inst>/srvy/<lvl>/<YYYY>/<MM>/<name>.<ext>` (OUTPUT contract §1).
    pub fn path(&self, out: &Path, ext: &str) -> PathBuf {
        self.dir(out)
            .join(format!("{}.{ext}", self.logical_file_id()))
    }
    pub fn dir(&self, out: &Path) -> PathBuf {
        out.join(self.spacecraft.to_string())
            .join(self.inst_dir())
            .join("srvy")
            .join(self.level.as_str())
            .join(format!("{:04}", self.date.year()))
            .join(format!("{:02}", self.date.month()))
    }
}

/// Text the global attributes take from the run.
#[derive(Clone, Debug, Default)]
pub struct ProductMeta {
    /// `YYYYMMDD` of the generation (from SOURCE_DATE_EPOCH where set).
    pub generation_date: String,
    /// Parents as real MMS files list them: `NC>name`, `CSV>name`.
    pub parents: Vec<String>,
    /// More global attributes (the provenance record among them).
    pub extra: Vec<(String, String)>,
}

#[derive(Debug, thiserror::Error)]
pub enum ProductError {
    #[error("product {file}: schema variable {variable}: {detail}")]
    Schema {
        file: String,
        variable: String,
        detail: String,
    },
}

/// Bit meanings of the flag variable (its VAR_NOTES), from `schemas/l2.json`.
pub fn flag_notes() -> String {
    let bits: Vec<String> = schema::l2()
        .flag_bits
        .iter()
        .map(|b| format!("{}: {}", b.bit, b.meaning))
        .collect();
    format!(
        "0 = good; bit definitions: {}; other bits unused",
        bits.join(", ")
    )
}

fn substitute(template: &str, vars: &BTreeMap<&str, String>) -> String {
    let mut s = template.to_string();
    for (k, v) in vars {
        s = s.replace(&format!("{{{k}}}"), v);
    }
    s
}

/// An attribute value from the schema, typed: FILLVAL/VALIDMIN/VALIDMAX in the
/// variable's type, `{"type": T, "value": V}` explicit, other numbers float64.
fn attr_value(
    key: &str,
    v: &Value,
    var_kind: &str,
    subst: &dyn Fn(&str) -> String,
) -> Result<CdfValues, String> {
    if let Some(s) = v.as_str() {
        return Ok(CdfValues::text(&subst(s)));
    }
    if let Some(o) = v.as_object() {
        let t = o
            .get("type")
            .and_then(Value::as_str)
            .ok_or("typed attribute lacks 'type'")?;
        let val = o.get("value").ok_or("typed attribute lacks 'value'")?;
        return numbers(val, t);
    }
    let own = ["FILLVAL", "VALIDMIN", "VALIDMAX"].contains(&key);
    let t = if own {
        match var_kind {
            "tt2000" => "tt2000",
            "float32" => "float32",
            "float64" => "float64",
            "uint32" => "uint32",
            "uint8" => "uint8",
            "int64" => "int64",
            other => return Err(format!("no numeric type for {other}")),
        }
    } else {
        "float64"
    };
    numbers(v, t)
}

fn numbers(v: &Value, t: &str) -> Result<CdfValues, String> {
    let list: Vec<&Value> = match v.as_array() {
        Some(a) => a.iter().collect(),
        None => vec![v],
    };
    let f = |x: &Value| x.as_f64().ok_or_else(|| format!("{x} is not a number"));
    let i = |x: &Value| {
        x.as_i64()
            .or_else(|| x.as_u64().map(|u| u as i64))
            .ok_or_else(|| format!("{x} is not an integer"))
    };
    Ok(match t {
        "float32" => CdfValues::Real4(
            list.iter()
                .map(|x| f(x).map(|y| y as f32))
                .collect::<Result<_, _>>()?,
        ),
        "float64" => CdfValues::Real8(list.iter().map(|x| f(x)).collect::<Result<_, _>>()?),
        "tt2000" => CdfValues::TimeTt2000(list.iter().map(|x| i(x)).collect::<Result<_, _>>()?),
        "int64" => CdfValues::Int8(list.iter().map(|x| i(x)).collect::<Result<_, _>>()?),
        "int32" => CdfValues::Int4(
            list.iter()
                .map(|x| i(x).map(|y| y as i32))
                .collect::<Result<_, _>>()?,
        ),
        "uint32" => CdfValues::Uint4(
            list.iter()
                .map(|x| i(x).map(|y| y as u32))
                .collect::<Result<_, _>>()?,
        ),
        "uint8" => CdfValues::Uint1(
            list.iter()
                .map(|x| i(x).map(|y| y as u8))
                .collect::<Result<_, _>>()?,
        ),
        other => return Err(format!("unknown attribute type {other}")),
    })
}

/// Build the product of one day.
pub fn build(id: &ProductId, data: DayData, meta: &ProductMeta) -> Result<Product, ProductError> {
    let sch = schema::l2();
    let file = id.logical_file_id();
    let mut vars: BTreeMap<&str, String> = BTreeMap::new();
    let rate = if data.mode.iter().any(|&m| m > 12.0) {
        "8 or 16 S/s"
    } else {
        "8 S/s"
    };
    vars.insert("p", id.prefix());
    vars.insert("lvl", id.level.as_str().into());
    vars.insert("sc", id.spacecraft.to_string());
    vars.insert("inst", id.inst_dir().into());
    vars.insert("n", id.spacecraft.number().to_string());
    vars.insert("SC", format!("MMS{}", id.spacecraft.number()));
    vars.insert("INST", id.inst_dir().to_uppercase());
    vars.insert("rate", rate.into());
    vars.insert("version", id.version.to_string());
    vars.insert("YYYYMMDD", id.date.format("%Y%m%d").to_string());
    vars.insert("generation_date", meta.generation_date.clone());
    vars.insert(
        "level_text",
        match id.level {
            Level::L2pre => "Level2pre (preliminary calibration)".into(),
            Level::L2 => "Level2".into(),
        },
    );
    vars.insert(
        "text",
        "MMS fluxgate magnetometer survey data calibrated by fgmcal. Spin-plane offsets are \
determined per 15-minute interval by minimising the spin tone of |B| and, for L2, modelled \
against sensor temperature with separate adiabatic and eclipse branches."
            .into(),
    );
    vars.insert(
        "mods",
        "version X=1: first fgmcal release; Y is the calibration table version used; Z the processing revision."
            .into(),
    );
    vars.insert("flag_notes", flag_notes());
    let subst = |s: &str| substitute(s, &vars);

    let n = data.epoch.len();
    let ns = data.epoch_state.len();
    let mut p = Product::default();
    for d in &sch.dimensions {
        let len = match (d.role.as_deref(), d.length) {
            (Some("record"), _) => n,
            (Some("state_record"), _) => ns,
            (_, Some(l)) => l,
            _ => 0,
        };
        p.dims.push((d.name.clone(), len));
    }
    for (k, v) in &sch.global_attributes {
        let entries = match (k.as_str(), v.as_str()) {
            ("Parents", _) => meta.parents.iter().map(|x| CdfValues::text(x)).collect(),
            _ => vec![CdfValues::text(&subst(v))],
        };
        p.globals.push((k.clone(), entries));
    }
    for (k, v) in &meta.extra {
        p.globals.push((k.clone(), vec![CdfValues::text(v)]));
    }

    let mut data = data;
    for spec in &sch.variables {
        let name = subst(&spec.name);
        let err = |detail: String| ProductError::Schema {
            file: file.clone(),
            variable: name.clone(),
            detail,
        };
        let pdata = take(spec, &mut data).map_err(&err)?;
        let mut attrs = Vec::new();
        for (k, v) in &spec.attributes {
            attrs.push((
                k.clone(),
                attr_value(k, v, &spec.kind, &subst).map_err(&err)?,
            ));
        }
        let record_varying = spec.source.is_some();
        p.vars.push(PVar {
            name: name.clone(),
            dims: spec.dims.clone(),
            data: pdata,
            attrs,
            record_varying,
            str_width: spec.width.unwrap_or(0),
        });
    }
    Ok(p)
}

fn take(spec: &ProductVarSpec, d: &mut DayData) -> Result<PData, String> {
    use std::mem::take as t;
    let Some(src) = spec.source.as_deref() else {
        if spec.kind == "string" {
            return Ok(PData::Str(spec.values.clone()));
        }
        return Err("no source and no values".into());
    };
    let flat = |v: Vec<[f32; 4]>| PData::F32(v.into_flattened());
    let data = match src {
        "epoch" => PData::Tt2000(t(&mut d.epoch)),
        "b_gse" => flat(t(&mut d.b_gse)),
        "b_gsm" => flat(t(&mut d.b_gsm)),
        "b_dmpa" => flat(t(&mut d.b_dmpa)),
        "b_bcs" => flat(t(&mut d.b_bcs)),
        "flag" => PData::U32(t(&mut d.flag)),
        "hirange" => PData::U8(t(&mut d.hirange)),
        "bdeltahalf" => PData::F32(t(&mut d.bdeltahalf)),
        "stemp" => PData::F32(t(&mut d.stemp)),
        "etemp" => PData::F32(t(&mut d.etemp)),
        "mode" => PData::F32(t(&mut d.mode)),
        "epoch_state" => PData::Tt2000(t(&mut d.epoch_state)),
        "r_gse" => flat(t(&mut d.r_gse)),
        "r_gsm" => flat(t(&mut d.r_gsm)),
        "rdeltahalf" => PData::F32(t(&mut d.rdeltahalf)),
        other => return Err(format!("unknown source '{other}'")),
    };
    let want = spec.kind.as_str();
    if data.type_name() != want {
        return Err(format!(
            "schema says {want}, the data is {}",
            data.type_name()
        ));
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    #[test]
    fn schema_flag_bits_are_the_calibration_flags() {
        use crate::calibrate::flag;
        let want = [
            (2, flag::USER),
            (4, flag::SAT_B1),
            (5, flag::SAT_B2),
            (6, flag::SAT_B3),
            (7, flag::RANGE_CHANGE),
            (8, flag::FILL),
            (9, flag::NO_CALIBRATION),
            (10, flag::NO_SPIN_PHASE),
            (11, flag::NO_ATTITUDE),
            (12, flag::UNCERTAIN),
        ];
        let bits: Vec<(u32, u32)> = crate::schema::l2()
            .flag_bits
            .iter()
            .map(|b| (b.bit, 1u32 << b.bit))
            .collect();
        assert_eq!(bits, want.to_vec());
        let all = bits.iter().fold(0, |a, b| a | b.1);
        assert_eq!(all, flag::ALL);
    }
}
