//! Two runs on the same inputs, parameters and software give the same bytes (with
//! SOURCE_DATE_EPOCH fixed) and, without it, the same data and the same record but
//! for the generation time. The whole chain (`fgmcal reprocess`: offsets, tables,
//! L2pre, L2) gives the same bytes on 1, 2 and 4 threads.

use crate::support;

use fgmcal::io::dataset::{read_nc, Format};
use fgmcal::l1::Archive;
use fgmcal::pipeline::offsets_instrument::{run_offsets_with, OffsetsOptions};
use fgmcal::pipeline::products_instrument::run_products;
use fgmcal::pipeline::Config;
use fgmcal::products::Level;
use fgmcal::provenance::{parse_epoch, RunContext};
use fgmcal::types::{Instrument, Spacecraft};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn files(root: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
    out.extend(support::contents_under(root, |_| true));
}

fn run(out: &Path, epoch: &str) -> BTreeMap<PathBuf, Vec<u8>> {
    let ctx = RunContext::new(std::env::args().collect(), parse_epoch(epoch));
    let _ = std::fs::remove_dir_all(out);
    let root = support::truth::testdata();
    let archive = Archive::scan(&root.join("l1")).unwrap();
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let mut cfg = Config::default();
    cfg.products.formats = vec![Format::Nc, Format::Cdf, Format::H5];
    let oopts = OffsetsOptions {
        orbit_filter: None,
        partial: None,
        progress: &|_, _| {},
        dry_run: None,
        plan: None,
        run: Some(&ctx),
    };
    let off = run_offsets_with(&archive, sc, inst, out, &cfg, &oopts).unwrap();
    let job = fgmcal::pipeline::InstrumentJob::new(&archive, sc, inst, out, &cfg).with_run(&ctx);
    let lj = fgmcal::pipeline::products_instrument::LevelJob {
        level: Level::L2pre,
        table: &off.preliminary,
        table_parents: &[],
    };
    run_products(&job, &lj, &[], &|_, _| {}).unwrap();
    let mut m = BTreeMap::new();
    files(out, &mut m);
    m
}

#[test]
fn same_inputs_same_bytes_and_records() {
    let out = support::tmpdir("determinism");
    // The generation time is passed as a value (no SOURCE_DATE_EPOCH in-process).
    let a = run(&out, "1780000000");
    let b = run(&out, "1780000000");
    assert!(a.len() > 30, "{} files", a.len());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in &a {
        assert!(v == &b[k], "{} differs between two runs", k.display());
    }
    // Another generation time: the data and the record agree but for that time.
    let _ = run(&out, "1790000000");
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
    let first = support::tmpdir("determinism-first").join("first.nc");
    std::fs::write(&first, &a[name]).unwrap();
    assert_eq!(rec(&first), rec(&out.join(name)));
    assert_ne!(
        std::fs::read(out.join(name)).unwrap(),
        a[name],
        "the generation time must show"
    );
}

const BIN: &str = env!("CARGO_BIN_EXE_fgmcal");

/// `fgmcal reprocess --jobs <threads>` of the committed archive (one instrument, so
/// one process on that many threads) into `out`, in every product format.
fn reprocess(out: &Path, threads: usize) -> String {
    let l1 = support::truth::testdata().join("l1");
    let o = support::spawn::command(BIN)
        .args(["reprocess", "--jobs", &threads.to_string(), "--l1"])
        .arg(&l1)
        .arg("--out")
        .arg(out)
        .args(["--format", "nc,cdf,h5"])
        .env("SOURCE_DATE_EPOCH", "1780000000")
        .env_remove("FGMCAL_LOG")
        .env_remove("RAYON_NUM_THREADS")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

#[test]
fn same_bytes_on_1_2_and_4_threads() {
    let root = support::tmpdir("determinism-threads");
    // One output path for every run: the records hold the command line (not --jobs).
    let out = root.join("out");
    let mut runs = Vec::new();
    for threads in [1usize, 2, 4] {
        let text = reprocess(&out, threads);
        assert!(
            text.contains(&format!("on {threads} thread(s)")),
            "--jobs {threads} not applied: {text}"
        );
        let kept = root.join(format!("out-{threads}"));
        std::fs::rename(&out, &kept).unwrap();
        let mut m = BTreeMap::new();
        files(&kept, &mut m);
        // The catalogue records its runs; it is compared by what it says. The
        // lock holds the pid of the last run.
        // The run report's page and record tell the run's times, its figures'
        // manifest the mtimes of what they show; the figures are compared.
        m.retain(|k, _| {
            let n = k.to_string_lossy();
            !n.contains("catalogue.sqlite")
                && n != fgmcal::io::lock::LOCK_NAME
                && n != "report/index.html"
                && n != "report/run.json"
                && !n.ends_with("manifest.json")
        });
        let cat = fgmcal::catalogue::Catalogue::open_existing(&kept)
            .unwrap()
            .expect("catalogue.sqlite")
            .dump()
            .unwrap();
        runs.push((threads, m, cat));
    }
    let (_, a, cat_a) = &runs[0];
    let l2 = a
        .keys()
        .filter(|k| k.to_string_lossy().contains("/srvy/l2/"))
        .count();
    assert!(
        l2 >= 27 && a.len() >= 60,
        "{} files, {l2} of them L2",
        a.len()
    );
    assert!(!cat_a.products.is_empty());
    for (threads, b, cat_b) in &runs[1..] {
        assert_eq!(
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>(),
            "other files on {threads} threads than on 1"
        );
        for (k, v) in a {
            assert!(
                v == &b[k],
                "{} differs between 1 and {threads} threads (kept under {})",
                k.display(),
                root.display()
            );
        }
        assert!(
            cat_a == cat_b,
            "the catalogue differs between 1 and {threads} threads"
        );
    }
}
