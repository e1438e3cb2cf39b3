//! The calibration-table CSV parser on arbitrary text. A table that parses
//! must format and parse back to the same rows of each range.
#![no_main]

use fgmcal::io::calcsv;
use fgmcal::types::FieldRange;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(t) = calcsv::parse(Path::new("fuzz.csv"), text) else {
        return;
    };
    // The data hash covers the original text's rows, not the formatted ones.
    if t.header_value(calcsv::DATA_HASH_KEY).is_some() {
        return;
    }
    let Ok(again) = calcsv::format(&t) else {
        return;
    };
    let u = calcsv::parse(Path::new("fuzz.csv"), &again)
        .unwrap_or_else(|e| panic!("formatted table does not parse: {e}\n{again}"));
    for r in [FieldRange::Low, FieldRange::High] {
        let a: Vec<_> = t.rows_of(r).collect();
        let b: Vec<_> = u.rows_of(r).collect();
        assert_eq!(a, b, "rows of {r:?} changed by format + parse");
    }
    assert_eq!(t.header, u.header);
});
