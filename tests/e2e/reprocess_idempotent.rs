//! A second reprocess with nothing changed writes nothing and says so; a lock
//! keeps two runs out of one output tree.

use crate::support;

use fgmcal::io::lock::OutLock;
use fgmcal::l1::Archive;
use fgmcal::pipeline::reprocess::{reprocess, reprocess_with, Options};
use fgmcal::pipeline::Config;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every file's mtime, but the lock's: each run writes its pid there.
fn mtimes(d: &Path, m: &mut BTreeMap<PathBuf, std::time::SystemTime>) {
    for e in walkdir::WalkDir::new(d).into_iter().map(Result::unwrap) {
        if e.file_type().is_file() && e.file_name() != fgmcal::io::lock::LOCK_NAME {
            m.insert(
                e.path().to_path_buf(),
                e.metadata().unwrap().modified().unwrap(),
            );
        }
    }
}

#[test]
fn second_run_writes_nothing() {
    let archive = Archive::scan(&support::truth::testdata().join("l1")).unwrap();
    let out = support::tmpdir("reprocess-twice");
    let cfg = Config::default();
    let r1 = reprocess(&archive, &out, &|_, _| true, &cfg, &|_, _, _| {}).unwrap();
    assert!(r1.errors.is_empty(), "{:?}", r1.errors);
    let i1 = &r1.instruments[0];
    assert!(i1.products_written > 0 && i1.products_skipped == 0);
    assert!(!r1.nothing_to_do);
    // Every block of both tables is new, every final block fitted.
    assert!(!i1.tables_reused && i1.final_tables.len() > 2);
    assert_eq!(
        i1.tables_written,
        i1.preliminary_tables.len() + i1.final_tables.len()
    );
    assert_eq!(
        (i1.blocks_fitted, i1.blocks_reused),
        (i1.final_tables.len(), 0)
    );
    let mut before = BTreeMap::new();
    mtimes(&out, &mut before);
    let r2 = reprocess(&archive, &out, &|_, _| true, &cfg, &|_, _, _| {}).unwrap();
    let i2 = &r2.instruments[0];
    assert_eq!(
        (i2.products_written, i2.products_skipped),
        (0, i1.products_written)
    );
    assert_eq!(i2.offsets_skipped, i1.orbits);
    // The first run screened every L1 file; the second took each screening from the
    // catalogue (the files are unchanged), decoding none.
    assert_eq!(i1.inputs.files_remembered, 0);
    assert!(i2.inputs.files_checked > 0);
    assert_eq!(i2.inputs.files_remembered, i2.inputs.files_checked);
    // So was the orbit plan (the same files, the same settings).
    assert!(!i1.orbit_plan_remembered && i2.orbit_plan_remembered);
    assert!(
        r2.nothing_to_do,
        "the report must say there was nothing to do"
    );
    assert_eq!((i2.offsets_written, i2.tables_written), (0, 0));
    // The final table is taken from the store, not fitted again, with the same
    // figures in the report.
    assert!(i2.tables_reused, "the stored final table must be reused");
    assert_eq!(
        (i2.blocks_fitted, i2.blocks_reused),
        (0, i1.final_tables.len())
    );
    assert_eq!(
        (&i2.final_tables, i2.jumps, i2.rows_per_orbit_max),
        (&i1.final_tables, i1.jumps, i1.rows_per_orbit_max)
    );
    assert_eq!(i2.preliminary_tables, i1.preliminary_tables);
    assert_eq!(i2.rows_per_orbit_mean, i1.rows_per_orbit_mean);
    let mut after = BTreeMap::new();
    mtimes(&out, &mut after);
    assert_eq!(before, after, "the second run must not touch any file");
    // A changed parameter makes the products stale again.
    let mut cfg2 = cfg.clone();
    cfg2.estimator.sigma_threshold_nt *= 2.0;
    let r3 = reprocess(&archive, &out, &|_, _| true, &cfg2, &|_, _, _| {}).unwrap();
    assert!(
        r3.instruments[0].products_written > 0,
        "{}",
        serde_json::to_string(&r3.instruments[0]).unwrap_or_default()
    );
    assert_eq!(r3.instruments[0].offsets_skipped, 0);
    assert!(
        !r3.instruments[0].tables_reused,
        "new offsets: the model is fitted again"
    );
    // A model parameter refits (the offsets products, whose records hold every
    // parameter, are rewritten too).
    let mut cfg4 = cfg2.clone();
    cfg4.compress.tolerance_nt *= 0.5;
    let r4 = reprocess(&archive, &out, &|_, _| true, &cfg4, &|_, _, _| {}).unwrap();
    let i4 = &r4.instruments[0];
    // Every final block has new rows (the preliminary ones do not change).
    assert!(!i4.tables_reused && i4.tables_written == i4.final_tables.len());
    for (a, b) in i4.final_tables.iter().zip(&r3.instruments[0].final_tables) {
        assert_ne!(a, b);
    }
    // A stored block whose software line differs from this build's is not taken: it
    // and its two neighbours (whose pins it sets) are fitted again. Their rows are
    // the same, so no block gets a new version.
    let k = i4.final_tables.len() / 2;
    let text = std::fs::read_to_string(&i4.final_tables[k]).unwrap();
    let line = text.lines().find(|l| l.starts_with("# software:")).unwrap();
    std::fs::write(
        &i4.final_tables[k],
        text.replace(line, "# software: fgmcal 0.0.0 other"),
    )
    .unwrap();
    let r5 = reprocess(&archive, &out, &|_, _| true, &cfg4, &|_, _, _| {}).unwrap();
    let i5 = &r5.instruments[0];
    assert!(!i5.tables_reused);
    assert_eq!((i5.blocks_fitted, i5.tables_written), (3, 0));
    assert_eq!(i5.final_tables, i4.final_tables);
    assert_eq!(r5.instruments[0].products_written, 0);
    // The block keeps its header, but the catalogue remembers that a fit under this
    // run's key lines gave its rows: the next run fits nothing.
    let r6 = reprocess(&archive, &out, &|_, _| true, &cfg4, &|_, _, _| {}).unwrap();
    let i6 = &r6.instruments[0];
    assert_eq!((i6.blocks_fitted, i6.tables_written), (0, 0));
    assert!(r6.nothing_to_do);
    // A parameter of the products alone: every product and offsets product gets a
    // new version, so every block's parents line changes, yet no block's rows do.
    // The blocks are fitted once, kept, and taken as stored from then on.
    let mut cfg7 = cfg4.clone();
    cfg7.products.write.cdf_gzip = if cfg7.products.write.cdf_gzip == 6 {
        5
    } else {
        6
    };
    let r7 = reprocess(&archive, &out, &|_, _| true, &cfg7, &|_, _, _| {}).unwrap();
    let i7 = &r7.instruments[0];
    assert!(i7.products_written > 0 && i7.offsets_written > 0);
    assert_eq!(
        (i7.blocks_fitted, i7.tables_written),
        (i7.final_tables.len(), 0)
    );
    assert_eq!(i7.final_tables, i4.final_tables);
    let r8 = reprocess(&archive, &out, &|_, _| true, &cfg7, &|_, _, _| {}).unwrap();
    let i8 = &r8.instruments[0];
    assert_eq!(
        (i8.blocks_fitted, i8.blocks_reused),
        (0, i8.final_tables.len())
    );
    assert!(r8.nothing_to_do);
    // `--reread` takes nothing from the catalogue: every file is screened, every
    // product read, and every block whose header is not this run's fitted again.
    let opts = Options {
        reread: true,
        ..Options::new(&|_, _| true)
    };
    let r9 = reprocess_with(&archive, &out, &opts, &cfg7, &|_| {}).unwrap();
    let i9 = &r9.instruments[0];
    assert_eq!(i9.inputs.files_remembered, 0);
    assert!(!i9.orbit_plan_remembered);
    assert_eq!(i9.blocks_fitted, i9.final_tables.len());
    assert!(r9.nothing_to_do);
}

#[test]
fn from_to_limits_days_and_orbits() {
    let archive = Archive::scan(&support::truth::testdata().join("l1")).unwrap();
    let out = support::tmpdir("reprocess-range");
    let d = |s: &str| chrono::NaiveDate::parse_from_str(s, "%Y-%m-%d").unwrap();
    let opts = Options {
        from: Some(d("2016-07-03")),
        to: Some(d("2016-07-05")),
        ..Options::new(&|_, _| true)
    };
    let r = reprocess_with(&archive, &out, &opts, &Config::default(), &|_| {}).unwrap();
    assert!(r.errors.is_empty(), "{:?}", r.errors);
    let i = &r.instruments[0];
    // 3 days, L2pre and L2, two formats each.
    assert_eq!((i.days, i.products_written), (3, 12));
    let mut m = BTreeMap::new();
    mtimes(&out, &mut m);
    let days: std::collections::BTreeSet<String> = m
        .keys()
        .filter_map(|p| {
            let n = p.file_name()?.to_string_lossy().into_owned();
            n.contains("_srvy_l2")
                .then(|| n.split('_').nth(4).unwrap_or("").to_string())
        })
        .collect();
    assert_eq!(
        days.into_iter().collect::<Vec<_>>(),
        ["20160703", "20160704", "20160705"]
    );
    // The orbits overlapping the days, whole: none of the archive's first or last.
    let orbits: Vec<String> = m
        .keys()
        .filter_map(|p| {
            let n = p.file_name()?.to_string_lossy().into_owned();
            n.contains("_offsets_orbit").then_some(n)
        })
        .collect();
    assert!(orbits.len() >= 3 && orbits.len() < 8, "{orbits:?}");
    assert!(!orbits
        .iter()
        .any(|o| o.contains("orbit00479") || o.contains("orbit00486")));
    // Table blocks, preliminary and final, of the days the run reaches only: a block
    // outside them would be a new version holding the selected orbits' values.
    let blocks: std::collections::BTreeSet<String> = m
        .keys()
        .filter_map(|p| {
            let n = p.file_name()?.to_string_lossy().into_owned();
            Some(n.strip_prefix("mms1_afg_cal_")?.get(..8)?.to_string())
        })
        .collect();
    assert!(
        blocks.contains("20160702") && blocks.contains("20160704"),
        "{blocks:?}"
    );
    assert!(
        !blocks.contains("20160630") && !blocks.contains("20160708"),
        "{blocks:?}"
    );
    let bad = Options {
        from: Some(d("2016-07-05")),
        to: Some(d("2016-07-03")),
        ..Options::new(&|_, _| true)
    };
    let e = reprocess_with(&archive, &out, &bad, &Config::default(), &|_| {}).unwrap_err();
    assert!(e.to_string().contains("--from"), "{e}");
}

#[test]
fn lock_keeps_a_second_run_out() {
    let out = support::tmpdir("reprocess-lock");
    let held = OutLock::take(&out).unwrap();
    let e = OutLock::take(&out).expect_err("second lock must fail");
    assert!(
        e.to_string()
            .contains(&format!("is locked by process {}", std::process::id())),
        "{e}"
    );
    drop(held);
    OutLock::take(&out).unwrap();
}

/// The current L2 CDF files of a tree, by path.
fn l2_cdfs(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = walkdir::WalkDir::new(out)
        .into_iter()
        .map(Result::unwrap)
        .map(|e| e.path().to_path_buf())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.contains("_srvy_l2_") && n.ends_with(".cdf")
        })
        .filter(|p| !p.components().any(|c| c.as_os_str() == "superseded"))
        .collect();
    v.sort();
    v
}

/// A product changed after a run wrote it is read again where its size or mtime
/// shows it. With a byte flipped and the mtime put back, a run takes the record the
/// catalogue registered from the file it wrote (only `audit` rereads everything);
/// once `catalogue rebuild` has read the tree, nothing it read is taken, so the
/// checksum is verified and the day rewritten.
#[test]
fn changed_products_are_read_again() {
    let l1 = support::truth::testdata().join("l1");
    let archive = Archive::scan(&l1).unwrap();
    let out = support::tmpdir("reprocess-changed-products");
    let cfg = Config::default();
    let run = || reprocess(&archive, &out, &|_, _| true, &cfg, &|_, _, _| {}).unwrap();
    let written = |r: &fgmcal::pipeline::reprocess::Report| r.instruments[0].products_written;
    assert!(written(&run()) > 0);
    let cdfs = l2_cdfs(&out);
    assert!(cdfs.len() > 2);
    // Cut short by one byte: a new version of that day, both formats.
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&cdfs[0])
        .unwrap();
    f.set_len(f.metadata().unwrap().len() - 1).unwrap();
    drop(f);
    assert_eq!(written(&run()), 2);
    // A byte flipped, the mtime put back.
    let p = &cdfs[1];
    let mtime = std::fs::metadata(p).unwrap().modified().unwrap();
    let mut b = std::fs::read(p).unwrap();
    let i = b.len() / 2;
    b[i] ^= 0x10;
    std::fs::write(p, &b).unwrap();
    std::fs::OpenOptions::new()
        .write(true)
        .open(p)
        .unwrap()
        .set_modified(mtime)
        .unwrap();
    assert!(!fgmcal::io::dataset::intact(p));
    assert_eq!(written(&run()), 0);
    fgmcal::catalogue::rebuild(&out, Some(&l1)).unwrap();
    assert_eq!(written(&run()), 2);
}
