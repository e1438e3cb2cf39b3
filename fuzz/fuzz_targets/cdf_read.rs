//! The CDF reader on arbitrary bytes: open, every attribute, every variable's
//! values and the checksum. Errors are fine; a panic, a hang or an allocation
//! beyond the limits is a finding.
#![no_main]

use fgmcal::io::cdf::{CdfFile, DataType, ReadLimits};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Small limits: a corrupted record count must not allocate gigabytes.
    let limits = ReadLimits {
        max_variable_bytes: 16 << 20,
        max_chain: 100_000,
        max_vxr_depth: 8,
    };
    let Ok(f) = CdfFile::from_bytes_with_limits(data.to_vec(), limits) else {
        return;
    };
    let _ = f.info();
    for a in f.attributes() {
        for (_, v) in &a.entries {
            let _ = v.as_text();
            let _ = v.format_all(8);
        }
    }
    for v in f.variables() {
        let _ = v.shape();
        for (_, a) in &v.attributes {
            let _ = a.format_all(8);
            let _ = a.convert_to(DataType::Real8);
        }
    }
    let names: Vec<String> = f.variables().iter().map(|v| v.name.clone()).collect();
    for n in &names {
        if let Ok(v) = f.read_values(n) {
            let _ = v.format_all(8);
            let _ = v.convert_to(DataType::Real8);
        }
        let _ = f.read_values_range(n, 0, 3);
        let _ = f.read_strings(n);
    }
    let _ = f.verify_checksum();
});
