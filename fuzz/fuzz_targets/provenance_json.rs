//! The provenance record parser on arbitrary text. A record that parses must
//! serialise and parse back equal, and give its flat global attributes.
//!
//! NOTE for the merge with the provenance work: switch this target to
//! `fgmcal::provenance::parse_record(text)` once it exists (it checks the
//! record beyond serde); `check` below is the stand-in.
#![no_main]

use fgmcal::provenance::{self, Record};
use libfuzzer_sys::fuzz_target;

/// What any record read back from a product must satisfy to be used.
fn check(r: &Record) -> Result<(), String> {
    if r.schema != provenance::RECORD_SCHEMA {
        return Err(format!("schema {}", r.schema));
    }
    for i in &r.inputs {
        if i.sha256.len() != 64 || !i.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("input {} sha256 {}", i.path, i.sha256));
        }
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(r) = serde_json::from_str::<Record>(text) else {
        return;
    };
    let _ = check(&r);
    let attrs = provenance::global_attributes(&r);
    assert!(attrs.iter().any(|(k, _)| k == "fgmcal_provenance"));
    let s = serde_json::to_string(&r).expect("a parsed record serialises");
    let back: Record = serde_json::from_str(&s).expect("a serialised record parses");
    assert_eq!(back, r);
});
