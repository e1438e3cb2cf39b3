//! `fgmcal diff OLD NEW`: tables that differ in known rows by known amounts give
//! the max and rms difference of o(t) per day and the affected span computed here
//! by hand; products that differ in one known sample give that sample's exact
//! difference; identical files, and one product in three formats, give none.

use crate::support;

use chrono::NaiveDate;
use fgmcal::io::dataset::{self, Format, WriteOptions};
use fgmcal::products::{build, DayData, Level, ProductId, ProductMeta};
use fgmcal::time::Tt2000;
use fgmcal::types::{Instrument, Spacecraft, Version};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

fn fgmcal(args: &[&Path]) -> Output {
    support::spawn::command(env!("CARGO_BIN_EXE_fgmcal"))
        .args(args)
        .output()
        .unwrap()
}

fn out(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The JSON report of `fgmcal diff OLD NEW`, which must exit 0.
fn report(old: &Path, new: &Path) -> Value {
    let o = fgmcal(&[Path::new("diff"), old, new, Path::new("--json")]);
    assert_eq!(o.status.code(), Some(0), "{}", out(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn code(args: &[&Path]) -> Option<i32> {
    fgmcal(args).status.code()
}

const PARAMS: &str = "1.0,1.0,1.0,0.0,0.0,0.0,0.0,0.0,0.0";

/// A table: `rows` as (valid_from, range, O1, O2, O3).
fn table(path: &Path, version: &str, interp: &str, rows: &[(String, &str, f64, f64, f64)]) {
    let mut s = format!(
        "# sc: mms1\n# inst: afg\n# version: {version}\n# kind: final\n\
         # offset_interpolation: {interp}\n\
         valid_from_utc,range,G1,G2,G3,dTheta1,dTheta2,dPhi1,dPhi2,U3a,U3b,O1,O2,O3\n"
    );
    for (t, r, o1, o2, o3) in rows {
        s.push_str(&format!("{t},{r},{PARAMS},{o1},{o2},{o3}\n"));
    }
    std::fs::write(path, s).unwrap();
}

fn t(s: &str) -> String {
    format!("2016-07-{s}.000000000Z")
}

fn close(a: &Value, b: f64) {
    let a = a.as_f64().unwrap_or_else(|| panic!("{a} is not a number"));
    assert!((a - b).abs() < 1e-12, "{a} != {b}");
}

#[test]
fn step_tables_known_rows_give_the_hand_computed_days_and_span() {
    let dir = support::tmpdir("diff-step");
    let (old, new) = (dir.join("old.csv"), dir.join("new.csv"));
    table(
        &old,
        "1.1.0",
        "step",
        &[
            (t("01T00:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T12:00:00"), "low", 1.25, 2.0, 3.0),
            (t("02T06:00:00"), "low", 1.5, 2.5, 3.0),
            (t("03T00:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T00:00:00"), "high", 4.0, 5.0, 6.0),
            (t("02T00:00:00"), "high", 4.0, 5.0, 6.0),
        ],
    );
    // O1 of the 12:00 row +0.05 nT, O2 of the 06:00 row −0.02 nT; a high row removed
    // and one added, both with the parameters already in force.
    table(
        &new,
        "1.2.0",
        "step",
        &[
            (t("01T00:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T12:00:00"), "low", 1.3, 2.0, 3.0),
            (t("02T06:00:00"), "low", 1.5, 2.48, 3.0),
            (t("03T00:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T00:00:00"), "high", 4.0, 5.0, 6.0),
            (t("01T18:00:00"), "high", 4.0, 5.0, 6.0),
        ],
    );
    let r = report(&old, &new);
    assert_eq!(r["kind"], "table");
    assert_eq!(r["old_version"], "1.1.0");
    assert_eq!(r["new_version"], "1.2.0");
    assert_eq!(r["header_changed"], serde_json::json!(["version"]));
    let changed = r["rows_changed"].as_array().unwrap();
    assert_eq!(changed.len(), 2, "{changed:?}");
    assert_eq!(changed[0]["range"], "low");
    assert_eq!(changed[0]["valid_from"], t("01T12:00:00"));
    let c = &changed[0]["columns"].as_array().unwrap();
    assert_eq!(c.len(), 1);
    assert_eq!(c[0]["column"], "O1");
    assert_eq!(c[0]["delta"].as_f64().unwrap(), 1.3 - 1.25);
    assert_eq!(changed[1]["columns"][0]["column"], "O2");
    close(&changed[1]["columns"][0]["delta"], -0.02);
    assert_eq!(r["rows_added"][0]["valid_from"], t("01T18:00:00"));
    assert_eq!(r["rows_removed"][0]["valid_from"], t("02T00:00:00"));
    assert_eq!(r["rows_removed"][0]["range"], "high");

    let off = r["offsets"].as_array().unwrap();
    assert_eq!(off.len(), 2);
    let (low, high) = (&off[0], &off[1]);
    assert_eq!(low["range"], "low");
    // The 12:00 row holds until 02T06:00, the 06:00 row until 03T00:00: on the 10 s
    // grid the last differing time is 02T23:59:50.
    assert_eq!(low["affected"]["first"], t("01T12:00:00"));
    assert_eq!(low["affected"]["last"], t("02T23:59:50"));
    let days = low["days"].as_array().unwrap();
    // The last row's day is covered whole.
    assert_eq!(days.len(), 3);
    let per_day = 8640;
    for (d, day) in days.iter().zip(["2016-07-01", "2016-07-02", "2016-07-03"]) {
        assert_eq!(d["day"], day);
        assert_eq!(d["points"], per_day);
        assert_eq!(d["one_table_only"], 0);
    }
    // 07-01: O1 +0.05 from 12:00 (4320 of 8640 points).
    assert_eq!(days[0]["differing"], 4320);
    close(&days[0]["max_abs_nt"][0], 0.05);
    close(&days[0]["max_abs_nt"][1], 0.0);
    close(&days[0]["rms_nt"][0], 0.05 * 0.5f64.sqrt());
    // 07-02: O1 +0.05 until 06:00 (2160 points), then O2 −0.02 (6480 points).
    assert_eq!(days[1]["differing"], 8640);
    close(&days[1]["max_abs_nt"][0], 0.05);
    close(&days[1]["max_abs_nt"][1], 0.02);
    close(&days[1]["max_abs_nt"][2], 0.0);
    close(&days[1]["rms_nt"][0], 0.025);
    close(&days[1]["rms_nt"][1], 0.02 * 0.75f64.sqrt());
    assert_eq!(days[2]["differing"], 0);
    close(&days[2]["max_abs_nt"][0], 0.0);
    // The high rows added and removed change no offset.
    assert_eq!(high["range"], "high");
    assert!(high["affected"].is_null(), "{high}");
    assert_eq!(r["data_differs"], true);

    let o = fgmcal(&[Path::new("diff"), &old, &new]);
    let text = out(&o);
    assert_eq!(o.status.code(), Some(0), "{text}");
    assert!(
        text.contains(&format!(
            "changed low  {}: O1 1.25 -> 1.3",
            t("01T12:00:00")
        )),
        "{text}"
    );
    assert!(text.contains("DATA DIFFER"), "{text}");
    assert_eq!(
        code(&[Path::new("diff"), &old, &new, Path::new("--fail-on-diff")]),
        Some(1)
    );
}

#[test]
fn linear_table_ramp_peaks_at_the_changed_row() {
    let dir = support::tmpdir("diff-linear");
    let (old, new) = (dir.join("old.csv"), dir.join("new.csv"));
    let rows = |o1: f64| {
        vec![
            (t("01T00:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T01:00:00"), "low", o1, 2.0, 3.0),
            (t("01T02:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T00:00:00"), "high", 4.0, 5.0, 6.0),
        ]
    };
    table(&old, "1.1.0", "linear", &rows(1.0));
    table(&new, "1.1.0", "linear", &rows(1.05));
    let r = report(&old, &new);
    let low = &r["offsets"][0];
    // d(t) = 0.05 t/3600 s up to 01:00, back to 0 at 02:00; zero at the two ends.
    assert_eq!(low["affected"]["first"], t("01T00:00:10"));
    assert_eq!(low["affected"]["last"], t("01T01:59:50"));
    let day = &low["days"][0];
    assert_eq!(day["points"], 8640);
    assert_eq!(day["differing"], 719);
    let dmax = 1.05 - 1.0;
    close(&day["max_abs_nt"][0], dmax);
    // O2 and O3 are the same; O3 is never interpolated.
    close(&day["max_abs_nt"][1], 0.0);
    close(&day["max_abs_nt"][2], 0.0);
    let k2 = |n: u64| (1..=n).map(|k| (k * k) as f64).sum::<f64>();
    let sumsq = (dmax / 360.0).powi(2) * (k2(360) + k2(359));
    close(&day["rms_nt"][0], (sumsq / 8640.0).sqrt());
}

/// A day of samples: 8 S/s from 00:00 for `n` samples, every field a smooth
/// function of the sample, sample 10 fill in every vector.
fn day_data(date: NaiveDate, n: usize) -> DayData {
    let t0 = Tt2000::from_date(date).unwrap().0;
    let epoch: Vec<i64> = (0..n).map(|i| t0 + i as i64 * 125_000_000).collect();
    let vec = |k: f32| -> Vec<[f32; 4]> {
        (0..n)
            .map(|i| {
                if i == 10 {
                    return [-1e31; 4];
                }
                let x = i as f32;
                let b = [k + 0.01 * x, -k - 0.02 * x, 5.0 + k * (x * 1e-3).sin()];
                [
                    b[0],
                    b[1],
                    b[2],
                    (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt(),
                ]
            })
            .collect()
    };
    let epoch_state: Vec<i64> = (0..n / 240 + 1)
        .map(|i| t0 + i as i64 * 30_000_000_000)
        .collect();
    let ns = epoch_state.len();
    DayData {
        b_gse: vec(10.0),
        b_gsm: vec(11.0),
        b_dmpa: vec(12.0),
        b_bcs: vec(13.0),
        flag: vec![0; n],
        hirange: vec![0; n],
        bdeltahalf: vec![0.0625; n],
        stemp: vec![10.0; n],
        etemp: vec![20.0; n],
        mode: vec![8.0; n],
        epoch,
        r_gse: vec![[-60000.0, 1000.0, 2000.0, 60041.6]; ns],
        r_gsm: vec![[-60000.0, 900.0, 2100.0, 60043.5]; ns],
        rdeltahalf: vec![15.0; ns],
        epoch_state,
    }
}

fn id(level: Level, version: Version) -> ProductId {
    ProductId {
        spacecraft: Spacecraft::new(1).unwrap(),
        instrument: Instrument::Afg,
        level,
        date: NaiveDate::from_ymd_opt(2016, 7, 2).unwrap(),
        version,
    }
}

fn write(dir: &Path, id: &ProductId, data: DayData, format: Format) -> PathBuf {
    let meta = ProductMeta {
        generation_date: "20250101".into(),
        parents: vec!["NC>mms1_afg_srvy_l1_20160702_v1.0.0".into()],
        extra: vec![],
    };
    let p = build(id, data, &meta).unwrap();
    let path = dir.join(format!("{}.{}", id.logical_file_id(), format.ext()));
    dataset::write(&path, &p, format, &WriteOptions::default()).unwrap();
    path
}

const N: usize = 2000;

fn vector<'a>(r: &'a Value, quantity: &str) -> &'a Value {
    r["vectors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["old_name"].as_str().unwrap().contains(quantity))
        .unwrap_or_else(|| panic!("no {quantity} in {r}"))
}

#[test]
fn one_perturbed_sample_is_found_with_its_exact_difference() {
    let dir = support::tmpdir("diff-product");
    let date = NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let old = write(
        &dir,
        &id(Level::L2pre, Version(1, 1, 0)),
        day_data(date, N),
        Format::Nc,
    );
    // NEW: another table version (file name, Data_version), b_gse x of sample 1234
    // +0.25 nT, b_dmpa of sample 20 fill, three flags set, the last five samples gone.
    let mut d = day_data(date, N);
    let before = d.b_gse[1234][0];
    d.b_gse[1234][0] += 0.25;
    let after = d.b_gse[1234][0];
    let t_1234 = d.epoch[1234];
    d.b_dmpa[20] = [-1e31; 4];
    for i in [100, 101, 500] {
        d.flag[i] = 1 << 8;
    }
    for v in [&mut d.b_gse, &mut d.b_gsm, &mut d.b_dmpa, &mut d.b_bcs] {
        v.truncate(N - 5);
    }
    for v in [&mut d.bdeltahalf, &mut d.stemp, &mut d.etemp, &mut d.mode] {
        v.truncate(N - 5);
    }
    d.flag.truncate(N - 5);
    d.hirange.truncate(N - 5);
    d.epoch.truncate(N - 5);
    let new = write(&dir, &id(Level::L2pre, Version(1, 2, 0)), d, Format::Nc);

    let r = report(&old, &new);
    assert_eq!(r["kind"], "product");
    assert_eq!(r["old_data_version"], "1.1.0");
    assert_eq!(r["new_data_version"], "1.2.0");
    let g = r["globals_changed"].as_array().unwrap();
    for name in ["Data_version", "Logical_file_id"] {
        assert!(g.iter().any(|x| x == name), "{g:?}");
    }
    assert_eq!(r["samples"]["matched"], N - 5);
    assert_eq!(r["samples"]["only_old"], 5);
    assert_eq!(r["samples"]["only_new"], 0);
    assert!(
        r["variables_only_old"].as_array().unwrap().is_empty(),
        "{r}"
    );

    let gse = vector(&r, "_b_gse_");
    assert_eq!(gse["old_name"], "mms1_afg_b_gse_srvy_l2pre");
    assert_eq!(gse["new_name"], "mms1_afg_b_gse_srvy_l2pre");
    assert_eq!(gse["compared"], N - 5);
    assert_eq!(gse["only_old"], 5);
    assert_eq!(gse["differing"], 1);
    assert_eq!(gse["fill_changed"], 0);
    let x = &gse["components"][0];
    assert_eq!(x["component"], "x");
    // The stored float32 values, differenced in f64; sample 10 is fill in both.
    assert_eq!(
        x["max_abs_nt"].as_f64().unwrap(),
        f64::from(after) - f64::from(before)
    );
    assert_eq!(x["n"], N - 5 - 1);
    let when = Tt2000(t_1234).to_string();
    assert_eq!(x["max_at"], when.as_str());
    close(
        &x["rms_nt"],
        (f64::from(after) - f64::from(before)) / ((N - 6) as f64).sqrt(),
    );
    for c in 1..4 {
        assert_eq!(gse["components"][c]["max_abs_nt"], 0.0);
    }
    assert_eq!(gse["affected"]["first"], when.as_str());
    assert_eq!(gse["affected"]["last"], when.as_str());
    let dmpa = vector(&r, "_b_dmpa_");
    assert_eq!(dmpa["fill_changed"], 1);
    assert_eq!(dmpa["differing"], 1);
    assert_eq!(vector(&r, "_b_gsm_")["differing"], 0);
    assert_eq!(vector(&r, "_b_bcs_")["differing"], 0);

    let f = &r["flag"];
    assert_eq!(f["changed"], 3);
    assert_eq!(
        f["affected"]["first"],
        Tt2000(d_epoch(date, 100)).to_string()
    );
    assert_eq!(
        f["affected"]["last"],
        Tt2000(d_epoch(date, 500)).to_string()
    );
    assert_eq!(r["data_differs"], true);

    let o = fgmcal(&[Path::new("diff"), &old, &new]);
    let text = out(&o);
    assert!(
        text.contains("mms1_afg_b_gse_srvy_l2pre: 1 of 1995 samples differ"),
        "{text}"
    );
    assert!(
        text.contains("mms1_afg_flag_srvy_l2pre: 3 of 1995 samples changed"),
        "{text}"
    );
    assert_eq!(
        code(&[Path::new("diff"), &old, &new, Path::new("--fail-on-diff")]),
        Some(1)
    );
}

fn d_epoch(date: NaiveDate, i: usize) -> i64 {
    Tt2000::from_date(date).unwrap().0 + i as i64 * 125_000_000
}

#[test]
fn identical_files_and_one_product_in_three_formats_do_not_differ() {
    let dir = support::tmpdir("diff-same");
    let date = NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let pid = id(Level::L2pre, Version(1, 1, 0));
    let nc = write(&dir, &pid, day_data(date, N), Format::Nc);
    let cdf = write(&dir, &pid, day_data(date, N), Format::Cdf);
    let h5 = write(&dir, &pid, day_data(date, N), Format::H5);
    let copy = dir.join("copy.nc");
    std::fs::copy(&nc, &copy).unwrap();
    let fail = Path::new("--fail-on-diff");
    for other in [&copy, &cdf, &h5] {
        let r = report(&nc, other);
        assert_eq!(r["data_differs"], false, "{}: {r}", other.display());
        assert_eq!(r["metadata_differs"], false, "{}: {r}", other.display());
        assert_eq!(r["samples"]["matched"], N);
        assert_eq!(r["vectors"].as_array().unwrap().len(), 4);
        assert_eq!(vector(&r, "_b_gse_")["compared"], N);
        assert_eq!(r["flag"]["changed"], 0);
        assert_eq!(code(&[Path::new("diff"), &nc, other, fail]), Some(0));
    }
    let tab = dir.join("t.csv");
    table(
        &tab,
        "1.1.0",
        "step",
        &[
            (t("01T00:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T00:00:00"), "high", 1.0, 2.0, 3.0),
        ],
    );
    let t2 = dir.join("t2.csv");
    std::fs::copy(&tab, &t2).unwrap();
    let r = report(&tab, &t2);
    assert_eq!(r["data_differs"], false, "{r}");
    assert_eq!(r["metadata_differs"], false, "{r}");
    assert_eq!(r["offsets"][0]["days"][0]["points"], 8640);
    assert_eq!(code(&[Path::new("diff"), &tab, &t2, fail]), Some(0));
    let o = fgmcal(&[Path::new("diff"), &tab, &t2]);
    assert!(
        out(&o).contains("no data difference; metadata the same"),
        "{}",
        out(&o)
    );
}

#[test]
fn an_l2_product_pairs_with_its_l2pre_by_quantity() {
    let dir = support::tmpdir("diff-level");
    let date = NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let pre = write(
        &dir,
        &id(Level::L2pre, Version(1, 1, 0)),
        day_data(date, N),
        Format::Nc,
    );
    let l2 = write(
        &dir,
        &id(Level::L2, Version(1, 1, 0)),
        day_data(date, N),
        Format::Cdf,
    );
    let r = report(&pre, &l2);
    assert_eq!(r["data_differs"], false, "{r}");
    let gse = vector(&r, "_b_gse_");
    assert_eq!(gse["old_name"], "mms1_afg_b_gse_srvy_l2pre");
    assert_eq!(gse["new_name"], "mms1_fgm_b_gse_srvy_l2");
    assert_eq!(r["flag"]["new_name"], "mms1_fgm_flag_srvy_l2");
    assert!(
        r["variables_only_new"].as_array().unwrap().is_empty(),
        "{r}"
    );
    assert_eq!(r["metadata_differs"], true);
    // Metadata alone fails --fail-on-diff unless told to ignore it.
    let fail = Path::new("--fail-on-diff");
    assert_eq!(code(&[Path::new("diff"), &pre, &l2, fail]), Some(1));
    let ignore = Path::new("--ignore-metadata");
    assert_eq!(code(&[Path::new("diff"), &pre, &l2, fail, ignore]), Some(0));
}

#[test]
fn unlike_missing_and_broken_files_are_named() {
    let dir = support::tmpdir("diff-errors");
    let date = NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let nc = write(
        &dir,
        &id(Level::L2pre, Version(1, 1, 0)),
        day_data(date, 50),
        Format::Nc,
    );
    let csv = dir.join("t.csv");
    table(
        &csv,
        "1.1.0",
        "step",
        &[
            (t("01T00:00:00"), "low", 1.0, 2.0, 3.0),
            (t("01T00:00:00"), "high", 1.0, 2.0, 3.0),
        ],
    );
    let diff = Path::new("diff");

    let o = fgmcal(&[diff, &csv, &nc]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        out(&o).contains(&format!(
            "OLD ({}) is a table and NEW ({}) is a product: compare like with like",
            csv.display(),
            nc.display()
        )),
        "{}",
        out(&o)
    );
    let missing = dir.join("missing.nc");
    let o = fgmcal(&[diff, &nc, &missing]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        out(&o).contains(&format!("NEW: {}: no such file", missing.display())),
        "{}",
        out(&o)
    );
    let junk = dir.join("junk.nc");
    std::fs::write(&junk, "not a product").unwrap();
    let o = fgmcal(&[diff, &junk, &nc]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        out(&o).contains(&format!("OLD: {}", junk.display())),
        "{}",
        out(&o)
    );
    let bad = dir.join("bad.csv");
    std::fs::write(
        &bad,
        "# sc: mms1\n# inst: afg\n# version: 1.0.0\nvalid_from_utc,range\n",
    )
    .unwrap();
    let o = fgmcal(&[diff, &csv, &bad]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        out(&o).contains(&format!("NEW: {}: line", bad.display())),
        "{}",
        out(&o)
    );
}

/// 2016-07-03 of the committed archive through the whole chain (`fgmcal reprocess
/// --from/--to`, nc and cdf; a few seconds), once per test binary.
fn real_out() -> &'static Path {
    static OUT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    OUT.get_or_init(|| {
        let root = support::tmpdir("diff-real").join("out");
        let l1 = support::truth::testdata().join("l1");
        let o = support::spawn::command(env!("CARGO_BIN_EXE_fgmcal"))
            .arg("reprocess")
            .arg("--l1")
            .arg(&l1)
            .arg("--out")
            .arg(&root)
            .args([
                "--from",
                "2016-07-03",
                "--to",
                "2016-07-03",
                "--format",
                "nc,cdf",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", out(&o));
        root
    })
}

#[test]
fn real_products_one_sample_changed_and_other_format_and_level() {
    let root = real_out();
    let l2 = |ext: &str| {
        root.join(format!(
            "mms1/fgm/srvy/l2/2016/07/mms1_fgm_srvy_l2_20160703_v1.2.0.{ext}"
        ))
    };
    let pre = root.join("mms1/afg/srvy/l2pre/2016/07/mms1_afg_srvy_l2pre_20160703_v1.1.0.nc");
    let (nc, cdf) = (l2("nc"), l2("cdf"));
    let r = report(&nc, &cdf);
    assert_eq!(r["data_differs"], false, "{r}");
    assert_eq!(r["metadata_differs"], false, "{r}");
    let n = r["samples"]["matched"].as_u64().unwrap();
    assert!(n > 60_000, "{n} samples");

    // y of b_gsm at the middle sample +0.125 nT, everything else as read.
    let mut p = dataset::read_nc(&nc).unwrap();
    let epoch = match &p.var("Epoch").unwrap().data {
        dataset::PData::Tt2000(x) => x.clone(),
        other => panic!("Epoch is {}", other.type_name()),
    };
    let k = epoch.len() / 2;
    let name = "mms1_fgm_b_gsm_srvy_l2";
    let v = p.vars.iter_mut().find(|v| v.name == name).unwrap();
    let dataset::PData::F32(x) = &mut v.data else {
        panic!("{name} is not float32")
    };
    let before = x[4 * k + 1];
    assert!(before.abs() < 1e5, "sample {k} is fill");
    x[4 * k + 1] += 0.125;
    let after = x[4 * k + 1];
    let dir = support::tmpdir("diff-real-perturbed");
    let changed = dir.join("changed.nc");
    dataset::write(&changed, &p, Format::Nc, &WriteOptions::default()).unwrap();
    let r = report(&nc, &changed);
    assert_eq!(r["metadata_differs"], false, "{r}");
    assert!(r["others_changed"].as_array().unwrap().is_empty(), "{r}");
    assert_eq!(r["flag"]["changed"], 0);
    let gsm = vector(&r, "_b_gsm_");
    assert_eq!(gsm["differing"], 1);
    let y = &gsm["components"][1];
    assert_eq!(
        y["max_abs_nt"].as_f64().unwrap(),
        f64::from(after) - f64::from(before)
    );
    let when = Tt2000(epoch[k]).to_string();
    assert_eq!(y["max_at"], when.as_str());
    assert_eq!(gsm["affected"]["first"], when.as_str());
    assert_eq!(gsm["affected"]["last"], when.as_str());
    for q in ["_b_gse_", "_b_dmpa_", "_b_bcs_"] {
        assert_eq!(vector(&r, q)["differing"], 0, "{q}");
    }

    // L2pre against L2 of the day: the variables pair by quantity; the tables differ.
    let r = report(&pre, &nc);
    assert_eq!(r["vectors"].as_array().unwrap().len(), 4);
    assert_eq!(vector(&r, "_b_gse_")["new_name"], "mms1_fgm_b_gse_srvy_l2");
    assert!(vector(&r, "_b_gse_")["differing"].as_u64().unwrap() > 0);
    assert!(
        r["variables_only_old"].as_array().unwrap().is_empty(),
        "{r}"
    );
    assert!(
        r["variables_only_new"].as_array().unwrap().is_empty(),
        "{r}"
    );
    assert_eq!(r["old_data_version"], "1.1.0");
    assert_eq!(r["new_data_version"], "1.2.0");
}

#[test]
fn real_final_table_one_row_changed_ramps_between_its_neighbours() {
    use fgmcal::io::calcsv;
    use fgmcal::types::FieldRange;
    // The final block of 2–3 July (its preliminary one is v1.1.0).
    let old = real_out().join("mms1/afg/cal/mms1_afg_cal_20160702_v1.2.0.csv");
    let mut tab = calcsv::read(&old).unwrap();
    assert_eq!(tab.header_value("offset_interpolation"), Some("linear"));
    let day = NaiveDate::from_ymd_opt(2016, 7, 3).unwrap();
    let on_day = |t: Tt2000| t.utc_date().unwrap() == day;
    let low: Vec<usize> = (0..tab.rows.len())
        .filter(|&i| tab.rows[i].range == FieldRange::Low)
        .collect();
    // A low row whose neighbours are on the same day, so only that day changes.
    let w = low
        .windows(3)
        .filter(|w| w.iter().all(|&i| on_day(tab.rows[i].valid_from)))
        .nth(2)
        .unwrap()
        .to_vec();
    let (prev, row, next) = (
        tab.rows[w[0]].valid_from.0,
        tab.rows[w[1]].valid_from.0,
        tab.rows[w[2]].valid_from.0,
    );
    let o1 = tab.rows[w[1]].params.o[0];
    tab.rows[w[1]].params.o[0] = o1 + 0.05;
    let delta = (o1 + 0.05) - o1;
    // The hash of the rows no longer holds: a hand-edited table has none.
    tab.header.retain(|(k, _)| k != calcsv::DATA_HASH_KEY);
    let dir = support::tmpdir("diff-real-table");
    let new = dir.join("edited.csv");
    std::fs::write(&new, calcsv::format(&tab).unwrap()).unwrap();

    let r = report(&old, &new);
    let ch = r["rows_changed"].as_array().unwrap();
    assert_eq!(ch.len(), 1, "{ch:?}");
    assert_eq!(ch[0]["valid_from_tt2000"], row);
    assert_eq!(ch[0]["columns"][0]["column"], "O1");
    assert_eq!(ch[0]["columns"][0]["delta"].as_f64().unwrap(), delta);
    assert!(r["rows_added"].as_array().unwrap().is_empty());
    assert!(r["rows_removed"].as_array().unwrap().is_empty());

    // Evaluated every 10 s from midnight and at each row: the first time after the
    // previous row, the last before the next; the largest difference at the row.
    let step = 10_000_000_000i64;
    let d0 = Tt2000::from_date(day).unwrap().0;
    let after_prev = d0 + ((prev - d0) / step + 1) * step;
    let before_next = d0 + ((next - d0 - 1) / step) * step;
    let low_r = &r["offsets"][0];
    assert_eq!(low_r["range"], "low");
    assert_eq!(low_r["affected"]["first_tt2000"], after_prev.min(row));
    assert_eq!(low_r["affected"]["last_tt2000"], before_next.max(row));
    for d in low_r["days"].as_array().unwrap() {
        if d["day"] == day.to_string().as_str() {
            assert_eq!(d["max_abs_nt"][0].as_f64().unwrap(), delta.abs());
            assert_eq!(d["max_abs_nt"][1], 0.0);
            assert_eq!(d["max_abs_nt"][2], 0.0);
            assert!(d["differing"].as_u64().unwrap() > 0);
        } else {
            assert_eq!(d["differing"], 0, "{d}");
            assert_eq!(d["max_abs_nt"][0], 0.0, "{d}");
        }
    }
    assert!(r["offsets"][1]["affected"].is_null());
}
