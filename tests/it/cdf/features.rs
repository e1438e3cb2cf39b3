//! Every CDF feature and data type: files written by cdflib, pycdfpp and the
//! hand writer of `tests/python/cdf_hand.py` (CDF 2.5/2.6, Huffman, adaptive
//! Huffman), read by fgmcal and compared with the reference reading of each
//! variable (cdflib; pycdfpp where cdflib cannot read the feature; the
//! writer's values for Huffman, which neither reads), record by record, byte
//! for byte.

use crate::support;

use fgmcal::io::cdf::{CdfFile, CdfValues};
use std::path::{Path, PathBuf};

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// Writes the feature files into a fresh directory and returns it with the manifest.
pub fn feature_files(tag: &str) -> (PathBuf, serde_json::Value) {
    let dir = std::env::temp_dir().join(format!("fgmcal-cdf-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/make_cdf_features.py");
    let out = support::spawn::command(support::python())
        .arg(&script)
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    (dir, m)
}

/// fgmcal's reading of one variable against the reference; an error message if they differ.
fn compare(f: &CdfFile, name: &str, want: &serde_json::Value) -> Result<(), String> {
    let v = f.variable(name).map_err(|e| e.to_string())?;
    let code = want["type"].as_i64().unwrap() as i32;
    if v.data_type.code() != code {
        return Err(format!("type {} (reference {code})", v.data_type));
    }
    let recs = want["records"].as_u64().unwrap();
    if v.num_records != recs {
        return Err(format!("{} records (reference {recs})", v.num_records));
    }
    if let Some(strings) = want["strings"].as_array() {
        let got = f.read_strings(name).map_err(|e| e.to_string())?;
        let want: Vec<String> = strings
            .iter()
            .map(|s| s.as_str().unwrap().trim_end().to_string())
            .collect();
        let got: Vec<String> = got.iter().map(|s| s.trim_end().to_string()).collect();
        if got != want {
            let i = (0..got.len().min(want.len()))
                .find(|&i| got[i] != want[i])
                .unwrap_or(got.len().min(want.len()));
            return Err(format!(
                "{} strings (reference {}); first difference at {i}: {:?} vs {:?}",
                got.len(),
                want.len(),
                got.get(i),
                want.get(i)
            ));
        }
        return Ok(());
    }
    let values = f.read_values(name).map_err(|e| e.to_string())?;
    let mut got = Vec::new();
    values.encode_le(&mut got);
    let want = unhex(want["hex"].as_str().unwrap());
    if got != want {
        let size = v.data_type.size() * v.values_per_record();
        let i = got
            .iter()
            .zip(&want)
            .position(|(a, b)| a != b)
            .unwrap_or(got.len().min(want.len()));
        return Err(format!(
            "{} bytes (reference {}); first difference in record {} ({})",
            got.len(),
            want.len(),
            i / size.max(1),
            show(&values, i / v.data_type.size())
        ));
    }
    Ok(())
}

fn show(v: &CdfValues, i: usize) -> String {
    format!("value {} = {}", i, v.format_elem(i))
}

#[test]
fn every_feature_and_type_reads_as_the_reference_reads_it() {
    let (dir, m) = feature_files("features");
    let mut failures = Vec::new();
    let mut n = 0;
    let mut by_reader: std::collections::BTreeMap<String, usize> = Default::default();
    for file in m.as_array().unwrap() {
        let fname = file["file"].as_str().unwrap();
        let feature = file["feature"].as_str().unwrap();
        // `fgmcal inspect` and the format sniffing of `fgmcal diff` take every file the
        // reader opens (CDF 2.5's 0000FFFF magic among them).
        let path = dir.join(fname);
        if fgmcal::io::inspect::kind(&path).ok() != Some(fgmcal::io::inspect::Kind::Cdf) {
            failures.push(format!("{fname} ({feature}): inspect does not see a CDF"));
        } else if let Err(e) = fgmcal::io::inspect::inspect(&path, 2) {
            failures.push(format!("{fname} ({feature}): inspect: {e}"));
        }
        let f = match CdfFile::open(&path) {
            Ok(f) => f,
            Err(e) => {
                failures.push(format!("{fname} ({feature}): cannot open: {e}"));
                continue;
            }
        };
        if f.info().md5 && !f.info().file_compressed {
            if let Err(e) = f.verify_checksum() {
                failures.push(format!("{fname}: checksum: {e}"));
            }
        }
        let vars = file["vars"].as_object().unwrap();
        assert!(!vars.is_empty(), "{fname}: no variables");
        let mut ok = 0;
        for (name, want) in vars {
            match compare(&f, name, want) {
                Ok(()) => {
                    ok += 1;
                    *by_reader
                        .entry(want["reader"].as_str().unwrap().to_string())
                        .or_default() += 1;
                }
                Err(e) => failures.push(format!("{fname} ({feature}): {name}: {e}")),
            }
        }
        println!(
            "{fname:28} {feature:50} {ok}/{} variables equal",
            vars.len()
        );
        n += ok;
    }
    println!("{n} (file, variable) pairs read exactly as the reference reads them: {by_reader:?}");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // 23 files; every data type in every feature where the writing tool allows it.
    assert!(n >= 350, "only {n} variables compared");
}
