//! Inputs the fuzz targets (fuzz/) found, kept as regression tests: each runs
//! what its target runs, in process, and must end without a panic and in time.
//! Add a finding as `tests/fuzz_regressions/<target>/<name>`.

use fgmcal::io::cdf::{CdfFile, DataType, ReadLimits};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn inputs(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_regressions")
        .join(target);
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// As `fuzz/fuzz_targets/cdf_read.rs`, with the production limits too.
fn cdf_read(data: &[u8], limits: ReadLimits) {
    let Ok(f) = CdfFile::from_bytes_with_limits(data.to_vec(), limits) else {
        return;
    };
    for v in f.variables() {
        for (_, a) in &v.attributes {
            let _ = a.format_all(8);
            let _ = a.convert_to(DataType::Real8);
        }
    }
    let names: Vec<String> = f.variables().iter().map(|v| v.name.clone()).collect();
    for n in &names {
        if let Ok(v) = f.read_values(n) {
            let _ = v.format_all(8);
        }
        let _ = f.read_strings(n);
    }
    let _ = f.verify_checksum();
}

#[test]
fn cdf_read_findings() {
    let found = inputs("cdf_read");
    assert!(!found.is_empty());
    for p in found {
        let data = std::fs::read(&p).unwrap();
        let t = Instant::now();
        cdf_read(
            &data,
            ReadLimits {
                max_variable_bytes: 16 << 20,
                max_chain: 100_000,
                max_vxr_depth: 8,
            },
        );
        cdf_read(&data, ReadLimits::default());
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "{}: {:?}",
            p.display(),
            t.elapsed()
        );
    }
}

/// A non-record-varying variable whose MaxRec was corrupted to 461 797 reads as
/// one record (it made 1.8 million pad strings and took seconds per input).
#[test]
fn nrv_variable_has_one_record() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_regressions/cdf_read/nrv-maxrec-461798.cdf");
    let f = CdfFile::from_bytes(std::fs::read(p).unwrap()).unwrap();
    let v = f.variable("label_b_gse").unwrap();
    assert!(!v.record_vary);
    assert_eq!(v.num_records, 1);
    assert_eq!(f.read_strings("label_b_gse").unwrap().len(), 4);
}
