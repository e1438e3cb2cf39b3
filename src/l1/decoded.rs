//! What the container readers (NetCDF-4 in `read_nc`, CDF in `read_cdf`) hand to
//! the validation: the columns and header of a day, and the collector of its
//! errors and warnings.

use super::error::{L1Error, L1Errors, L1Rule, L1Warning, WarnRule};
use crate::schema::{FileSchema, VarSpec};
use std::path::Path;

pub(super) struct Ctx<'a> {
    pub(super) file: &'a Path,
    pub(super) errors: Vec<L1Error>,
    pub(super) warnings: Vec<L1Warning>,
}

impl<'a> Ctx<'a> {
    /// A collector for `file`, empty.
    pub(super) fn new(file: &'a Path) -> Self {
        Ctx {
            file,
            errors: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// Variables `names` of the L1 schema in order, each read by `read`; the first
    /// one missing or unreadable fails the lot with the errors so far.
    pub(super) fn read_named(
        mut self,
        names: &[&str],
        mut read: impl FnMut(&mut Self, &FileSchema, &VarSpec) -> Option<Values>,
    ) -> Result<Vec<Values>, L1Errors> {
        let schema = crate::schema::l1();
        let mut out = Vec::with_capacity(names.len());
        for n in names {
            match schema.var(n).and_then(|spec| read(&mut self, schema, spec)) {
                Some(v) => out.push(v),
                None => {
                    if self.errors.is_empty() {
                        self.err(n, L1Rule::MissingVariable, "not in the schema");
                    }
                    return Err(L1Errors(self.errors));
                }
            }
        }
        Ok(out)
    }

    pub(super) fn err(&mut self, variable: &str, rule: L1Rule, detail: impl Into<String>) {
        self.errors.push(L1Error {
            file: self.file.to_path_buf(),
            variable: variable.to_string(),
            rule,
            detail: detail.into(),
        });
    }
    /// Variable `name`'s values cannot be read: error `e`.
    pub(super) fn unreadable(&mut self, name: &str, e: impl std::fmt::Display) {
        self.err(
            name,
            L1Rule::Unreadable,
            format!("values cannot be read: {e}"),
        );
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
