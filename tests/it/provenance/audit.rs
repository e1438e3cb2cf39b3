//! `fgmcal audit` on real products made by reprocess: one changed byte in an L1
//! input or a table makes the audit fail and name that file; restoring it makes
//! the audit pass again. Through the library and through the command line.

use crate::support;

use fgmcal::catalogue::audit::{audit_files, AuditOptions, Status};
use std::path::Path;

fn cli_audit(file: &Path, extra: &[&str]) -> (i32, String) {
    let o = support::spawn::command(env!("CARGO_BIN_EXE_fgmcal"))
        .arg("audit")
        .arg(file)
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )
}

#[test]
fn changed_byte_fails_audit_and_names_the_file() {
    let t = support::prov::tree("audit");
    let l2 = t.find("mms1_fgm_srvy_l2_20160702_v1.2.0.nc");
    assert_eq!(l2.len(), 1, "{l2:?}");
    let l2 = &l2[0];
    let opts = AuditOptions::default();
    let r = audit_files(std::slice::from_ref(l2), &opts);
    assert!(r.ok, "{:#?}", r.problems);
    // The lineage reaches the L1 files, the tables, the offsets and the prior.
    let mut roles = std::collections::BTreeSet::new();
    fn roles_of(n: &fgmcal::catalogue::audit::Node, s: &mut std::collections::BTreeSet<String>) {
        s.insert(n.role.clone());
        n.children.iter().for_each(|c| roles_of(c, s));
    }
    roles_of(&r.trees[0], &mut roles);
    for want in ["l2", "l1", "table", "offsets", "prior"] {
        assert!(roles.contains(want), "{want} not in {roles:?}");
    }
    let (rc, _) = cli_audit(l2, &[]);
    assert_eq!(rc, 0);

    // One byte of an L1 input (read by the product directly and through the offsets).
    let rel = "mms1/afg/srvy/l1/2016/07/mms1_afg_srvy_l1_20160702_v1.0.0.nc";
    let l1_file = t.l1.join(rel);
    let orig = support::prov::flip_byte(&l1_file);
    let r = audit_files(std::slice::from_ref(l2), &opts);
    assert!(!r.ok);
    assert!(
        r.problems
            .iter()
            .all(|p| p.path == rel && p.status == Status::Mismatch),
        "{:#?}",
        r.problems
    );
    assert!(r.problems.iter().any(|p| p.role == "l1"));
    let (rc, text) = cli_audit(l2, &["--l1", t.l1.to_str().unwrap()]);
    assert_eq!(rc, 1, "{text}");
    assert!(text.contains(&format!("MISMATCH l1 {rel}")), "{text}");
    std::fs::write(&l1_file, orig).unwrap();
    assert!(audit_files(std::slice::from_ref(l2), &opts).ok);

    // One byte of the final table's block that the product names.
    let rec = fgmcal::provenance::read_record(l2).unwrap();
    let rel = rec.tables[0].path.clone();
    assert!(
        rel.starts_with("mms1/afg/cal/mms1_afg_cal_2016") && rel.ends_with(".csv"),
        "{rel}"
    );
    let table = t.find(rel.rsplit('/').next().unwrap());
    let orig = support::prov::flip_byte(&table[0]);
    let r = audit_files(std::slice::from_ref(l2), &opts);
    assert_eq!(r.problems.len(), 1, "{:#?}", r.problems);
    assert_eq!(r.problems[0].path, rel);
    assert_eq!(r.problems[0].status, Status::Mismatch);
    let (rc, text) = cli_audit(l2, &["--json"]);
    assert_eq!(rc, 1);
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(j["problems"][0]["path"], rel.as_str());
    std::fs::write(&table[0], orig).unwrap();
    assert!(audit_files(std::slice::from_ref(l2), &opts).ok);

    // A missing parent (a dynamic-offset product) is named too.
    let off = t.find("offsets_orbit");
    let gone = off[0].with_extension("away");
    std::fs::rename(&off[0], &gone).unwrap();
    let r = audit_files(std::slice::from_ref(l2), &opts);
    let name = off[0].file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        r.problems
            .iter()
            .any(|p| p.status == Status::Missing && p.role == "offsets" && p.path.ends_with(&name)),
        "{:#?}",
        r.problems
    );
    std::fs::rename(&gone, &off[0]).unwrap();
    assert!(audit_files(std::slice::from_ref(l2), &opts).ok);

    // Changed data in the product itself: its data no longer hash to data_sha256.
    let l2pre = t.find("mms1_afg_srvy_l2pre_20160703");
    assert!(audit_files(&l2pre, &opts).ok);
    {
        let mut f = netcdf::append(&l2pre[0]).unwrap();
        let mut v = f.variable_mut("mms1_afg_b_gse_srvy_l2pre").unwrap();
        let x: Vec<f32> = v.get_values(..).unwrap();
        v.put_values(&[x[0] + 1.0], [0, 0]).unwrap();
    }
    let r = audit_files(&l2pre, &opts);
    assert_eq!(r.problems.len(), 1, "{:#?}", r.problems);
    assert_eq!(r.problems[0].role, "l2pre");
    assert!(
        r.problems[0].detail.contains("data_sha256"),
        "{}",
        r.problems[0].detail
    );

    // Without the catalogue the L1 root must be given.
    std::fs::rename(t.out.join("catalogue.sqlite"), t.dir.join("cat.bak")).unwrap();
    let r = audit_files(std::slice::from_ref(l2), &opts);
    assert!(r.problems.iter().all(|p| p.status == Status::Unresolved) && !r.ok);
    let r = audit_files(
        std::slice::from_ref(l2),
        &AuditOptions {
            l1_root: Some(t.l1.clone()),
            out_root: None,
        },
    );
    assert!(r.ok, "{:#?}", r.problems);
}

#[test]
fn malformed_record_is_named() {
    // A file without a record, and a file that is no product at all.
    let d = std::env::temp_dir().join(format!("fgmcal-prov-bad-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let f = d.join("not_a_product.nc");
    std::fs::write(&f, b"plain text").unwrap();
    let r = audit_files(std::slice::from_ref(&f), &AuditOptions::default());
    assert_eq!(r.problems.len(), 1);
    assert_eq!(r.problems[0].status, Status::BadRecord);
    assert!(
        r.problems[0].detail.contains("not_a_product.nc"),
        "{}",
        r.problems[0].detail
    );
    let (rc, text) = cli_audit(&f, &[]);
    assert_eq!(rc, 1, "{text}");
    let _ = std::fs::remove_dir_all(&d);
}
