//! Two runs on the same inputs, parameters and software give the same bytes (with
//! SOURCE_DATE_EPOCH fixed) and, without it, the same data and the same record but
//! for the generation time.

mod common;

use fgmcal::io::product::{read_nc, Format};
use fgmcal::l1::Archive;
use fgmcal::pipeline::run_offsets::run_offsets;
use fgmcal::pipeline::run_products::run_products;
use fgmcal::pipeline::Config;
use fgmcal::products::Level;
use fgmcal::types::{Instrument, Spacecraft};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn files(d: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>, root: &Path) {
    for e in std::fs::read_dir(d).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out, root);
        } else {
            out.insert(
                p.strip_prefix(root).unwrap().to_path_buf(),
                std::fs::read(&p).unwrap(),
            );
        }
    }
}

fn run(out: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let _ = std::fs::remove_dir_all(out);
    let root = common::truth::testdata();
    let archive = Archive::scan(&root.join("l1")).unwrap();
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let mut cfg = Config::default();
    cfg.products.formats = vec![Format::Nc, Format::Cdf, Format::H5];
    let off = run_offsets(&archive, sc, inst, out, &cfg, None, &|_, _| {}).unwrap();
    run_products(
        &archive,
        sc,
        inst,
        Level::L2pre,
        &off.preliminary,
        &[],
        &[],
        out,
        &cfg,
        &|_, _| {},
    )
    .unwrap();
    let mut m = BTreeMap::new();
    files(out, &mut m, out);
    m
}

#[test]
fn same_inputs_same_bytes_and_records() {
    let out = common::tmpdir("determinism");
    // The only test in this binary, so setting the variable races with nothing.
    std::env::set_var("SOURCE_DATE_EPOCH", "1780000000");
    let a = run(&out);
    let b = run(&out);
    assert!(a.len() > 30, "{} files", a.len());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in &a {
        assert!(v == &b[k], "{} differs between two runs", k.display());
    }
    // Another generation time: the data and the record agree but for that time.
    std::env::set_var("SOURCE_DATE_EPOCH", "1790000000");
    let _ = run(&out);
    let rec = |p: &Path| -> serde_json::Value {
        let prod = read_nc(p).unwrap();
        let mut r: serde_json::Value =
            serde_json::from_str(&prod.global_text("fgmcal_provenance").unwrap()).unwrap();
        r.as_object_mut().unwrap().remove("generation_time");
        r
    };
    let name = a
        .keys()
        .find(|k| k.extension().is_some_and(|e| e == "nc") && k.to_string_lossy().contains("l2pre"))
        .unwrap();
    let first = common::tmpdir("determinism-first").join("first.nc");
    std::fs::write(&first, &a[name]).unwrap();
    assert_eq!(rec(&first), rec(&out.join(name)));
    assert_ne!(
        std::fs::read(out.join(name)).unwrap(),
        a[name],
        "the generation time must show"
    );
    std::env::remove_var("SOURCE_DATE_EPOCH");
}
