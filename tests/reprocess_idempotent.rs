//! A second reprocess with nothing changed writes nothing and says so; a lock
//! keeps two runs out of one output tree.

mod common;

use fgmcal::l1::Archive;
use fgmcal::pipeline::reprocess::{reprocess, OutLock};
use fgmcal::pipeline::Config;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn mtimes(d: &Path, m: &mut BTreeMap<PathBuf, std::time::SystemTime>) {
    for e in std::fs::read_dir(d).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            mtimes(&p, m);
        } else {
            m.insert(p.clone(), e.metadata().unwrap().modified().unwrap());
        }
    }
}

#[test]
fn second_run_writes_nothing() {
    let archive = Archive::scan(&common::truth::testdata().join("l1")).unwrap();
    let out = common::tmpdir("reprocess-twice");
    let cfg = Config::default();
    let r1 = reprocess(&archive, &out, &|_, _| true, &cfg, &|_, _, _| {}).unwrap();
    assert!(r1.errors.is_empty(), "{:?}", r1.errors);
    let i1 = &r1.instruments[0];
    assert!(i1.products_written > 0 && i1.products_skipped == 0);
    let mut before = BTreeMap::new();
    mtimes(&out, &mut before);
    let r2 = reprocess(&archive, &out, &|_, _| true, &cfg, &|_, _, _| {}).unwrap();
    let i2 = &r2.instruments[0];
    assert_eq!(
        (i2.products_written, i2.products_skipped),
        (0, i1.products_written)
    );
    assert_eq!(i2.offsets_skipped, i1.orbits);
    let mut after = BTreeMap::new();
    mtimes(&out, &mut after);
    assert_eq!(before, after, "the second run must not touch any file");
    // A changed parameter makes the products stale again.
    let mut cfg2 = cfg.clone();
    cfg2.estimator.sigma_threshold_nt *= 2.0;
    let r3 = reprocess(&archive, &out, &|_, _| true, &cfg2, &|_, _, _| {}).unwrap();
    assert!(r3.instruments[0].products_written > 0);
    assert_eq!(r3.instruments[0].offsets_skipped, 0);
}

#[test]
fn lock_keeps_a_second_run_out() {
    let out = common::tmpdir("reprocess-lock");
    let held = OutLock::take(&out).unwrap();
    let e = OutLock::take(&out).err().expect("second lock must fail");
    assert!(e.to_string().contains("locked"), "{e}");
    drop(held);
    OutLock::take(&out).unwrap();
}
