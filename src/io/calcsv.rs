//! Calibration-table CSV (L1 contract §4, OUTPUT contract §4), column set from
//! `schemas/prior_cal.json`. Parsing checks syntax, columns, bounds and row order.

use crate::schema;
use crate::sensor::CalParams;
use crate::table::{CalRow, CalTable};
use crate::time::Tt2000;
use crate::types::FieldRange;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What is wrong with a calibration CSV; `line` is 1-based, `column` a column name.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{file}: line {line}: {column}: {rule}: {detail}")]
pub struct CsvError {
    pub file: PathBuf,
    pub line: usize,
    pub column: String,
    pub rule: CsvRule,
    pub detail: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CsvRule {
    MissingHeaderKey,
    BadHeaderLine,
    MissingColumn,
    UnknownColumn,
    DuplicateColumn,
    WrongFieldCount,
    BadValue,
    OutOfBounds,
    Unsorted,
    MissingRows,
    SigmaPair,
    DataHash,
}

impl std::fmt::Display for CsvRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            CsvRule::MissingHeaderKey => "missing header key (add a '# key: value' line)",
            CsvRule::BadHeaderLine => "header line is not '# key: value'",
            CsvRule::MissingColumn => "missing column (the header row must list all 14 columns)",
            CsvRule::UnknownColumn => {
                "unknown column (only the 14 contract columns, and after them O1_sigma and \
                 O2_sigma, are allowed)"
            }
            CsvRule::DuplicateColumn => "a column appears twice (list each of the 14 once)",
            CsvRule::WrongFieldCount => "row has the wrong number of fields",
            CsvRule::BadValue => "value does not parse",
            CsvRule::OutOfBounds => "value out of physical bounds",
            CsvRule::Unsorted => "rows of a range must be in strictly increasing time order",
            CsvRule::MissingRows => "no rows for a range (both low and high are required)",
            CsvRule::SigmaPair => {
                "O1_sigma and O2_sigma come together: as columns, and in each row both \
                 values or both empty"
            }
            CsvRule::DataHash => {
                "the rows differ from the header's data_sha256: the table was changed after it \
                 was written (tables are never edited; restore it, or move it away so that a new \
                 version is written)"
            }
        };
        f.write_str(s)
    }
}

/// Header key of the SHA-256 of the rows section, written by `calstore`.
pub const DATA_HASH_KEY: &str = "data_sha256";

/// The rows section of a table's text: from the column row to the end.
pub fn rows_section(text: &str) -> &str {
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        let t = line.trim();
        if !t.is_empty() && !t.starts_with('#') {
            break;
        }
        at += line.len();
    }
    &text[at..]
}

/// SHA-256 (hex) of the rows section of `text`.
pub fn data_hash(text: &str) -> String {
    super::hash::sha256_hex(rows_section(text).as_bytes())
}

/// Parse a calibration table. `file` is only used in error messages. A
/// `data_sha256` header line, where present, must match the rows.
/// A header line `# key: value` as (key, value); `Some(None)` for a `#` line
/// without a colon; None for a line that is not a header line.
fn header_line(line: &str) -> Option<Option<(String, String)>> {
    let rest = line.trim().strip_prefix('#')?;
    Some(
        rest.split_once(':')
            .map(|(k, v)| (k.trim().to_string(), v.trim().to_string())),
    )
}

/// The header of a table file as (key, value) pairs, in order, without checking
/// the rows: what the catalogue and audit read of a table. Blank lines are
/// skipped; the header ends at the first line that is not a `#` line.
pub fn header(text: &str) -> Vec<(String, String)> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map_while(header_line)
        .flatten()
        .collect()
}

pub fn parse(file: &Path, text: &str) -> Result<CalTable, CsvError> {
    let table = parse_rows(file, text)?;
    if let Some(want) = table.header_value(DATA_HASH_KEY) {
        let got = data_hash(text);
        if got != want {
            let line = text
                .lines()
                .position(|l| l.trim_start_matches('#').trim().starts_with(DATA_HASH_KEY))
                .map_or(1, |i| i + 1);
            return Err(CsvError {
                file: file.to_path_buf(),
                line,
                column: DATA_HASH_KEY.into(),
                rule: CsvRule::DataHash,
                detail: format!("header {want}, rows {got}"),
            });
        }
    }
    Ok(table)
}

/// Builds the errors of one file.
struct At<'a>(&'a Path);

impl At<'_> {
    fn err(&self, line: usize, column: &str, rule: CsvRule, detail: String) -> CsvError {
        CsvError {
            file: self.0.to_path_buf(),
            line,
            column: column.to_string(),
            rule,
            detail,
        }
    }
}

/// Where each column of the schema is in a file: the required ones, and the σ pair.
struct ColumnIndex {
    /// Fields of the header row.
    width: usize,
    idx: Vec<usize>,
    sigma: Option<[usize; 2]>,
}

fn parse_rows(file: &Path, text: &str) -> Result<CalTable, CsvError> {
    let at = At(file);
    let mut table = CalTable::default();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let (hn, cols) = parse_header(&at, &mut table, &mut lines)?;
    let ix = column_index(&at, hn, &cols)?;
    for (n, line) in lines {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let row = parse_row(&at, &ix, n, t)?;
        let (range, valid_from) = (row.range, row.valid_from);
        if let Some(prev) = table.rows_of(range).last() {
            if prev.valid_from >= valid_from {
                return Err(at.err(
                    n,
                    "valid_from_utc",
                    CsvRule::Unsorted,
                    format!(
                        "{} row at {valid_from} does not follow {}",
                        range.as_str(),
                        prev.valid_from
                    ),
                ));
            }
        }
        table.rows.push(row);
    }
    for r in [FieldRange::Low, FieldRange::High] {
        if table.rows_of(r).next().is_none() {
            return Err(at.err(
                hn,
                "range",
                CsvRule::MissingRows,
                format!("no '{}' rows", r.as_str()),
            ));
        }
    }
    Ok(table)
}

/// The `# key: value` lines into `table`, then the header row: its line and columns.
fn parse_header<'t>(
    at: &At,
    table: &mut CalTable,
    lines: &mut impl Iterator<Item = (usize, &'t str)>,
) -> Result<(usize, Vec<String>), CsvError> {
    let spec = schema::cal_table();
    let err = |line: usize, column: &str, rule: CsvRule, detail: String| {
        at.err(line, column, rule, detail)
    };
    let mut header_row: Option<(usize, Vec<String>)> = None;
    for (n, line) in lines.by_ref() {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(kv) = header_line(t) {
            let kv = kv.ok_or_else(|| err(n, "#", CsvRule::BadHeaderLine, format!("'{t}'")))?;
            table.header.push(kv);
            continue;
        }
        header_row = Some((n, t.split(',').map(|c| c.trim().to_string()).collect()));
        break;
    }
    for key in &spec.header_required {
        if table.header_value(key).is_none() {
            return Err(err(
                1,
                key,
                CsvRule::MissingHeaderKey,
                format!("no '# {key}:' line"),
            ));
        }
    }
    header_row.ok_or_else(|| {
        err(
            1,
            "valid_from_utc",
            CsvRule::MissingColumn,
            "no header row".into(),
        )
    })
}

/// The header row's columns checked (known, once each) and indexed by the schema.
fn column_index(at: &At, hn: usize, cols: &[String]) -> Result<ColumnIndex, CsvError> {
    let spec = schema::cal_table();
    let err = |line: usize, column: &str, rule: CsvRule, detail: String| {
        at.err(line, column, rule, detail)
    };
    let known = |c: &str| {
        spec.columns
            .iter()
            .chain(&spec.optional_columns)
            .any(|s| s.name == c)
    };
    for (i, c) in cols.iter().enumerate() {
        if !known(c) {
            return Err(err(hn, c, CsvRule::UnknownColumn, format!("column '{c}'")));
        }
        // Two columns of one name: which one holds the value would be a guess.
        if cols[..i].contains(c) {
            return Err(err(
                hn,
                c,
                CsvRule::DuplicateColumn,
                format!("column '{c}' appears twice"),
            ));
        }
    }
    // Index of each schema column in this file.
    let mut idx = Vec::with_capacity(spec.columns.len());
    for s in &spec.columns {
        let i = cols.iter().position(|c| c == &s.name).ok_or_else(|| {
            err(
                hn,
                &s.name,
                CsvRule::MissingColumn,
                format!("header row lacks '{}'", s.name),
            )
        })?;
        idx.push(i);
    }
    // The σ columns (both or neither), found by name like every other.
    let opt: Vec<Option<usize>> = spec
        .optional_columns
        .iter()
        .map(|s| cols.iter().position(|c| c == &s.name))
        .collect();
    let sigma_idx = match opt.as_slice() {
        [Some(a), Some(b)] => Some([*a, *b]),
        [None, None] => None,
        _ => {
            return Err(err(
                hn,
                "O1_sigma",
                CsvRule::SigmaPair,
                "the header row has one of O1_sigma, O2_sigma without the other".into(),
            ))
        }
    };
    Ok(ColumnIndex {
        width: cols.len(),
        idx,
        sigma: sigma_idx,
    })
}

/// One data row (line `n`, trimmed text `t`).
fn parse_row(at: &At, ix: &ColumnIndex, n: usize, t: &str) -> Result<CalRow, CsvError> {
    let spec = schema::cal_table();
    let err = |line: usize, column: &str, rule: CsvRule, detail: String| {
        at.err(line, column, rule, detail)
    };
    let fields: Vec<&str> = t.split(',').map(str::trim).collect();
    if fields.len() != ix.width {
        return Err(err(
            n,
            "*",
            CsvRule::WrongFieldCount,
            format!("{} fields, header has {}", fields.len(), ix.width),
        ));
    }
    let idx = &ix.idx;
    let field = |k: usize| fields[idx[k]];
    let valid_from = Tt2000::parse_utc(field(0))
        .map_err(|e| err(n, "valid_from_utc", CsvRule::BadValue, e.to_string()))?;
    let range: FieldRange = field(1)
        .parse()
        .map_err(|e: String| err(n, "range", CsvRule::BadValue, e))?;
    let mut v = [0.0f64; 12];
    for (k, slot) in v.iter_mut().enumerate() {
        let s = &spec.columns[k + 2];
        let x: f64 = field(k + 2)
            .parse()
            .map_err(|_| err(n, &s.name, CsvRule::BadValue, format!("'{}'", field(k + 2))))?;
        let lo = s.min.unwrap_or(f64::NEG_INFINITY);
        let hi = s.max.unwrap_or(f64::INFINITY);
        if !x.is_finite() || x < lo || x > hi {
            return Err(err(
                n,
                &s.name,
                CsvRule::OutOfBounds,
                format!("{x} outside [{lo}, {hi}] {}", s.units),
            ));
        }
        *slot = x;
    }
    let params = CalParams {
        g: [v[0], v[1], v[2]],
        dtheta: [v[3], v[4]],
        dphi: [v[5], v[6]],
        u3: [v[7], v[8]],
        o: [v[9], v[10], v[11]],
    };
    let sigma = match ix.sigma {
        None => None,
        Some(si) => parse_sigma(at, n, &fields, si)?,
    };
    Ok(CalRow {
        valid_from,
        range,
        params,
        sigma,
    })
}

/// The σ pair of a row: both values or both empty.
fn parse_sigma(
    at: &At,
    n: usize,
    fields: &[&str],
    ix: [usize; 2],
) -> Result<Option<[f64; 2]>, CsvError> {
    let spec = schema::cal_table();
    let err = |line: usize, column: &str, rule: CsvRule, detail: String| {
        at.err(line, column, rule, detail)
    };
    let mut out = [0.0f64; 2];
    let mut empty = 0;
    for (k, (&i, slot)) in ix.iter().zip(out.iter_mut()).enumerate() {
        let s = &spec.optional_columns[k];
        let f = fields[i];
        if f.is_empty() {
            empty += 1;
            continue;
        }
        let x: f64 = f
            .parse()
            .map_err(|_| err(n, &s.name, CsvRule::BadValue, format!("'{f}'")))?;
        let (lo, hi) = (s.min.unwrap_or(0.0), s.max.unwrap_or(f64::INFINITY));
        if !x.is_finite() || x < lo || x > hi {
            return Err(err(
                n,
                &s.name,
                CsvRule::OutOfBounds,
                format!("{x} outside [{lo}, {hi}] {}", s.units),
            ));
        }
        *slot = x;
    }
    match empty {
        0 => Ok(Some(out)),
        2 => Ok(None),
        _ => Err(err(
            n,
            "O1_sigma",
            CsvRule::SigmaPair,
            "one of O1_sigma, O2_sigma is empty".into(),
        )),
    }
}

/// Read and parse a calibration CSV file.
pub fn read(path: &Path) -> Result<CalTable, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReadError::Io(path.to_path_buf(), e))?;
    Ok(parse(path, &text)?)
}

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    #[error(transparent)]
    Csv(#[from] CsvError),
}

/// SHA-256 of the rows of `table` that cover [t0, t1) ([`CalTable::covering`]), in
/// their CSV form: what a product of those times depends on.
pub fn rows_sha256(
    table: &CalTable,
    t0: Tt2000,
    t1: Tt2000,
) -> Result<String, crate::time::TimeError> {
    let text = format(&table.covering(t0, t1))?;
    Ok(super::hash::sha256_hex(text.as_bytes()))
}

/// The CSV text of a table: header lines, column row, rows low range first.
/// Numbers use the shortest form that reads back to the same f64. Where any row has
/// σ, the columns `O1_sigma,O2_sigma` follow `O3`, empty in the rows without.
pub fn format(table: &CalTable) -> Result<String, crate::time::TimeError> {
    let spec = schema::cal_table();
    let mut s = String::new();
    for (k, v) in &table.header {
        let _ = writeln!(s, "# {k}: {v}");
    }
    let with_sigma = table.rows.iter().any(|r| r.sigma.is_some());
    let mut names: Vec<&str> = spec.columns.iter().map(|c| c.name.as_str()).collect();
    if with_sigma {
        names.extend(spec.optional_columns.iter().map(|c| c.name.as_str()));
    }
    let _ = writeln!(s, "{}", names.join(","));
    for r in [FieldRange::Low, FieldRange::High] {
        for row in table.rows_of(r) {
            let p = &row.params;
            let _ = write!(s, "{},{}", row.valid_from.format_utc()?, r.as_str());
            for x in p.columns() {
                let _ = write!(s, ",{x}");
            }
            match (with_sigma, row.sigma) {
                (true, Some([a, b])) => {
                    let _ = write!(s, ",{a},{b}");
                }
                (true, None) => s.push_str(",,"),
                (false, _) => {}
            }
            s.push('\n');
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PRIOR: &str = "# sc: mms3\n# inst: afg\n# version: 1.0.0\n\
valid_from_utc,range,G1,G2,G3,dTheta1,dTheta2,dPhi1,dPhi2,U3a,U3b,O1,O2,O3\n\
2016-01-01T00:00:00Z,low,1.0012,0.9987,1.0003,0.012,-0.008,0.021,-0.015,0.0011,-0.0007,0.10,-0.20,-1.25\n\
2016-01-01T00:00:00Z,high,1.0020,0.9979,1.0010,0.015,-0.006,0.020,-0.013,0.0012,-0.0006,2.10,-1.40,-3.00\n";

    #[test]
    fn contract_example_parses_and_round_trips() {
        let t = parse(Path::new("x.csv"), PRIOR).unwrap();
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.header_value("sc"), Some("mms3"));
        assert_eq!(t.rows[1].params.o, [2.10, -1.40, -3.00]);
        let again = parse(Path::new("y.csv"), &format(&t).unwrap()).unwrap();
        assert_eq!(again, t);
    }

    #[test]
    fn bad_tables_name_line_column_and_rule() {
        let p = Path::new("p.csv");
        let case = |text: String, rule: CsvRule, col: &str| {
            let e = parse(p, &text).unwrap_err();
            assert_eq!((e.rule, e.column.as_str()), (rule, col), "{e}");
        };
        case(
            PRIOR.replace("# version: 1.0.0\n", ""),
            CsvRule::MissingHeaderKey,
            "version",
        );
        case(
            PRIOR
                .replace(",O3", ",O3,X9")
                .replace("-1.25\n", "-1.25,0\n")
                .replace("-3.00\n", "-3.00,0\n"),
            CsvRule::UnknownColumn,
            "X9",
        );
        case(PRIOR.replace(",U3b", ""), CsvRule::MissingColumn, "U3b");
        case(PRIOR.replace("1.0012", "7.5"), CsvRule::OutOfBounds, "G1");
        case(
            PRIOR.replace("0.012,", "nan,"),
            CsvRule::OutOfBounds,
            "dTheta1",
        );
        case(
            PRIOR.replace("2016-01-01T00:00:00Z,high", "2016-01-01T00:00:00Z,low"),
            CsvRule::Unsorted,
            "valid_from_utc",
        );
        let no_high: String = PRIOR
            .lines()
            .filter(|l| !l.contains(",high,"))
            .map(|l| format!("{l}\n"))
            .collect();
        case(no_high, CsvRule::MissingRows, "range");
        case(
            PRIOR.replace(",-1.25\n", "\n"),
            CsvRule::WrongFieldCount,
            "*",
        );
    }

    #[test]
    fn sigma_columns_are_found_by_name_and_round_trip() {
        let p = Path::new("s.csv");
        // A final table's σ after O3, empty on the high row (its O1, O2 are the prior's).
        let with = PRIOR
            .replace(",O3\n", ",O3,O1_sigma,O2_sigma\n")
            .replace("-1.25\n", "-1.25,0.0061,0.0072\n")
            .replace("-3.00\n", "-3.00,,\n");
        let t = parse(p, &with).unwrap();
        assert_eq!(t.rows[0].sigma, Some([0.0061, 0.0072]));
        assert_eq!(t.rows[1].sigma, None);
        let text = format(&t).unwrap();
        assert!(text.contains(",O3,O1_sigma,O2_sigma\n"), "{text}");
        assert_eq!(parse(p, &text).unwrap(), t);
        // Columns in another order are read by name.
        let swapped = with
            .replace("O1_sigma,O2_sigma", "O2_sigma,O1_sigma")
            .replace("0.0061,0.0072", "0.0072,0.0061");
        assert_eq!(parse(p, &swapped).unwrap(), t);
        // A table without them has none, and writes none.
        let prior = parse(p, PRIOR).unwrap();
        assert!(prior.rows.iter().all(|r| r.sigma.is_none()));
        assert!(!format(&prior).unwrap().contains("sigma"));
        let case = |text: String, rule: CsvRule, col: &str| {
            let e = parse(p, &text).unwrap_err();
            assert_eq!((e.rule, e.column.as_str()), (rule, col), "{e}");
        };
        case(
            with.replace(",O2_sigma\n", "\n")
                .replace(",0.0072\n", "\n")
                .replace(",,\n", ",\n"),
            CsvRule::SigmaPair,
            "O1_sigma",
        );
        case(
            with.replace("0.0061,0.0072", "0.0061,"),
            CsvRule::SigmaPair,
            "O1_sigma",
        );
        case(
            with.replace("0.0061,0.0072", "-0.0061,0.0072"),
            CsvRule::OutOfBounds,
            "O1_sigma",
        );
    }

    #[test]
    fn data_hash_finds_a_changed_row() {
        let p = Path::new("t.csv");
        let with = format!("# data_sha256: {}\n{PRIOR}", data_hash(PRIOR));
        parse(p, &with).unwrap();
        let e = parse(p, &with.replace("0.10,-0.20", "0.11,-0.20")).unwrap_err();
        assert_eq!(
            (e.rule, e.column.as_str(), e.line),
            (CsvRule::DataHash, "data_sha256", 1)
        );
        // The header may change (it is not hashed); a row may not.
        parse(p, &with.replace("# inst: afg", "# inst: afg ")).unwrap();
    }
}
