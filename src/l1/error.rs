//! Typed L1 errors and warnings. Each names the file, the variable and the rule,
//! and says how to fix the input.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;

/// The contract rule an input breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum L1Rule {
    NotHdf5,
    Truncated,
    Unreadable,
    BadFileName,
    MissingAttribute,
    AttributeType,
    AttributeMismatch,
    MissingDimension,
    MissingVariable,
    VariableType,
    VariableDims,
    Units,
    NotIncreasing,
    OutsideDay,
    NotANumber,
    FillValue,
    RangeCode,
    SunPulseSpacing,
    SpinAxisNotUnit,
    OutOfBounds,
    EmptySeries,
    Prior,
    /// One day and version in both encodings (contract §2a).
    AmbiguousVersion,
}

impl L1Rule {
    /// Stable identifier, used in `--json` and by the tests.
    pub fn id(self) -> &'static str {
        match self {
            L1Rule::NotHdf5 => "not_hdf5",
            L1Rule::Truncated => "truncated",
            L1Rule::Unreadable => "unreadable",
            L1Rule::BadFileName => "bad_file_name",
            L1Rule::MissingAttribute => "missing_attribute",
            L1Rule::AttributeType => "attribute_type",
            L1Rule::AttributeMismatch => "attribute_mismatch",
            L1Rule::MissingDimension => "missing_dimension",
            L1Rule::MissingVariable => "missing_variable",
            L1Rule::VariableType => "variable_type",
            L1Rule::VariableDims => "variable_dims",
            L1Rule::Units => "units",
            L1Rule::NotIncreasing => "not_increasing",
            L1Rule::OutsideDay => "outside_day",
            L1Rule::NotANumber => "nan",
            L1Rule::FillValue => "fill_value",
            L1Rule::RangeCode => "range_code",
            L1Rule::SunPulseSpacing => "sun_pulse_spacing",
            L1Rule::SpinAxisNotUnit => "spin_axis_not_unit",
            L1Rule::OutOfBounds => "out_of_bounds",
            L1Rule::EmptySeries => "empty_series",
            L1Rule::Prior => "prior_calibration",
            L1Rule::AmbiguousVersion => "ambiguous_version",
        }
    }

    /// What the producer should change.
    pub fn fix(self) -> &'static str {
        match self {
            L1Rule::NotHdf5 => "supply a NetCDF-4 (HDF5-based) or a CDF file",
            L1Rule::Truncated => {
                "the file is shorter than its HDF5 superblock or CDF header says; copy it again from the producer"
            }
            L1Rule::Unreadable => {
                "the file cannot be decoded; regenerate it as NetCDF-4 or CDF"
            }
            L1Rule::BadFileName => {
                "name it <sc>_<inst>_srvy_l1_<YYYYMMDD>_v<X>.<Y>.<Z>.nc (or .cdf)"
            }
            L1Rule::MissingAttribute => "add the global attribute (L1 contract §2)",
            L1Rule::AttributeType => "write the attribute with the type of L1 contract §2",
            L1Rule::AttributeMismatch => {
                "make the attribute agree with the file name and the contract"
            }
            L1Rule::MissingDimension => "define the dimension (L1 contract §2)",
            L1Rule::MissingVariable => "add the variable (L1 contract §2)",
            L1Rule::VariableType => "write the variable with the type of L1 contract §2",
            L1Rule::VariableDims => "give the variable the dimensions of L1 contract §2",
            L1Rule::Units => {
                "set the 'units' attribute (CDF: 'UNITS') to the contract's unit"
            }
            L1Rule::NotIncreasing => "sort the series and remove duplicate times",
            L1Rule::OutsideDay => "put only samples of the file's UTC day into the file",
            L1Rule::NotANumber => {
                "replace NaN: use the fill value -1e31 in b_123, drop the sample elsewhere"
            }
            L1Rule::FillValue => {
                "fill values are allowed only in b_123; drop or interpolate the sample"
            }
            L1Rule::RangeCode => "range must be 0 (low) or 1 (high)",
            L1Rule::SunPulseSpacing => {
                "sun pulses must be about one spin (~20 s) apart; check the sun-sensor processing"
            }
            L1Rule::SpinAxisNotUnit => "normalise spin_axis_gse to unit length",
            L1Rule::OutOfBounds => {
                "the value is outside physical bounds; check units and processing"
            }
            L1Rule::EmptySeries => "the series must hold samples covering the day",
            L1Rule::Prior => "correct the prior calibration CSV (L1 contract §4)",
            L1Rule::AmbiguousVersion => {
                "keep one encoding of the day, or give the one to use a higher version"
            }
        }
    }
}

// `--json` gives the stable id (not the variant's snake case: `nan`, not `not_a_number`).
impl Serialize for L1Rule {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.id())
    }
}

impl L1Rule {
    pub const ALL: [L1Rule; 23] = [
        L1Rule::NotHdf5,
        L1Rule::Truncated,
        L1Rule::Unreadable,
        L1Rule::BadFileName,
        L1Rule::MissingAttribute,
        L1Rule::AttributeType,
        L1Rule::AttributeMismatch,
        L1Rule::MissingDimension,
        L1Rule::MissingVariable,
        L1Rule::VariableType,
        L1Rule::VariableDims,
        L1Rule::Units,
        L1Rule::NotIncreasing,
        L1Rule::OutsideDay,
        L1Rule::NotANumber,
        L1Rule::FillValue,
        L1Rule::RangeCode,
        L1Rule::SunPulseSpacing,
        L1Rule::SpinAxisNotUnit,
        L1Rule::OutOfBounds,
        L1Rule::EmptySeries,
        L1Rule::Prior,
        L1Rule::AmbiguousVersion,
    ];
}

// Worker processes send their reports to the parent as JSON.
impl<'de> Deserialize<'de> for L1Rule {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let id = String::deserialize(d)?;
        L1Rule::ALL
            .into_iter()
            .find(|r| r.id() == id)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown L1 rule id {id:?}")))
    }
}

impl fmt::Display for L1Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.id())
    }
}

/// One broken rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[error("{}: {variable}: {rule}: {detail} (fix: {})", file.display(), rule.fix())]
pub struct L1Error {
    pub file: PathBuf,
    pub variable: String,
    pub rule: L1Rule,
    pub detail: String,
}

/// Every rule a file breaks (validation goes on past the first where it can).
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
pub struct L1Errors(pub Vec<L1Error>);

impl fmt::Display for L1Errors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl L1Errors {
    pub fn has(&self, variable: &str, rule: L1Rule) -> bool {
        self.0
            .iter()
            .any(|e| e.variable == variable && e.rule == rule)
    }
}

/// Usable input that the products will flag.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WarnRule {
    MissingSunPulses,
    AuxBeyondMargin,
    AuxCoverage,
    FilledSamples,
    StuckValues,
    NeighbourMismatch,
    NoSamples,
    IgnoredFile,
    SupersededVersion,
}

impl WarnRule {
    /// The rule's name, as in `--json` (snake_case).
    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default()
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct L1Warning {
    pub file: PathBuf,
    pub variable: String,
    pub rule: WarnRule,
    pub detail: String,
}

impl fmt::Display for L1Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {}: {}: {}",
            self.file.display(),
            self.variable,
            self.rule.name(),
            self.detail
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rule_ids_round_trip_through_json() {
        let mut ids: Vec<&str> = L1Rule::ALL.iter().map(|r| r.id()).collect();
        for r in L1Rule::ALL {
            let j = serde_json::to_string(&r).unwrap();
            assert_eq!(serde_json::from_str::<L1Rule>(&j).unwrap(), r);
        }
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), L1Rule::ALL.len());
        assert!(serde_json::from_str::<L1Rule>("\"no_such_rule\"").is_err());
    }
}
