//! The task graph run one task at a time, as a cluster runs it, gives the same
//! bytes as `fgmcal reprocess` and the same catalogue; a task run again does
//! nothing; a changed L1 file makes a task fail and say why.

mod common;
mod spawn;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const BIN: &str = env!("CARGO_BIN_EXE_fgmcal");

fn l1() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/sim1x/l1")
}

fn fgmcal(cwd: &Path, args: &[&str]) -> (bool, String, String) {
    let o = spawn::command(BIN)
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
    out.extend(common::contents_under(root, |rel| {
        let n = rel.to_string_lossy();
        !n.starts_with("slurm/")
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

#[test]
fn tasks_one_at_a_time_equal_reprocess() {
    let root = std::env::temp_dir().join(format!("fgmcal-plan-tasks-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (r, t) = (root.join("ref"), root.join("tasks"));
    std::fs::create_dir_all(&r).unwrap();
    std::fs::create_dir_all(&t).unwrap();
    std::fs::write(
        root.join("blocks.toml"),
        "[plan]\noffsets_block_orbits = 3\nproducts_block_days = 4\n",
    )
    .unwrap();
    let l1 = l1();
    let l1 = l1.to_str().unwrap();
    let spec = ["--l1", l1, "--out", "out", "--config", "../blocks.toml"];
    let mut a = vec!["reprocess", "--jobs", "2"];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&r, &a);
    assert!(ok, "{so}\n{se}");

    let mut a = vec!["plan"];
    a.extend(spec);
    let (ok, so, se) = fgmcal(&t, &a);
    assert!(ok, "{so}\n{se}");
    let plan_path = plan_json(&t.join("out"));
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    let tasks = plan["tasks"].as_array().unwrap();
    let count = |s: &str| tasks.iter().filter(|x| x["stage"] == s).count();
    // 8 orbits in blocks of 3, 9 days in blocks of 4.
    assert_eq!(
        (
            count("offsets"),
            count("tables"),
            count("products"),
            count("merge")
        ),
        (3, 1, 3, 1),
        "{so}"
    );
    let p = plan_path.to_str().unwrap();
    for st in ["offsets", "tables", "products", "merge"] {
        for i in 0..count(st) {
            let i = i.to_string();
            let (ok, so, se) = fgmcal(
                &t,
                &[
                    "task", "--plan", p, "--stage", st, "--index", &i, "--jobs", "2",
                ],
            );
            assert!(ok, "task {st} {i}: {so}\n{se}");
        }
    }
    let (mut fa, mut fb) = (BTreeMap::new(), BTreeMap::new());
    files(&r.join("out"), &mut fa);
    files(&t.join("out"), &mut fb);
    assert!(fa.len() > 20, "{:?}", fa.keys().collect::<Vec<_>>());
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
    let (da, db) = (dump(&r), dump(&t));
    assert!(da.contains("l2pre"), "{da}");
    assert_eq!(da, db, "catalogue dumps differ");

    // Done tasks do nothing again.
    let (ok, _, se) = fgmcal(
        &t,
        &["task", "--plan", p, "--stage", "products", "--index", "1"],
    );
    assert!(ok && se.contains("up to date"), "{se}");

    // A task whose planned L1 file changed fails and names it. The plan is moved
    // beside a copy of the archive so that the committed one stays untouched.
    let l1c = root.join("l1");
    assert!(std::process::Command::new("cp")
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
    let _ = std::fs::remove_dir_all(&root);
}
