//! The prior-calibration reader (name, header, rows, bounds) on arbitrary text.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let p = Path::new("mms1_afg_prior_cal_v1.0.0.csv");
    if let Ok(t) = fgmcal::l1::parse_prior(p, text) {
        // Accepted priors hold both ranges, in time order, within bounds.
        for r in [
            fgmcal::types::FieldRange::Low,
            fgmcal::types::FieldRange::High,
        ] {
            let rows: Vec<_> = t.rows_of(r).collect();
            assert!(!rows.is_empty());
            assert!(rows.windows(2).all(|w| w[0].valid_from < w[1].valid_from));
        }
    }
});
