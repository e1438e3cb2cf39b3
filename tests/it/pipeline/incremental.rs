//! Incremental reprocessing (docs/reprocess.md): a new version of one L1 day, or a
//! new prior row from one date on, is followed by a run whose `stale` plan lists
//! exactly the files it then writes; no file is ever changed under its name, and
//! the products outside the influence span keep their files.

use crate::support;

use fgmcal::catalogue::audit::{audit_files, AuditOptions};
use fgmcal::io::hash::sha256_hex;
use fgmcal::l1::Archive;
use fgmcal::pipeline::reprocess::reprocess;
use fgmcal::pipeline::Config;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

struct Tree {
    dir: PathBuf,
    l1: PathBuf,
    out: PathBuf,
    cfg: Config,
}

impl Drop for Tree {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The whole committed archive (9 days, one instrument), reprocessed, NetCDF only.
fn tree(tag: &str) -> Tree {
    let dir = std::env::temp_dir().join(format!("fgmcal-incr-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (l1, out) = (dir.join("l1"), dir.join("out"));
    copy_dir(&support::truth::testdata().join("l1"), &l1);
    let mut cfg = Config::default();
    cfg.products.formats = vec![fgmcal::io::dataset::Format::Nc];
    let t = Tree { dir, l1, out, cfg };
    run(&t);
    t
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        let q = to.join(e.file_name());
        if p.is_dir() {
            copy_dir(&p, &q);
        } else {
            std::fs::copy(&p, &q).unwrap();
        }
    }
}

fn run(t: &Tree) -> fgmcal::pipeline::reprocess::Report {
    let archive = Archive::scan(&t.l1).unwrap();
    let r = reprocess(&archive, &t.out, &|_, _| true, &t.cfg, &|_, _, _| {}).unwrap();
    assert!(r.errors.is_empty(), "{:?}", r.errors);
    r
}

/// Every file of the tree but the catalogue and the lock: relative path → SHA-256.
fn files(out: &Path) -> BTreeMap<String, String> {
    fn walk(root: &Path, d: &Path, m: &mut BTreeMap<String, String>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, m);
                continue;
            }
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            if rel.starts_with("catalogue") || rel == ".lock" {
                continue;
            }
            m.insert(rel, sha256_hex(&std::fs::read(&p).unwrap()));
        }
    }
    let mut m = BTreeMap::new();
    walk(out, out, &mut m);
    m
}

/// `fgmcal stale --json`: the paths of the plan.
fn plan(t: &Tree) -> BTreeSet<String> {
    let o = support::spawn::command(env!("CARGO_BIN_EXE_fgmcal"))
        .args(["stale", "--json", "--format", "nc", "--l1"])
        .arg(&t.l1)
        .arg("--out")
        .arg(&t.out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["errors"].as_array().unwrap().is_empty(), "{j}");
    j["planned"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["path"].as_str().unwrap().to_string())
        .collect()
}

/// Run, and check the run against the plan and the never-overwrite rule: every
/// file of `before` is still there, at its path or under superseded/, with its
/// bytes. Returns the files written and the run's report.
fn run_against_plan(
    t: &Tree,
    before: &BTreeMap<String, String>,
) -> (BTreeSet<String>, fgmcal::pipeline::reprocess::Report) {
    let planned = plan(t);
    assert_eq!(files(&t.out), *before, "stale wrote into the tree");
    let report = run(t);
    let after = files(&t.out);
    for (rel, sha) in before {
        let kept =
            after.get(rel) == Some(sha) || after.get(&format!("superseded/{rel}")) == Some(sha);
        assert!(kept, "{rel} was changed under its name");
    }
    let written: BTreeSet<String> = after
        .keys()
        .filter(|k| !before.contains_key(*k) && !k.starts_with("superseded/"))
        .cloned()
        .collect();
    assert_eq!(written, planned, "stale's plan and the files the run wrote");
    (written, report)
}

/// Per live table block and product, without its version: the block's rows section,
/// the product's data hash.
fn live_content(out: &Path) -> BTreeMap<String, String> {
    let mut m: BTreeMap<String, String> = files(out)
        .keys()
        .filter(|k| k.contains("/srvy/") && !k.starts_with("superseded/"))
        .map(|k| {
            let (slot, _) = k.rsplit_once("_v").unwrap();
            let r = fgmcal::provenance::read_record(&out.join(k)).unwrap();
            (slot.to_string(), r.data_sha256)
        })
        .collect();
    let (sc, inst) = (
        fgmcal::types::Spacecraft::new(1).unwrap(),
        fgmcal::types::Instrument::Afg,
    );
    let dir = fgmcal::io::calstore::cal_dir(out, sc, inst);
    use fgmcal::types::TableKind;
    for kind in [TableKind::Preliminary, TableKind::Final] {
        for t in fgmcal::io::calstore::TableSet::newest(&dir, sc, inst, kind)
            .unwrap()
            .tables
        {
            let text = std::fs::read_to_string(&t.path).unwrap();
            m.insert(
                format!("{kind} {:?}", t.block),
                fgmcal::io::calcsv::rows_section(&text).to_string(),
            );
        }
    }
    m
}

/// The first days (YYYYMMDD) of the table blocks written.
fn blocks_of(written: &BTreeSet<String>) -> BTreeSet<String> {
    written
        .iter()
        .filter_map(|p| p.strip_prefix("mms1/afg/cal/mms1_afg_cal_"))
        .map(|p| p.split('_').next().unwrap().to_string())
        .collect()
}

/// The days (YYYYMMDD) of the written products of `kind` (`l2pre`, `l2`).
fn days_of(written: &BTreeSet<String>, kind: &str) -> BTreeSet<String> {
    written
        .iter()
        .filter(|p| p.contains(&format!("_srvy_{kind}_")))
        .map(|p| p.rsplit('_').nth(1).unwrap().to_string())
        .collect()
}

#[test]
fn new_l1_day_rewrites_its_influence_span_only() {
    let t = tree("l1day");
    let before = files(&t.out);
    // Nothing changed: the plan is empty.
    assert!(plan(&t).is_empty());
    support::new_l1_version(&t.l1, "20160701");
    let (written, report) = run_against_plan(&t, &before);
    // The preliminary table is orbit-constant: L2pre changes on the days whose
    // orbits read the new day (the orbit of 1 July ends on the 2nd).
    assert_eq!(
        days_of(&written, "l2pre"),
        BTreeSet::from(["20160701".to_string(), "20160702".to_string()])
    );
    // The final table comes in blocks of 2 days (2016-06-30 + 2k), each fitted on its
    // orbits and 3 more on each side and pinned to its neighbours at the edges: the
    // orbits of 1 July reach the blocks up to 4–5 July, and the pin the next block's
    // first rows. L2 of 7–9 July keeps its files.
    let l2 = days_of(&written, "l2");
    for d in ["20160701", "20160702", "20160703", "20160704", "20160705"] {
        assert!(l2.contains(d), "{d} not rewritten: {l2:?}");
    }
    for d in ["20160707", "20160708", "20160709"] {
        assert!(!l2.contains(d), "{d} rewritten: {l2:?}");
    }
    // The table blocks written are those of the days rewritten: a block whose rows
    // are the same keeps its version, and so do its days' products. Blocks whose fits
    // and neighbours' fits see no changed orbit are not fitted at all.
    let blocks = blocks_of(&written);
    assert!(
        blocks.contains("20160630") && !blocks.contains("20160708"),
        "{blocks:?}"
    );
    let i = &report.instruments[0];
    assert!(
        i.blocks_reused >= 1 && i.blocks_fitted + i.blocks_reused == i.final_tables.len(),
        "fitted {}, reused {}",
        i.blocks_fitted,
        i.blocks_reused
    );
    // A written L2 product's Y is the version of the final block covering its day; a
    // kept one's may be older (the newer block has the same rows for its day).
    let (sc, inst) = (
        fgmcal::types::Spacecraft::new(1).unwrap(),
        fgmcal::types::Instrument::Afg,
    );
    let dir = fgmcal::io::calstore::cal_dir(&t.out, sc, inst);
    let fin =
        fgmcal::io::calstore::TableSet::newest(&dir, sc, inst, fgmcal::types::TableKind::Final)
            .unwrap();
    for p in files(&t.out)
        .keys()
        .filter(|p| p.contains("_srvy_l2_") && !p.starts_with("superseded/"))
    {
        let day = p.rsplit('_').nth(1).unwrap();
        let d = chrono::NaiveDate::parse_from_str(day, "%Y%m%d").unwrap();
        let t0 = fgmcal::time::Tt2000::from_date(d).unwrap();
        let t1 = fgmcal::time::Tt2000::from_date(d.succ_opt().unwrap()).unwrap();
        let block = fin.covering(t0, t1).unwrap();
        let y: u32 = p
            .rsplit("_v")
            .next()
            .unwrap()
            .split('.')
            .nth(1)
            .unwrap()
            .parse()
            .unwrap();
        if written.contains(p) {
            assert_eq!(y, block.version.1, "{p} against {}", block.path.display());
        } else {
            assert!(y <= block.version.1, "{p} against {}", block.path.display());
        }
    }
    // The update is what a run from scratch on the new archive gives: every live
    // table block has the same rows, every live product the same data.
    let fresh = t.dir.join("fresh");
    let archive = Archive::scan(&t.l1).unwrap();
    let r = reprocess(&archive, &fresh, &|_, _| true, &t.cfg, &|_, _, _| {}).unwrap();
    assert!(r.errors.is_empty(), "{:?}", r.errors);
    assert_eq!(live_content(&t.out), live_content(&fresh));
    // One dynamic-offsets product, the next version of the first whole orbit's.
    let off: Vec<&String> = written.iter().filter(|p| p.contains("_offsets_")).collect();
    assert_eq!(off.len(), 1, "{off:?}");
    assert!(off[0].ends_with("_v1.0.1.nc"), "{off:?}");
    // Audit of every superseded file still resolves all its parents, from
    // superseded/ where they moved.
    let old: Vec<PathBuf> = files(&t.out)
        .keys()
        .filter(|k| k.starts_with("superseded/"))
        .map(|k| t.out.join(k))
        .collect();
    assert!(old.len() > 2, "{old:?}");
    let r = audit_files(&old, &AuditOptions::default());
    assert!(r.ok, "{:#?}", r.problems);
    // A run with nothing new plans and writes nothing.
    let before = files(&t.out);
    let (again, report) = run_against_plan(&t, &before);
    assert!(again.is_empty(), "{again:?}");
    assert_eq!(report.instruments[0].blocks_fitted, 0);
}

#[test]
fn new_prior_row_rewrites_from_its_date_on() {
    let t = tree("prior");
    let before = files(&t.out);
    // A new prior version: the same rows, and a low-range row from 6 July on with
    // G1 1e-3 higher.
    let cal = t.l1.join("mms1/afg/cal");
    let old = cal.join("mms1_afg_prior_cal_v1.0.0.csv");
    let text = std::fs::read_to_string(&old).unwrap();
    let low = text
        .lines()
        .find(|l| l.contains(",low,"))
        .expect("a low-range row")
        .to_string();
    let mut f: Vec<String> = low.split(',').map(str::to_string).collect();
    f[0] = "2016-07-06T00:00:00Z".into();
    f[2] = format!("{}", f[2].parse::<f64>().unwrap() + 1e-3);
    let new_text = text.replace("# version: 1.0.0", "# version: 1.0.1") + &f.join(",") + "\n";
    std::fs::write(cal.join("mms1_afg_prior_cal_v1.0.1.csv"), new_text).unwrap();
    std::fs::remove_file(&old).unwrap();
    let (written, _) = run_against_plan(&t, &before);
    let pre = days_of(&written, "l2pre");
    // Days wholly before the orbit that holds 6 July keep their L2pre.
    for d in ["20160701", "20160702", "20160703", "20160704"] {
        assert!(!pre.contains(d), "{d} rewritten: {pre:?}");
    }
    for d in ["20160706", "20160707", "20160708", "20160709"] {
        assert!(pre.contains(d), "{d} not rewritten: {pre:?}");
    }
}
