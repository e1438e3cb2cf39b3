//! What the container readers (NetCDF-4 in `read_nc`, CDF in `read_cdf`) hand to
//! the validation: the columns and header of a day, and the collector of its
//! errors and warnings.

use super::error::{L1Error, L1Errors, L1Rule, L1Warning, WarnRule};
use crate::schema::VarSpec;
use std::path::Path;

pub(super) struct Ctx<'a> {
    pub(super) file: &'a Path,
    pub(super) errors: Vec<L1Error>,
    pub(super) warnings: Vec<L1Warning>,
}

impl Ctx<'_> {
    pub(super) fn err(&mut self, variable: &str, rule: L1Rule, detail: impl Into<String>) {
        self.errors.push(L1Error {
            file: self.file.to_path_buf(),
            variable: variable.to_string(),
            rule,
            detail: detail.into(),
        });
    }
    pub(super) fn warn(&mut self, variable: &str, rule: WarnRule, detail: impl Into<String>) {
        self.warnings.push(L1Warning {
            file: self.file.to_path_buf(),
            variable: variable.to_string(),
            rule,
            detail: detail.into(),
        });
    }
    pub(super) fn fatal(
        mut self,
        variable: &str,
        rule: L1Rule,
        detail: impl Into<String>,
    ) -> L1Errors {
        self.err(variable, rule, detail);
        L1Errors(self.errors)
    }
}

/// Which variables of a day are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Part {
    All,
    /// The aux series alone (hk, sun pulses, state), for a neighbouring day whose
    /// 10 min margins a span needs: its field samples lie outside the span.
    Aux,
}

/// Field series: the variables on the `time` dimension (epoch, b_123, range).
pub(super) fn is_field(spec: &VarSpec) -> bool {
    spec.dims.first().is_some_and(|d| d == "time")
}

/// The global attributes of a day as read (None where missing or mistyped:
/// already reported).
pub(super) struct Header {
    pub sc: Option<String>,
    pub inst: Option<String>,
    pub level: Option<String>,
    pub ver: Option<String>,
    pub source: Option<String>,
    pub alpha: f64,
}

pub(super) type Cols = std::collections::BTreeMap<String, Values>;

pub(super) enum Values {
    I64(Vec<i64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
}
