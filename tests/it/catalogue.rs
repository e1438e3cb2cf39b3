//! The catalogue of a reprocessed tree: `stale` lists exactly the products a new
//! table version affects; a catalogue rebuilt from the embedded records alone
//! answers the same queries; a crash between rename and commit is reconciled;
//! superseded products stay in the catalogue, no longer current.

use crate::support;

use fgmcal::catalogue::stale::{stale, StaleOptions};
use fgmcal::catalogue::{rebuild, refresh, Catalogue};
use fgmcal::io::calstore;
use fgmcal::provenance::Software;
use fgmcal::types::{Instrument, Spacecraft};
use std::collections::BTreeSet;

fn opts(t: &support::prov::Tree, cfg: &fgmcal::pipeline::Config) -> StaleOptions {
    StaleOptions {
        l1_root: Some(t.l1.clone()),
        parameters: cfg.recorded_parameters(),
        software: Software::this(),
    }
}

/// The answers compared between two catalogues: every row by natural key, the
/// products of each table, the stale plan.
fn answers(cat: &Catalogue, t: &support::prov::Tree) -> String {
    let mut s = serde_json::to_string_pretty(&cat.dump().unwrap()).unwrap();
    for tb in cat.tables().unwrap() {
        let p: Vec<String> = cat
            .products_with_table(&tb.table_id, &tb.version)
            .unwrap()
            .into_iter()
            .map(|p| p.path)
            .collect();
        s += &format!("\n{}@{}: {p:?}", tb.table_id, tb.version);
    }
    let st = stale(cat, &opts(t, &t.cfg)).unwrap();
    s += &serde_json::to_string(&st).unwrap();
    s
}

#[test]
fn new_table_version_makes_exactly_its_products_stale() {
    let t = support::prov::tree("stale");
    let (cat, rec) = refresh(&t.out).unwrap();
    assert!(!rec.changed(), "{rec:?}");
    let r = stale(&cat, &opts(&t, &t.cfg)).unwrap();
    assert!(r.stale.is_empty(), "{:#?}", r.stale);
    assert!(r.checked > 0);
    // A new version of the final block of 2–3 July: the next version of the same
    // id, one row moved by 1 pT.
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let dir = calstore::cal_dir(&t.out, sc, inst);
    let day = chrono::NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let fin = calstore::list(&dir, sc, inst)
        .unwrap()
        .into_iter()
        .rfind(|x| x.table.header_value("kind") == Some("final") && x.block == Some(day))
        .unwrap();
    let mut table = fin.table.clone();
    table.rows[0].params.o[0] += 0.001;
    let (new, written) = calstore::store(&dir, sc, inst, day, table).unwrap();
    assert!(written && new.version > fin.version);
    // The new table is not yet in the catalogue: refresh registers it.
    let (cat, rec) = refresh(&t.out).unwrap();
    assert_eq!(
        rec.added,
        vec![format!(
            "mms1/afg/cal/mms1_afg_cal_20160702_v{}.csv",
            new.version
        )]
    );
    let r = stale(&cat, &opts(&t, &t.cfg)).unwrap();
    let got: BTreeSet<String> = r.stale.iter().map(|s| s.product.path.clone()).collect();
    let want: BTreeSet<String> = cat
        .products_with_table("mms1_afg_cal_20160702", &fin.version.to_string())
        .unwrap()
        .into_iter()
        .filter(|p| p.current)
        .map(|p| p.path)
        .collect();
    assert_eq!(got, want);
    // The block's two days, and no other.
    assert_eq!(want.len(), 2, "{want:?}");
    assert!(
        want.iter()
            .all(|p| p.contains("_20160702_") || p.contains("_20160703_")),
        "{want:?}"
    );
    assert!(got.iter().all(|p| p.contains("_l2_")), "{got:?}");
    for s in &r.stale {
        assert_eq!(s.reasons.len(), 1, "{:?}", s.reasons);
        assert_eq!(s.reasons[0].rule, "table");
        assert!(s.reasons[0].detail.contains(&new.version.to_string()));
    }
    // Through the command line too (JSON, the catalogue's view), the same list.
    let o = support::spawn::command(env!("CARGO_BIN_EXE_fgmcal"))
        .args([
            "stale",
            "--from-catalogue",
            "--json",
            "--format",
            "nc",
            "--out",
        ])
        .arg(&t.out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let cli: BTreeSet<String> = j["stale"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["path"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(cli, want);
    // A changed L1 input and a changed parameter show with their own rules.
    let rel = "mms1/afg/srvy/l1/2016/07/mms1_afg_srvy_l1_20160704_v1.0.0.nc";
    let orig = support::prov::flip_byte(&t.l1.join(rel));
    let mut cfg2 = t.cfg.clone();
    cfg2.estimator.sigma_threshold_nt *= 2.0;
    let r = stale(&cat, &opts(&t, &cfg2)).unwrap();
    assert_eq!(
        r.stale.len(),
        r.checked,
        "every product has other parameters"
    );
    let input_hit: BTreeSet<&str> = r
        .stale
        .iter()
        .filter(|s| {
            s.reasons
                .iter()
                .any(|x| x.rule == "input" && x.detail.contains(rel))
        })
        .map(|s| s.product.path.as_str())
        .collect();
    // The products of 3 and 4 July read the 4th; so does the last orbit's offsets.
    assert!(
        input_hit.iter().any(|p| p.contains("20160703")),
        "{input_hit:?}"
    );
    assert!(
        input_hit.iter().all(|p| !p.contains("20160701")),
        "{input_hit:?}"
    );
    assert!(r.stale.iter().all(|s| s
        .reasons
        .iter()
        .any(|x| x.rule == "parameters" && x.detail.contains("estimator.sigma_threshold_nt"))));
    // Through the offsets that read it, the final table is stale, and so is every
    // L2 product made with it, of whatever day.
    let r = stale(&cat, &opts(&t, &t.cfg)).unwrap();
    let l2: Vec<_> = r.stale.iter().filter(|s| s.product.kind == "l2").collect();
    assert_eq!(l2.len(), support::FOUR_DAYS.len());
    assert!(l2.iter().all(|s| s.reasons.iter().any(|x| x.rule == "table"
        && x.detail.contains("offsets")
        && x.detail.contains("is stale"))));
    std::fs::write(t.l1.join(rel), orig).unwrap();
    let r = stale(&cat, &opts(&t, &t.cfg)).unwrap();
    assert_eq!(
        r.stale.len(),
        want.len(),
        "only the new table's products again"
    );
}

#[test]
fn rebuilt_catalogue_answers_the_same() {
    let t = support::prov::tree("rebuild");
    // A second run with another parameter supersedes every product.
    let mut cfg2 = t.cfg.clone();
    cfg2.estimator.sigma_threshold_nt *= 2.0;
    t.run_with(&cfg2);
    let cat = t.catalogue();
    let rows = cat.products().unwrap();
    let old: Vec<_> = rows.iter().filter(|(p, _)| !p.current).collect();
    assert!(!old.is_empty());
    assert!(old
        .iter()
        .all(|(p, _)| p.path.starts_with("superseded/") && t.out.join(&p.path).is_file()));
    // Offsets products are never rewritten in place either: each orbit's changed
    // product is its next version, the old one superseded.
    let offsets: Vec<_> = rows.iter().filter(|(p, _)| p.kind == "offsets").collect();
    let old_off: Vec<_> = offsets.iter().filter(|(p, _)| !p.current).collect();
    assert_eq!(old_off.len() * 2, offsets.len(), "{offsets:?}");
    assert!(old_off.iter().all(|(p, _)| p.version == "1.0.0"));
    assert!(offsets
        .iter()
        .filter(|(p, _)| p.current)
        .all(|(p, _)| p.version == "1.0.1" && !p.path.starts_with("superseded/")));
    let a = answers(&cat, &t);
    drop(cat);
    std::fs::remove_file(t.out.join("catalogue.sqlite")).unwrap();
    let rep = rebuild(&t.out, Some(&t.l1)).unwrap();
    assert!(rep.unreadable.is_empty(), "{:?}", rep.unreadable);
    let b = answers(&t.catalogue(), &t);
    assert_eq!(a, b);
}

#[test]
fn crash_between_rename_and_commit_is_reconciled() {
    let t = support::prov::tree("crash");
    let reference = answers(&t.catalogue(), &t);
    // As if the process died after a rename, before its commit: a file on disk
    // without its row; and a row whose file is gone (removed by hand).
    let victim = t.find("mms1_afg_srvy_l2pre_20160702")[0].clone();
    let rel = victim
        .strip_prefix(&t.out)
        .unwrap()
        .to_string_lossy()
        .into_owned();
    {
        let c = rusqlite::Connection::open(t.out.join("catalogue.sqlite")).unwrap();
        let n = c
            .execute(
                "DELETE FROM edges WHERE kind IN ('input','table') AND src=(SELECT id FROM products WHERE path=?1)",
                [&rel],
            )
            .unwrap();
        assert!(n > 0);
        c.execute("DELETE FROM products WHERE path=?1", [&rel])
            .unwrap();
    }
    let gone = t.find("mms1_fgm_srvy_l2_20160703")[0].clone();
    let gone_rel = gone
        .strip_prefix(&t.out)
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let kept = std::fs::read(&gone).unwrap();
    std::fs::remove_file(&gone).unwrap();
    // The next run reconciles first.
    let s = fgmcal::catalogue::Session::start(&t.out, Some(&t.l1), None, "test").unwrap();
    assert_eq!(s.reconciled.added, vec![rel.clone()]);
    assert_eq!(s.reconciled.removed, vec![gone_rel.clone()]);
    drop(s);
    assert!(t.catalogue().product(&gone_rel).unwrap().is_none());
    std::fs::write(&gone, kept).unwrap();
    let s = fgmcal::catalogue::Session::start(&t.out, Some(&t.l1), None, "test").unwrap();
    assert_eq!(s.reconciled.added, vec![gone_rel]);
    drop(s);
    // Back to what the run itself recorded (the restored file has a new mtime,
    // which is not part of the answers).
    assert_eq!(answers(&t.catalogue(), &t), reference);
    // A second reprocess writes nothing and leaves the catalogue as it is.
    t.run();
    assert_eq!(answers(&t.catalogue(), &t), reference);
}

/// The workers of `reprocess --jobs N` open a fresh tree's catalogue at the same
/// moment: every one must get it (a check-then-insert of the schema version raced).
#[test]
fn concurrent_first_opens_all_succeed() {
    for round in 0..20 {
        let dir =
            std::env::temp_dir().join(format!("fgmcal-cat-race-{}-{round}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("catalogue.sqlite");
        let barrier = std::sync::Arc::new(std::sync::Barrier::new(8));
        let errs: Vec<String> = (0..8)
            .map(|_| {
                let (p, b) = (path.clone(), barrier.clone());
                std::thread::spawn(move || {
                    b.wait();
                    fgmcal::catalogue::Catalogue::open(&p)
                        .err()
                        .map(|e| e.to_string())
                })
            })
            .collect::<Vec<_>>()
            .into_iter()
            .filter_map(|h| h.join().unwrap())
            .collect();
        assert!(errs.is_empty(), "round {round}: {errs:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
