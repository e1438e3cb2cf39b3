//! L1 as CDF (contract §2a): the CDF form of a day reads as its NetCDF-4 form
//! does, the version rule works across formats, a same-version day in both is
//! refused, `simulate --l1-format cdf` writes the CDF form, and a CDF (or
//! mixed) archive gives products equal value for value to the NetCDF-4
//! archive's, with provenance naming the files that were read.

use crate::support;

use fgmcal::l1::{self, L1Format};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const BIN: &str = env!("CARGO_BIN_EXE_fgmcal");

fn testdata() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/sim1x/l1")
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fgmcal-cdfl1-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn nc_days() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(testdata().join("mms1/afg/srvy/l1/2016/07"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// An archive of the committed days (the first `n`), each in the format `fmt(i)`.
fn archive(dir: &Path, n: usize, fmt: impl Fn(usize) -> L1Format) -> PathBuf {
    let root = dir.join("l1");
    for (i, p) in nc_days().iter().take(n).enumerate() {
        let d = l1::read_day(p).unwrap().day;
        let f = fmt(i);
        let to = d.archive_path_as(&root, f);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        match f {
            L1Format::Nc => {
                std::fs::copy(p, &to).unwrap();
            }
            L1Format::Cdf => l1::write_day_cdf(&to, &d, Some(6)).unwrap(),
        }
    }
    let prior = "mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv";
    std::fs::create_dir_all(root.join(prior).parent().unwrap()).unwrap();
    std::fs::copy(testdata().join(prior), root.join(prior)).unwrap();
    root
}

fn run(args: &[&str]) -> (i32, String, String) {
    let o = support::spawn::command(BIN)
        .args(args)
        .env("SOURCE_DATE_EPOCH", "1500000000")
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_cdf_day_reads_as_its_netcdf_day() {
    let dir = tmp("read");
    for p in nc_days().iter().take(3) {
        let nc = l1::read_day(p).unwrap();
        let c = dir.join(nc.day.file_name_as_cdf());
        l1::write_day_cdf(&c, &nc.day, Some(6)).unwrap();
        let cdf = l1::read_day(&c).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cdf.day, nc.day, "{}", c.display());
        assert_eq!(cdf.n_fill, nc.n_fill);
        let rules = |r: &l1::L1Read| -> Vec<(String, String)> {
            r.warnings
                .iter()
                .map(|w| (format!("{:?}", w.rule), w.variable.clone()))
                .collect()
        };
        assert_eq!(rules(&cdf), rules(&nc));
        assert!(cdf.warnings.iter().all(|w| w.file == c));
        // Every partial read, as the stages call them.
        let a = l1::read_day_aux(&c).unwrap();
        let b = l1::read_day_aux(p).unwrap();
        assert_eq!(a.day, b.day);
        assert!(a.day.epoch.is_empty() && a.day.b_123.is_empty());
        assert_eq!(l1::read_state(&c).unwrap(), l1::read_state(p).unwrap());
        assert_eq!(l1::read_hk(&c).unwrap(), l1::read_hk(p).unwrap());
        assert_eq!(l1::read_sun(&c).unwrap(), l1::read_sun(p).unwrap());
        assert_eq!(
            l1::read_epoch_range(&c).unwrap(),
            l1::read_epoch_range(p).unwrap()
        );
        // Uncompressed too; and the format is told by content, not by name.
        l1::write_day_cdf(&c, &nc.day, None).unwrap();
        assert_eq!(l1::read_day(&c).unwrap().day, nc.day);
        // (In a folder of its own: beside the .cdf of its version it is ambiguous.)
        let disguised = dir.join("disguised").join(nc.day.file_name());
        std::fs::create_dir_all(disguised.parent().unwrap()).unwrap();
        std::fs::copy(&c, &disguised).unwrap();
        assert_eq!(l1::read_day(&disguised).unwrap().day, nc.day);
        std::fs::remove_file(&disguised).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

trait CdfName {
    fn file_name_as_cdf(&self) -> String;
}
impl CdfName for l1::L1Day {
    fn file_name_as_cdf(&self) -> String {
        l1::L1Name {
            spacecraft: self.spacecraft,
            instrument: self.instrument,
            date: self.date,
            version: self.version,
        }
        .file_name_as(L1Format::Cdf)
    }
}

#[test]
fn versions_compare_across_formats_and_a_tie_is_refused() {
    let dir = tmp("versions");
    let root = dir.join("l1");
    let days: Vec<l1::L1Day> = nc_days()
        .iter()
        .take(3)
        .map(|p| l1::read_day(p).unwrap().day)
        .collect();
    let put = |d: &l1::L1Day, v: (u32, u32, u32), f: L1Format| -> PathBuf {
        let mut d = d.clone();
        d.version = fgmcal::types::Version(v.0, v.1, v.2);
        let p = d.archive_path_as(&root, f);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        l1::write_day_as(&p, &d, Some(1), f).unwrap();
        p
    };
    // Day 1: the CDF is newer; day 2: the NetCDF-4 file is; day 3: a tie.
    let _ = put(&days[0], (1, 0, 0), L1Format::Nc);
    let a = put(&days[0], (1, 1, 0), L1Format::Cdf);
    let _ = put(&days[1], (1, 9, 0), L1Format::Cdf);
    let b = put(&days[1], (1, 10, 0), L1Format::Nc);
    let t1 = put(&days[2], (2, 0, 0), L1Format::Nc);
    let t2 = put(&days[2], (2, 0, 0), L1Format::Cdf);
    let ar = l1::Archive::scan(&root).unwrap();
    let chosen = &ar.days[&(days[0].spacecraft, days[0].instrument)];
    assert_eq!(chosen[&days[0].date].path, a);
    assert_eq!(chosen[&days[1].date].path, b);
    assert_eq!(ar.ignored.len(), 3, "{:?}", ar.ignored);
    let tie = ar
        .ignored
        .iter()
        .find(|i| i.path == t1 || i.path == t2)
        .unwrap();
    assert!(tie.reason.contains("ambiguous"), "{}", tie.reason);
    for p in [&t1, &t2] {
        let e = l1::read_day(p).unwrap_err();
        assert!(
            e.has("(file)", l1::L1Rule::AmbiguousVersion),
            "{}: {e}",
            p.display()
        );
        let other = if p == &t1 { &t2 } else { &t1 };
        assert!(e.to_string().contains(&other.display().to_string()), "{e}");
        assert!(l1::read_state(p).is_err() && l1::read_day_aux(p).is_err());
    }
    // validate: the tie fails (exit 1), the two chosen files pass.
    let (code, out, _) = run(&["validate", "--json", &root.display().to_string()]);
    assert_eq!(code, 1, "{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let failed: Vec<&serde_json::Value> = v["files"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["ok"] == false)
        .collect();
    assert_eq!(failed.len(), 1, "{out}");
    assert_eq!(failed[0]["errors"][0]["rule"], "ambiguous_version");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_writes_the_cdf_form() {
    let dir = tmp("sim");
    let mut roots = Vec::new();
    for f in ["nc", "cdf"] {
        let out = dir.join(f);
        let (code, _, err) = run(&[
            "simulate",
            "--out",
            &out.display().to_string(),
            "--phase",
            "1x",
            "--start",
            "2016-07-01",
            "--days",
            "2",
            "--spacecraft",
            "mms2",
            "--instruments",
            "dfg",
            "--rate-slow",
            "0.25",
            "--rate-fast",
            "0.5",
            "--l1-format",
            f,
        ]);
        assert_eq!(code, 0, "{err}");
        let (code, out_v, _) = run(&["validate", &out.join("l1").display().to_string()]);
        assert_eq!(code, 0, "{out_v}");
        roots.push(out.join("l1"));
    }
    let scan = |r: &Path| {
        let a = l1::Archive::scan(r).unwrap();
        a.days
            .values()
            .flat_map(|d| d.values().cloned())
            .collect::<Vec<_>>()
    };
    let (nc, cdf) = (scan(&roots[0]), scan(&roots[1]));
    assert_eq!(nc.len(), 2);
    assert_eq!(nc.len(), cdf.len());
    for (a, b) in nc.iter().zip(&cdf) {
        assert!(b.path.extension().unwrap() == "cdf", "{}", b.path.display());
        let mut head = [0u8; 4];
        std::io::Read::read_exact(&mut std::fs::File::open(&b.path).unwrap(), &mut head).unwrap();
        assert_eq!(head, [0xCD, 0xF3, 0x00, 0x01]);
        assert_eq!(
            l1::read_day(&a.path).unwrap().day,
            l1::read_day(&b.path).unwrap().day
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The live products of an output tree: (level, day) → (data hash, L1 inputs).
fn products(out: &Path) -> BTreeMap<(String, String), (String, Vec<String>)> {
    let mut m = BTreeMap::new();
    let mut stack = vec![out.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                if !p.ends_with("superseded") {
                    stack.push(p);
                }
                continue;
            }
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let f: Vec<&str> = name.split('_').collect();
            if f.len() == 6 && (f[3] == "l2pre" || f[3] == "l2") && name.ends_with(".nc") {
                let prod = fgmcal::io::dataset::read_nc(&p).unwrap();
                let rec: fgmcal::provenance::Record =
                    serde_json::from_str(&prod.global_text("fgmcal_provenance").unwrap()).unwrap();
                let inputs = rec
                    .inputs
                    .iter()
                    .map(|i| i.path.clone())
                    .filter(|p| p.contains("_srvy_l1_"))
                    .collect();
                m.insert(
                    (f[3].to_string(), f[4].to_string()),
                    (rec.data_sha256, inputs),
                );
            }
        }
    }
    m
}

#[test]
fn products_of_a_cdf_or_mixed_archive_equal_the_netcdf_archives() {
    let dir = tmp("e2e");
    let n = 4;
    let runs: Vec<(&str, PathBuf)> = vec![
        ("nc", archive(&dir.join("nc"), n, |_| L1Format::Nc)),
        ("cdf", archive(&dir.join("cdf"), n, |_| L1Format::Cdf)),
        (
            "mixed",
            archive(&dir.join("mixed"), n, |i| {
                if i % 2 == 0 {
                    L1Format::Cdf
                } else {
                    L1Format::Nc
                }
            }),
        ),
    ];
    let mut results = Vec::new();
    for (tag, root) in &runs {
        let out = dir.join(tag).join("out");
        let (code, so, se) = run(&[
            "reprocess",
            "--l1",
            &root.display().to_string(),
            "--out",
            &out.display().to_string(),
            "--format",
            "nc",
            "--json",
        ]);
        assert_eq!(code, 0, "{tag}: {so}\n{se}");
        let p = products(&out);
        assert_eq!(p.len(), 2 * n, "{tag}: {:?}", p.keys());
        results.push((tag, root, p));
    }
    let (_, _, base) = &results[0];
    for (tag, root, p) in &results[1..] {
        for (k, (hash, inputs)) in p {
            assert_eq!(
                &base[k].0, hash,
                "{tag}: {k:?}: data differ from the NetCDF-4 run"
            );
            // The provenance names the files read, in their own format.
            assert!(!inputs.is_empty(), "{tag}: {k:?}: no L1 inputs recorded");
            for i in inputs {
                let on_disk = root.join(i);
                assert!(
                    on_disk.is_file(),
                    "{tag}: {k:?}: input {i} is not in the archive"
                );
            }
            if **tag == "cdf" {
                assert!(inputs.iter().all(|i| i.ends_with(".cdf")), "{inputs:?}");
            }
        }
        if **tag == "mixed" {
            let all: std::collections::BTreeSet<&String> =
                p.values().flat_map(|(_, i)| i).collect();
            assert!(all.iter().any(|i| i.ends_with(".cdf")));
            assert!(all.iter().any(|i| i.ends_with(".nc")));
        }
    }
    println!(
        "{} products of each archive equal (NetCDF-4, CDF, mixed)",
        base.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
