//! The prior calibration (contract §4): its name, header and rows.

use super::archive::parse_prior_name;
use super::error::{L1Error, L1Rule};
use crate::io::calcsv;
use crate::table::CalTable;
use std::path::Path;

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
