//! The machine-readable schemas in `schemas/`, compiled into the binary.
//! They are the single source of truth for names, types, dims, units and attributes;
//! readers, validators and writers take them from here.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// Element type of a variable, as the schemas spell it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    Int64,
    Float32,
    Float64,
    Uint8,
    Uint32,
    Char,
}

impl DType {
    pub fn as_str(self) -> &'static str {
        match self {
            DType::Int64 => "int64",
            DType::Float32 => "float32",
            DType::Float64 => "float64",
            DType::Uint8 => "uint8",
            DType::Uint32 => "uint32",
            DType::Char => "char",
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
pub struct AttrSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    #[serde(default)]
    pub rule: String,
}

#[derive(Clone, Debug, Deserialize)]
pub struct DimSpec {
    pub name: String,
    #[serde(default)]
    pub unlimited: bool,
    pub length: Option<usize>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct VarSpec {
    pub name: String,
    pub dims: Vec<String>,
    #[serde(rename = "type")]
    pub dtype: DType,
    pub units: Option<String>,
    pub fill_value: Option<f64>,
    #[serde(default)]
    pub fill_attributes: Vec<String>,
    #[serde(default)]
    pub checks: Vec<String>,
    #[serde(default)]
    pub description: String,
    /// Extra attributes written as they are (truth and product schemas).
    #[serde(default)]
    pub attributes: BTreeMap<String, serde_json::Value>,
    /// Readers accept a file without this variable (one written before it existed).
    #[serde(default)]
    pub optional: bool,
}

#[derive(Clone, Debug, Deserialize)]
pub struct FileSchema {
    pub schema: String,
    pub version: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub global_attributes: Vec<AttrSpec>,
    #[serde(default)]
    pub dimensions: Vec<DimSpec>,
    pub variables: Vec<VarSpec>,
    #[serde(default)]
    pub limits: BTreeMap<String, serde_json::Value>,
    /// The same file as CDF (L1 contract §2a), where the schema allows it.
    #[serde(default)]
    pub cdf: Option<CdfEncoding>,
}

/// How a NetCDF-4 schema maps onto a CDF file: zVariables, records along the
/// time variable named in `time_attribute` instead of the first dimension.
#[derive(Clone, Debug, Deserialize)]
pub struct CdfEncoding {
    /// Schema type → the CDF types accepted for it (the first is written).
    pub types: BTreeMap<String, Vec<String>>,
    pub units_attribute: String,
    pub fill_attribute: String,
    pub time_attribute: String,
}

impl FileSchema {
    /// The time variable whose records a variable on dimension `dim` follows:
    /// the strictly increasing variable on `dim` alone.
    pub fn time_var(&self, dim: &str) -> Option<&VarSpec> {
        self.variables.iter().find(|v| {
            v.dims.len() == 1
                && v.dims[0] == dim
                && v.checks.iter().any(|c| c == "strictly_increasing")
        })
    }
    pub fn var(&self, name: &str) -> Option<&VarSpec> {
        self.variables.iter().find(|v| v.name == name)
    }
    pub fn dim(&self, name: &str) -> Option<&DimSpec> {
        self.dimensions.iter().find(|d| d.name == name)
    }
    /// A numeric limit; the schema tests make sure every one the code asks for exists.
    pub fn limit(&self, name: &str) -> f64 {
        self.limits
            .get(name)
            .and_then(|v| v.as_f64())
            .unwrap_or_else(|| panic!("schema {} lacks limit {name}", self.schema))
    }
}

#[derive(Clone, Debug, Deserialize)]
pub struct ColumnSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub min: Option<f64>,
    pub max: Option<f64>,
    #[serde(default)]
    pub units: String,
    #[serde(default)]
    pub rule: String,
}

#[derive(Clone, Debug, Deserialize)]
pub struct TableSchema {
    pub schema: String,
    pub version: String,
    pub header_required: Vec<String>,
    #[serde(default)]
    pub header_optional: Vec<String>,
    pub columns: Vec<ColumnSpec>,
    /// Columns a table may add after the last of `columns` (the σ of a final table).
    #[serde(default)]
    pub optional_columns: Vec<ColumnSpec>,
}

fn parse<T: for<'de> Deserialize<'de>>(name: &str, text: &str) -> T {
    // The schemas are compiled in and tested; a parse failure is a build defect.
    serde_json::from_str(text).unwrap_or_else(|e| panic!("schemas/{name} is invalid: {e}"))
}

/// A product variable: name template, dims, type, the data it takes, attributes.
#[derive(Clone, Debug, Deserialize)]
pub struct ProductVarSpec {
    pub name: String,
    pub dims: Vec<String>,
    #[serde(rename = "type")]
    pub kind: String,
    /// Which array of the producer fills it (record-varying variables).
    pub source: Option<String>,
    /// Fixed values (the label variables).
    #[serde(default)]
    pub values: Vec<String>,
    /// Character width in CDF (label variables).
    pub width: Option<usize>,
    #[serde(default)]
    pub attributes: serde_json::Map<String, serde_json::Value>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct ProductDimSpec {
    pub name: String,
    pub role: Option<String>,
    pub length: Option<usize>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct FlagBit {
    pub bit: u32,
    pub name: String,
    pub meaning: String,
}

#[derive(Clone, Debug, Deserialize)]
pub struct ProductSchema {
    pub schema: String,
    pub version: String,
    pub flag_bits: Vec<FlagBit>,
    pub dimensions: Vec<ProductDimSpec>,
    pub global_attributes: Vec<(String, String)>,
    pub variables: Vec<ProductVarSpec>,
}

/// A field of a record type of `schemas/provenance.json`.
#[derive(Clone, Debug, Deserialize)]
pub struct ProvFieldSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    /// Ignored for the record itself, whose required fields depend on its form.
    #[serde(default)]
    pub required: bool,
    #[serde(default)]
    pub rule: String,
}

#[derive(Clone, Debug, Deserialize)]
pub struct ProvForm {
    pub name: String,
    /// The field only this form has.
    pub selected_by: String,
    pub required: Vec<String>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct ProvenanceSchema {
    pub schema: String,
    pub version: String,
    pub record_schema_id: String,
    pub attribute: String,
    pub forms: Vec<ProvForm>,
    pub types: BTreeMap<String, Vec<ProvFieldSpec>>,
}

/// `pub fn $name() -> &'static $ty`: schemas/$file, parsed once.
macro_rules! schema_file {
    ($name:ident: $ty:ty = $file:literal) => {
        pub fn $name() -> &'static $ty {
            static S: OnceLock<$ty> = OnceLock::new();
            S.get_or_init(|| parse($file, include_str!(concat!("../schemas/", $file))))
        }
    };
}

schema_file!(provenance: ProvenanceSchema = "provenance.json");
schema_file!(l2: ProductSchema = "l2.json");
schema_file!(l1: FileSchema = "l1.json");
schema_file!(truth: FileSchema = "truth.json");
schema_file!(offsets: FileSchema = "offsets.json");
schema_file!(cal_table: TableSchema = "prior_cal.json");

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn schemas_parse_and_are_consistent() {
        for s in [l1(), truth(), offsets()] {
            for v in &s.variables {
                for d in &v.dims {
                    assert!(
                        s.dim(d).is_some(),
                        "{}: {} uses unknown dim {d}",
                        s.schema,
                        v.name
                    );
                }
            }
        }
        let p = l2();
        for v in &p.variables {
            for d in &v.dims {
                assert!(
                    p.dimensions.iter().any(|x| &x.name == d),
                    "{}: dim {d}",
                    v.name
                );
            }
        }
        let t = cal_table();
        assert_eq!(t.columns.len(), 14);
        let opt: Vec<&str> = t.optional_columns.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(opt, ["O1_sigma", "O2_sigma"]);
        for k in [
            "aux_margin_s",
            "fill_threshold",
            "nominal_spin_period_s",
            "spin_period_min_s",
            "spin_period_max_s",
            "missing_pulse_tolerance",
            "unit_vector_tolerance",
            "temperature_min_degC",
            "temperature_max_degC",
            "position_min_km",
            "position_max_km",
        ] {
            l1().limit(k);
        }
    }
}
