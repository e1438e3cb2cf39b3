//! The L1 reader on arbitrary bytes in a file named as a CDF daily file: format
//! detection, the CDF container checks, every rule of the contract, and the
//! partial reads the stages use (aux-only, state, hk, sun, epoch and range).
//! Errors are fine; a panic or a hang is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;

fn path() -> PathBuf {
    let d = std::env::temp_dir().join(format!("fgmcal-fuzz-l1cdf-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&d);
    d.join("mms1_afg_srvy_l1_20160702_v1.0.0.cdf")
}

fuzz_target!(|data: &[u8]| {
    let p = path();
    if std::fs::write(&p, data).is_err() {
        return;
    }
    let _ = fgmcal::l1::read_day(&p);
    let _ = fgmcal::l1::read_day_aux(&p);
    let _ = fgmcal::l1::read_state(&p);
    let _ = fgmcal::l1::read_hk(&p);
    let _ = fgmcal::l1::read_sun(&p);
    let _ = fgmcal::l1::read_epoch_range(&p);
});
