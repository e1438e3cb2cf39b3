//! Reading records back: JSON text → checked against `schemas/provenance.json`
//! → `Record`. Every failure is a typed error naming the field; nothing here may
//! panic on any input (the parser is meant to be fuzzed).

use super::{ProvenanceError, Record};
use crate::schema::{self, ProvFieldSpec};
use serde_json::Value;
use std::path::Path;

/// Which of the two record forms of `schemas/provenance.json`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordForm {
    /// An L2pre or L2 daily product.
    Product,
    /// A dynamic-offset product.
    Offsets,
}

impl RecordForm {
    pub fn as_str(self) -> &'static str {
        match self {
            RecordForm::Product => "product",
            RecordForm::Offsets => "offsets",
        }
    }
}

fn type_of(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

struct Checker<'a> {
    schema_id: &'a str,
    /// The record's form, for messages.
    form: &'static str,
}

impl Checker<'_> {
    fn wrong(&self, field: &str, expected: &str, v: &Value) -> ProvenanceError {
        ProvenanceError::Type {
            field: field.to_string(),
            expected: expected.to_string(),
            found: type_of(v),
        }
    }

    fn rule(field: &str, rule: impl Into<String>) -> ProvenanceError {
        ProvenanceError::Rule {
            field: field.to_string(),
            rule: rule.into(),
        }
    }

    /// Check `v` against the schema's value type `kind`; `field` is its dotted name.
    fn value(&self, v: &Value, kind: &str, field: &str) -> Result<(), ProvenanceError> {
        if let Some(inner) = kind
            .strip_prefix("array<")
            .and_then(|k| k.strip_suffix('>'))
        {
            let a = v.as_array().ok_or_else(|| self.wrong(field, kind, v))?;
            for (i, x) in a.iter().enumerate() {
                self.value(x, inner, &format!("{field}[{i}]"))?;
            }
            return Ok(());
        }
        let text = || v.as_str().ok_or_else(|| self.wrong(field, kind, v));
        match kind {
            "string" => text().map(|_| ()),
            "uint" => v
                .as_u64()
                .map(|_| ())
                .ok_or_else(|| self.wrong(field, kind, v)),
            "int" => v
                .as_i64()
                .map(|_| ())
                .ok_or_else(|| self.wrong(field, kind, v)),
            "object" => v
                .as_object()
                .map(|_| ())
                .ok_or_else(|| self.wrong(field, kind, v)),
            "sha256" => {
                let s = text()?;
                if s.len() == 64
                    && s.bytes()
                        .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
                {
                    Ok(())
                } else {
                    Err(Self::rule(
                        field,
                        format!("`{}` is not 64 lowercase hex digits", short(s)),
                    ))
                }
            }
            "utc_seconds" => {
                let s = text()?;
                chrono::NaiveDateTime::parse_from_str(s, "%Y-%m-%dT%H:%M:%SZ")
                    .map(|_| ())
                    .map_err(|_| {
                        Self::rule(field, format!("`{}` is not YYYY-MM-DDTHH:MM:SSZ", short(s)))
                    })
            }
            "relative_path" => {
                let s = text()?;
                if s.is_empty()
                    || s.starts_with('/')
                    || s.contains('\0')
                    || s.split(['/', '\\']).any(|c| c == "..")
                {
                    Err(Self::rule(
                        field,
                        format!("`{}` is not a relative path inside an archive root (no leading '/', no '..')", short(s)),
                    ))
                } else {
                    Ok(())
                }
            }
            "schema_id" => {
                let s = text()?;
                if s == self.schema_id {
                    Ok(())
                } else {
                    Err(Self::rule(
                        field,
                        format!(
                            "record schema `{}` is not {}, the one this fgmcal reads",
                            short(s),
                            self.schema_id
                        ),
                    ))
                }
            }
            other => match schema::provenance().types.get(other) {
                Some(fields) => self.object(v, other, fields, field, None),
                // A type the schema names but does not define is a defect of the
                // compiled-in schema; tests/it/provenance/record.rs makes sure there is none.
                None => Err(Self::rule(
                    field,
                    format!("schema type {other} is undefined"),
                )),
            },
        }
    }

    /// Check an object's fields. `required` overrides the fields' own flags (the
    /// record's required set depends on its form).
    fn object(
        &self,
        v: &Value,
        kind: &str,
        fields: &[ProvFieldSpec],
        field: &str,
        required: Option<&[String]>,
    ) -> Result<(), ProvenanceError> {
        let o = v.as_object().ok_or_else(|| self.wrong(field, kind, v))?;
        let name = |f: &str| {
            if field.is_empty() {
                f.to_string()
            } else {
                format!("{field}.{f}")
            }
        };
        for f in fields {
            let req = match required {
                Some(r) => r.iter().any(|x| x == &f.name),
                None => f.required,
            };
            match o.get(&f.name) {
                Some(x) => self.value(x, &f.kind, &name(&f.name))?,
                None if req => {
                    return Err(ProvenanceError::Missing {
                        field: name(&f.name),
                        form: self.form,
                    })
                }
                None => {}
            }
        }
        Ok(())
    }
}

/// At most 40 characters of a value, for messages.
fn short(s: &str) -> String {
    let mut t: String = s.chars().take(40).collect();
    if t.len() < s.len() {
        t.push('…');
    }
    t
}

/// Parse and check a provenance record (either form). Never panics.
pub fn parse_record(text: &str) -> Result<Record, ProvenanceError> {
    // serde_json limits nesting depth, so hostile input cannot overflow the stack.
    let v: Value = serde_json::from_str(text).map_err(|e| ProvenanceError::Json {
        line: e.line(),
        column: e.column(),
        msg: e.to_string(),
    })?;
    let s = schema::provenance();
    let mut c = Checker {
        schema_id: &s.record_schema_id,
        form: RecordForm::Product.as_str(),
    };
    let o = v
        .as_object()
        .ok_or_else(|| c.wrong("(record)", "an object", &v))?;
    // The form is chosen by the field only it has; a record with neither is
    // reported against the product form, the common one.
    let form = s
        .forms
        .iter()
        .find(|f| o.contains_key(&f.selected_by))
        .or_else(|| s.forms.first())
        .ok_or_else(|| Checker::rule("(record)", "schemas/provenance.json defines no form"))?;
    if form.name == "offsets" {
        c.form = RecordForm::Offsets.as_str();
    }
    let fields = s
        .types
        .get("record")
        .ok_or_else(|| Checker::rule("(record)", "schemas/provenance.json lacks types.record"))?;
    c.object(&v, "record", fields, "", Some(&form.required))?;
    if c.form == "product"
        && o.get("tables")
            .and_then(Value::as_array)
            .is_some_and(|a| a.is_empty())
    {
        return Err(Checker::rule(
            "tables",
            "a product names at least one calibration table",
        ));
    }
    serde_json::from_value(v).map_err(|e| Checker::rule("(record)", e.to_string()))
}

/// The record embedded in a product or dynamic-offset product file.
pub fn read_record(path: &Path) -> Result<Record, ProvenanceError> {
    let text =
        crate::io::dataset::read_global_text(path, "fgmcal_provenance").ok_or_else(|| {
            ProvenanceError::NoRecord {
                path: path.to_path_buf(),
            }
        })?;
    parse_record(&text).map_err(|e| e.in_file(path))
}

/// A table's `parents` header value, `path sha256:<hex> path sha256:<hex> …`,
/// as (path, sha256) pairs.
pub fn table_parents(text: &str) -> Result<Vec<(String, String)>, ProvenanceError> {
    let c = Checker {
        schema_id: "",
        form: "table header",
    };
    let words: Vec<&str> = text.split_whitespace().collect();
    if !words.len().is_multiple_of(2) {
        return Err(Checker::rule(
            "parents",
            "expected pairs of `path sha256:<hex>` in the table header",
        ));
    }
    let mut out = Vec::new();
    for (i, w) in words.chunks(2).enumerate() {
        let field = format!("parents[{i}]");
        let sha = w[1].strip_prefix("sha256:").ok_or_else(|| {
            Checker::rule(
                &field,
                format!("`{}` does not start with sha256:", short(w[1])),
            )
        })?;
        c.value(&Value::String(w[0].to_string()), "relative_path", &field)?;
        c.value(&Value::String(sha.to_string()), "sha256", &field)?;
        out.push((w[0].to_string(), sha.to_string()));
    }
    Ok(out)
}
