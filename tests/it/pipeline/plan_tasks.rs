//! The task graph run one task at a time, as a cluster runs it, gives the same
//! bytes as `fgmcal reprocess` and the same catalogue; a task run again does
//! nothing; a changed L1 file makes a task fail and say why.

use crate::support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const BIN: &str = env!("CARGO_BIN_EXE_fgmcal");

fn l1() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/sim1x/l1")
}

fn fgmcal(cwd: &Path, args: &[&str]) -> (bool, String, String) {
    let o = support::spawn::command(BIN)
        .current_dir(cwd)
        .args(args)
        .env("SOURCE_DATE_EPOCH", "1700000000")
        .env_remove("FGMCAL_LOG")
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Every file but the catalogue, the lock and the run's own directory.
fn files(root: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
    out.extend(support::contents_under(root, |rel| {
        let n = rel.to_string_lossy();
        // The run report is `reprocess`'s (a cluster run writes none yet).
        !n.starts_with("slurm/")
            && !n.starts_with("report/")
            && !n.starts_with("catalogue.sqlite")
            && n != fgmcal::io::lock::LOCK_NAME
    }));
}

fn plan_json(out: &Path) -> PathBuf {
    let runs: Vec<PathBuf> = std::fs::read_dir(out.join("slurm"))
        .unwrap()
        .flatten()
        .map(|e| e.path().join("plan.json"))
        .filter(|p| p.is_file())
        .collect();
    assert_eq!(runs.len(), 1, "one plan expected: {runs:?}");
    runs[0].clone()
}

/// Every task of the plan at `plan_path`, stage after stage; the merge's report.
fn run_all(cwd: &Path, plan_path: &Path) -> serde_json::Value {
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(plan_path).unwrap()).unwrap();
    let tasks = plan["tasks"].as_array().unwrap();
    let p = plan_path.to_str().unwrap();
    let mut report = serde_json::Value::Null;
    for st in [
        "offsets",
        "fits",
        "tables",
        "products",
        "merge",
        "reconcile",
        "fold",
    ] {
        let n = tasks.iter().filter(|x| x["stage"] == st).count();
        for i in 0..n {
            let i = i.to_string();
            let (ok, so, se) = fgmcal(
                cwd,
                &[
                    "task", "--plan", p, "--stage", st, "--index", &i, "--jobs", "2", "--json",
                ],
            );
            assert!(ok, "task {st} {i}: {so}\n{se}");
            if st == "fold" {
                report = serde_json::from_str(&so).unwrap();
            }
        }
    }
    report
}

/// A run report without what differs between runs: times, threads, the output root
/// in the tables' paths.
fn norm(mut r: serde_json::Value) -> serde_json::Value {
    let o = r.as_object_mut().unwrap();
    o.remove("total_s");
    o.remove("threads");
    for i in o["instruments"].as_array_mut().unwrap() {
        let i = i.as_object_mut().unwrap();
        i.remove("times");
        for k in ["preliminary_tables", "final_tables"] {
            for p in i[k].as_array_mut().unwrap() {
                let path = p.as_str().unwrap();
                let rel = path.rsplit_once("/out/").map_or(path, |x| x.1);
                *p = serde_json::Value::String(rel.trim_start_matches("out/").to_string());
            }
        }
    }
    r
}

/// The two output trees hold the same bytes (at least `min` files) and their
/// catalogues dump equal.
fn same_trees(r: &Path, t: &Path, min: usize) {
    let (mut fa, mut fb) = (BTreeMap::new(), BTreeMap::new());
    files(&r.join("out"), &mut fa);
    files(&t.join("out"), &mut fb);
    assert!(fa.len() >= min, "{:?}", fa.keys().collect::<Vec<_>>());
    assert_eq!(
        fa.keys().collect::<Vec<_>>(),
        fb.keys().collect::<Vec<_>>(),
        "not the same files"
    );
    for (k, v) in &fa {
        assert!(fb[k] == *v, "{} differs", k.display());
    }
    let dump = |d: &Path| {
        let (ok, so, se) = fgmcal(d, &["catalogue", "dump", "--out", "out"]);
        assert!(ok, "{se}");
        so
    };
    let (da, db) = (dump(r), dump(t));
    assert!(da.contains("l2pre"), "{da}");
    assert_eq!(da, db, "catalogue dumps differ");
}

#[test]
fn tasks_one_at_a_time_equal_reprocess() {
    let root = std::env::temp_dir().join(format!("fgmcal-plan-tasks-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (r, t) = (root.join("ref"), root.join("tasks"));
    std::fs::create_dir_all(&r).unwrap();
    std::fs::create_dir_all(&t).unwrap();
    std::fs::write(
        root.join("blocks.toml"),
        "[plan]\noffsets_block_orbits = 3\nfits_task_blocks = 2\nproducts_block_days = 4\n",
    )
    .unwrap();
    let l1 = l1();
    let l1 = l1.to_str().unwrap();
    let spec = ["--l1", l1, "--out", "out", "--config", "../blocks.toml"];
    let mut a = vec!["reprocess", "--jobs", "2", "--json"];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&r, &a);
    assert!(ok, "{so}\n{se}");
    let ref_report: serde_json::Value = serde_json::from_str(&so).unwrap();

    let mut a = vec!["plan"];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&t, &a);
    assert!(ok, "{so}\n{se}");
    let plan_path = plan_json(&t.join("out"));
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    let tasks = plan["tasks"].as_array().unwrap();
    let count = |s: &str| tasks.iter().filter(|x| x["stage"] == s).count();
    // 8 orbits in blocks of 3; 9 days (2016-07-01 to 09) in the 5 table blocks of 2
    // days from 2016-06-30, fitted 2 a task; in products blocks of 4; a merge task
    // per stage, a reconcile task for mms1/afg and mms1/fgm, the fold.
    assert_eq!(
        (
            count("offsets"),
            count("fits"),
            count("tables"),
            count("products"),
            count("merge"),
            count("reconcile"),
            count("fold")
        ),
        (3, 3, 5, 3, 4, 2, 1),
        "{so}"
    );
    let report = run_all(&t, &plan_path);
    same_trees(&r, &t, 40);
    assert_eq!(norm(report), norm(ref_report.clone()), "run reports differ");
    assert_eq!(ref_report["instruments"][0]["blocks_fitted"], 5);
    let p = plan_path.to_str().unwrap();

    // Done tasks do nothing again.
    let (ok, _, se) = fgmcal(
        &t,
        &["task", "--plan", p, "--stage", "products", "--index", "1"],
    );
    assert!(ok && se.contains("up to date"), "{se}");

    // A task whose planned L1 file changed fails and names it. The plan is moved
    // beside a copy of the archive so that the committed one stays untouched.
    let l1c = root.join("l1");
    assert!(support::spawn::command("cp")
        .args(["-a", l1, l1c.to_str().unwrap()])
        .status()
        .unwrap()
        .success());
    let text = std::fs::read_to_string(&plan_path).unwrap();
    let plan2 = root.join("plan2.json");
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["l1_root"] = serde_json::Value::String(l1c.to_string_lossy().into_owned());
    v["out"] = serde_json::Value::String(root.join("out2").to_string_lossy().into_owned());
    std::fs::write(&plan2, serde_json::to_string(&v).unwrap()).unwrap();
    let day = v["instruments"][0]["days"][3]["path"]
        .as_str()
        .unwrap()
        .to_string();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(l1c.join(&day))
        .unwrap();
    f.set_len(4096).unwrap();
    let (ok, _, se) = fgmcal(
        &root,
        &[
            "task",
            "--plan",
            plan2.to_str().unwrap(),
            "--stage",
            "offsets",
            "--index",
            "0",
        ],
    );
    assert!(!ok, "a task ran on a changed L1 file: {se}");
    assert!(
        se.contains("changed since the plan") && se.contains(&day),
        "{se}"
    );

    // A new version of one L1 day, in both trees: the cluster fits again the blocks
    // `reprocess` fits again, takes the others as stored, and both write the same.
    let l1b = root.join("l1b");
    assert!(support::spawn::command("cp")
        .args(["-a", l1, l1b.to_str().unwrap()])
        .status()
        .unwrap()
        .success());
    support::new_l1_version(&l1b, "20160709");
    let l1b = l1b.to_str().unwrap();
    let spec = ["--l1", l1b, "--out", "out", "--config", "../blocks.toml"];
    let mut a = vec!["reprocess", "--jobs", "2", "--json"];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&r, &a);
    assert!(ok, "{so}\n{se}");
    let ref_report: serde_json::Value = serde_json::from_str(&so).unwrap();
    let plan3 = root.join("plan3.json");
    let mut a = vec!["plan", "--write", plan3.to_str().unwrap()];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&t, &a);
    assert!(ok, "{so}\n{se}");
    let report = run_all(&t, &plan3);
    same_trees(&r, &t, 40);
    let x = &ref_report["instruments"][0];
    let (fitted, reused) = (x["blocks_fitted"].as_u64(), x["blocks_reused"].as_u64());
    assert!(
        fitted.is_some_and(|n| n > 0) && reused.is_some_and(|n| n > 0),
        "{x}"
    );
    assert_eq!(norm(report), norm(ref_report), "run reports differ");
    let _ = std::fs::remove_dir_all(&root);
}

/// A run over some days (`--from/--to`): the preliminary table still covers every
/// day, so the blocks outside the span get a tables task of their own without a
/// fit; the cluster writes what `reprocess` writes.
#[test]
fn ranged_tasks_equal_reprocess() {
    let root = std::env::temp_dir().join(format!("fgmcal-plan-ranged-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (r, t) = (root.join("ref"), root.join("tasks"));
    std::fs::create_dir_all(&r).unwrap();
    std::fs::create_dir_all(&t).unwrap();
    let l1 = l1();
    let spec = [
        "--l1",
        l1.to_str().unwrap(),
        "--out",
        "out",
        "--from",
        "2016-07-04",
        "--to",
        "2016-07-05",
        "--format",
        "nc",
    ];
    let mut a = vec!["reprocess", "--jobs", "2", "--json"];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&r, &a);
    assert!(ok, "{so}\n{se}");
    let ref_report: serde_json::Value = serde_json::from_str(&so).unwrap();
    let mut a = vec!["plan"];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&t, &a);
    assert!(ok, "{so}\n{se}");
    let plan_path = plan_json(&t.join("out"));
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    let tasks = plan["tasks"].as_array().unwrap();
    let of =
        |s: &str| -> Vec<&serde_json::Value> { tasks.iter().filter(|x| x["stage"] == s).collect() };
    // The blocks of the days the run reaches (4–5 July and the orbits around them),
    // the same for both tables: a fits and a tables task each.
    let (fits, tabs) = (of("fits"), of("tables"));
    assert_eq!((fits.len(), tabs.len()), (3, 3), "{so}");
    let report = run_all(&t, &plan_path);
    // 3 preliminary and 3 final blocks, 3 orbits, L2pre and L2 of 2 days.
    same_trees(&r, &t, 13);
    assert_eq!(norm(report), norm(ref_report), "run reports differ");
    let _ = std::fs::remove_dir_all(&root);
}
