//! Bad-input corpus through the binary: for every case of `tests/corpus`, an
//! archive of good days plus the bad file goes through `fgmcal validate` and
//! `fgmcal reprocess`. Each must give the case's specific error or warning (rule
//! id, file, variable), and never a panic, a hang, a partial file in the output
//! tree, or a silently different product for the good days.
//!
//! "The same" for the good days, when a bad day is refused or accepted with
//! warnings (docs/reliability.md):
//! - L2pre of a good day whose orbits share nothing with the bad day's orbits and
//!   that is not its neighbour: the same data (`data_sha256`) as the clean run.
//! - Every other good-day product (L2pre near the bad day, all L2: the final
//!   table is fitted across orbits): it may differ, but only together with a
//!   recorded difference: another table (SHA-256) or other L1 inputs in its
//!   provenance, and the run's report names the refused file. L2 also stays
//!   within `L2_TOLERANCE_NT` of the clean run.
//!
//! Refused days make the same archive as a gap, so their reprocess runs start
//! from one gap run's output tree and must find everything up to date.

use crate::corpus::{self, Case, Expect, Place};
use crate::support;
use fgmcal::provenance::Record;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_fgmcal");
/// The archive: four days of the committed test archive; the third is the bad one.
const DAYS: [&str; 4] = ["20160701", "20160702", "20160703", "20160704"];
const BAD: &str = "20160703";
/// Good days whose L2pre must be identical to the clean run whatever the bad day holds.
const STRICT_L2PRE: [&str; 1] = ["20160701"];
/// Largest change of a good day's L2 DMPA field when the bad day changes the fit:
/// about 1.5x the largest measured, 0.162 nT (the gap run, 20160704, the day after
/// the refused one; printed per case with --nocapture).
const L2_TOLERANCE_NT: f64 = 0.25;
const VALIDATE_TIMEOUT: Duration = Duration::from_secs(120);
const REPROCESS_TIMEOUT: Duration = Duration::from_secs(400);
const WORKERS: usize = 3;

/// In-process HDF5 and NetCDF calls of the workers, one at a time: libhdf5 is not
/// thread-safe, and the hdf5 and netcdf crates do not share a lock.
static H5: Mutex<()> = Mutex::new(());

fn h5<T>(f: impl FnOnce() -> T) -> T {
    let _g = H5.lock().unwrap_or_else(|e| e.into_inner());
    f()
}

fn testdata() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/sim1x/l1")
}
fn l1_rel(date: &str) -> String {
    format!(
        "mms1/afg/srvy/l1/{}/{}/mms1_afg_srvy_l1_{date}_v1.0.0.nc",
        &date[..4],
        &date[4..6]
    )
}
const PRIOR_REL: &str = "mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv";

struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    secs: f64,
}

impl Run {
    fn json(&self) -> Value {
        serde_json::from_str(&self.stdout)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}\n{}", self.stdout, self.stderr))
    }
}

/// Run the binary with a timeout; a hang or a panic is a failure of the case.
fn run(args: &[&str]) -> Result<Run, String> {
    let t = Instant::now();
    let timeout = if args[0] == "reprocess" {
        REPROCESS_TIMEOUT
    } else {
        VALIDATE_TIMEOUT
    };
    // Spawned under the HDF5 lock: a child forked while another worker has an HDF5
    // file open would inherit its descriptor and its file lock.
    let mut child = h5(|| {
        support::spawn::command(BIN)
            .args(args)
            .env("SOURCE_DATE_EPOCH", "1500000000")
            .env("RUST_BACKTRACE", "0")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
    })
    .map_err(|e| format!("spawn: {e}"))?;
    let mut so = child.stdout.take().unwrap();
    let mut se = child.stderr.take().unwrap();
    let ho = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut so, &mut s).ok();
        s
    });
    let he = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut se, &mut s).ok();
        s
    });
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
            break s;
        }
        if t.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("HANG: {args:?} still running after {timeout:?}"));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let r = Run {
        code: status.code(),
        stdout: ho.join().unwrap_or_default(),
        stderr: he.join().unwrap_or_default(),
        secs: t.elapsed().as_secs_f64(),
    };
    if r.code.is_none() || r.code == Some(101) || r.stderr.contains("panicked") {
        return Err(format!(
            "CRASH: {args:?} exit {:?}\n{}",
            r.code,
            r.stderr.lines().take(20).collect::<Vec<_>>().join("\n")
        ));
    }
    Ok(r)
}

fn link_or_copy(from: &Path, to: &Path) {
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    if std::fs::hard_link(from, to).is_err() {
        std::fs::copy(from, to).unwrap();
    }
}

fn copy_tree(from: &Path, to: &Path) {
    for p in support::files_under(from) {
        let q = to.join(p.strip_prefix(from).unwrap());
        std::fs::create_dir_all(q.parent().unwrap()).unwrap();
        std::fs::copy(&p, &q).unwrap();
    }
}

fn files(d: &Path, v: &mut Vec<PathBuf>) {
    v.extend(support::files_under(d));
}

/// No temporary file of `io::atomic` (`.<name>.<pid>.tmp`) and no lock left behind.
fn no_partial(out: &Path) -> Result<(), String> {
    let mut v = Vec::new();
    files(out, &mut v);
    for p in v {
        let n = p.file_name().unwrap().to_string_lossy();
        if fgmcal::io::atomic::is_temp_name(&n) {
            return Err(format!("PARTIAL: {} left in the output tree", p.display()));
        }
    }
    Ok(())
}

/// The archive of the good days, without the bad day's file when `with_bad`
/// is false; the prior always.
fn good_archive(dir: &Path, with_bad: bool) -> PathBuf {
    let root = dir.join("l1");
    for d in DAYS {
        if d != BAD || with_bad {
            link_or_copy(&testdata().join(l1_rel(d)), &root.join(l1_rel(d)));
        }
    }
    link_or_copy(&testdata().join(PRIOR_REL), &root.join(PRIOR_REL));
    root
}

/// One product of a run: its provenance and the data the checks compare.
struct Prod {
    path: PathBuf,
    record: Record,
    epoch: Vec<i64>,
    dmpa: Vec<f32>,
    flags: Vec<u32>,
}

fn read_prod(path: &Path) -> Prod {
    use fgmcal::io::dataset::PData;
    let p = fgmcal::io::dataset::read_nc(path).unwrap();
    let record: Record =
        serde_json::from_str(&p.global_text("fgmcal_provenance").unwrap()).unwrap();
    let find = |suffix: &str| {
        p.vars
            .iter()
            .find(|v| v.name.contains(suffix))
            .unwrap_or_else(|| panic!("{}: no {suffix}", path.display()))
    };
    let PData::Tt2000(epoch) = find("Epoch").data.clone() else {
        panic!("Epoch type")
    };
    let PData::F32(dmpa) = find("_b_dmpa_").data.clone() else {
        panic!("dmpa type")
    };
    let PData::U32(flags) = find("_flag_").data.clone() else {
        panic!("flag type")
    };
    Prod {
        path: path.to_path_buf(),
        record,
        epoch,
        dmpa,
        flags,
    }
}

/// The live products of an output tree by (level, yyyymmdd).
fn products(out: &Path) -> BTreeMap<(String, String), Prod> {
    let mut v = Vec::new();
    files(out, &mut v);
    let mut m = BTreeMap::new();
    for p in v {
        let rel = p.strip_prefix(out).unwrap().to_string_lossy().into_owned();
        if rel.starts_with("superseded") || p.extension().is_none_or(|e| e != "nc") {
            continue;
        }
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let f: Vec<&str> = name.split('_').collect();
        if f.len() == 6 && (f[3] == "l2pre" || f[3] == "l2") {
            m.insert((f[3].to_string(), f[4].to_string()), h5(|| read_prod(&p)));
        }
    }
    m
}

/// Largest |ΔB| over the values both products hold; infinite if the times differ
/// or no value is in both (nothing compared is no evidence of "the same").
fn max_diff(a: &Prod, b: &Prod) -> f64 {
    if a.epoch != b.epoch {
        return f64::INFINITY;
    }
    let d: Vec<f64> = a
        .dmpa
        .iter()
        .zip(&b.dmpa)
        .filter(|(x, y)| **x > -1e30 && **y > -1e30 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .collect();
    if d.is_empty() {
        return f64::INFINITY;
    }
    d.into_iter().fold(0.0, f64::max)
}

/// The good days' products of `out` against the clean run (module doc).
fn same_good_days(
    base: &BTreeMap<(String, String), Prod>,
    out: &Path,
    what: &str,
) -> Result<(), String> {
    let now = products(out);
    for ((level, date), b) in base {
        if date == BAD {
            continue;
        }
        let Some(p) = now.get(&(level.clone(), date.clone())) else {
            return Err(format!("{what}: no {level} product for good day {date}"));
        };
        let (r, s) = (&p.record, &b.record);
        if r.data_sha256 == s.data_sha256 {
            continue;
        }
        if level == "l2pre" && STRICT_L2PRE.contains(&date.as_str()) {
            return Err(format!(
                "{what}: L2pre of {date} differs from the clean run, though its orbits hold no bad day"
            ));
        }
        let table = |x: &Record| {
            x.tables
                .iter()
                .map(|t| t.sha256.clone())
                .collect::<Vec<_>>()
        };
        if r.inputs == s.inputs && table(r) == table(s) {
            return Err(format!(
                "{what}: SILENT: {level} {date} differs from the clean run with the same inputs and table ({})",
                p.path.display()
            ));
        }
        if level == "l2" {
            let d = max_diff(p, b);
            println!("{what}: L2 {date} moved by {d:.4} nT from the clean run");
            if d > L2_TOLERANCE_NT && std::env::var_os("FGMCAL_CORPUS_KEEP").is_some() {
                for (k, (x, y)) in p.dmpa.iter().zip(&b.dmpa).enumerate() {
                    if *x > -1e30 && *y > -1e30 && (x - y).abs() as f64 > L2_TOLERANCE_NT {
                        println!(
                            "  {date} {k}: t {} now {x} clean {y} flags {:#x}/{:#x}",
                            fgmcal::time::Tt2000(p.epoch[k / 4]),
                            p.flags[k / 4],
                            b.flags[k / 4]
                        );
                    }
                }
            }
            if d > L2_TOLERANCE_NT {
                return Err(format!(
                    "{what}: L2 {date} moved by {d:.3} nT from the clean run (> {L2_TOLERANCE_NT})"
                ));
            }
        }
    }
    Ok(())
}

/// The validate report's entry for `path`.
fn file_entry<'a>(v: &'a Value, path: &Path) -> Option<&'a Value> {
    v["files"]
        .as_array()?
        .iter()
        .find(|f| f["path"].as_str() == Some(&path.display().to_string()))
}

fn has_issue(list: &Value, rule: &str, variable: &str, path: &Path) -> bool {
    list.as_array().is_some_and(|a| {
        a.iter().any(|e| {
            e["rule"] == rule
                && e["variable"] == variable
                && e["file"].as_str() == Some(&path.display().to_string())
        })
    })
}

struct Fixture {
    dir: PathBuf,
    baseline: BTreeMap<(String, String), Prod>,
    baseline_out: PathBuf,
    gap_out: PathBuf,
    /// Warnings the good bad-day file itself gives (the simulator fills samples).
    own_warnings: BTreeSet<(String, String)>,
}

fn reprocess(l1: &Path, out: &Path) -> Result<Run, String> {
    run(&[
        "reprocess",
        "--l1",
        &l1.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--format",
        "nc",
        "--json",
    ])
}

fn validate(l1: &Path) -> Result<Run, String> {
    run(&["validate", "--json", &l1.display().to_string()])
}

fn report_instrument(r: &Run) -> Value {
    r.json()["instruments"][0].clone()
}

/// Check one case; every failure is a message.
/// `rel` with the CDF extension in place of `.nc` (contract §2a).
fn as_cdf(rel: &str) -> String {
    match rel.strip_suffix(".nc") {
        Some(stem) => format!("{stem}.cdf"),
        None => rel.to_string(),
    }
}

/// Check one case (its CDF encoding where `cdf`, among NetCDF-4 good days).
fn check_case(
    fx: &Fixture,
    c: &Case,
    k: usize,
    worker_gap_out: &Path,
    cdf: bool,
) -> Result<String, String> {
    let dir = fx
        .dir
        .join(format!("case{k:03}{}", if cdf { "-cdf" } else { "" }));
    let _ = std::fs::remove_dir_all(&dir);
    let with_bad = !matches!(c.place, Place::BadDay);
    let root = good_archive(&dir, with_bad);
    let enc = |rel: String| if cdf { as_cdf(&rel) } else { rel };
    let target = match &c.place {
        Place::BadDay => root.join(enc(l1_rel(BAD))),
        Place::Prior => root.join(PRIOR_REL),
        Place::Extra(rel) => root.join(enc(rel.clone())),
    };
    if target.exists() {
        std::fs::remove_file(&target).unwrap();
    }
    std::fs::create_dir_all(target.parent().unwrap()).unwrap();
    match (cdf, &c.build_cdf) {
        (false, _) => h5(|| (c.build)(&target)),
        (true, Some(b)) => b(&target),
        (true, None) => return Err(format!("{}: no CDF encoding", c.name)),
    }
    let what = &c.name;
    let v = validate(&root)?;
    let vj = v.json();
    let mut timing = format!("validate {:.1} s", v.secs);
    match &c.expect {
        Expect::Rejected { rule, variable } => {
            if v.code != Some(1) {
                return Err(format!("{what}: validate exit {:?}, expected 1", v.code));
            }
            let e = file_entry(&vj, &target).ok_or(format!("{what}: not in validate"))?;
            if !has_issue(&e["errors"], rule, variable, &target) {
                return Err(format!(
                    "{what}: validate lacks {variable}: {rule}: {}",
                    e["errors"]
                ));
            }
            // Reprocess from the gap run: the refused day is a gap, all else up to date.
            let r = reprocess(&root, worker_gap_out)?;
            timing += &format!(", reprocess {:.1} s", r.secs);
            no_partial(worker_gap_out)?;
            if r.code != Some(1) {
                return Err(format!("{what}: reprocess exit {:?}, expected 1", r.code));
            }
            let j = r.json();
            let needle = format!("{}: {variable}: {rule}: ", target.display());
            let named = j["errors"].as_array().unwrap().iter().any(|e| {
                e.as_str()
                    .is_some_and(|s| s.contains(&needle) && s.contains("(fix: "))
            });
            if !named {
                return Err(format!(
                    "{what}: reprocess errors lack '{needle}… (fix: …)': {}",
                    j["errors"]
                ));
            }
            let i = &j["instruments"][0];
            if !has_issue(
                &i["inputs"]["rejected"][0]["errors"],
                rule,
                variable,
                &target,
            ) {
                return Err(format!("{what}: not in inputs.rejected: {}", i["inputs"]));
            }
            if i["products_written"] != 0 || i["offsets_skipped"] != i["orbits"] {
                return Err(format!(
                    "{what}: the good days were not all up to date with the gap run: {i}"
                ));
            }
            check_accounting(i, what)?;
        }
        Expect::Warned {
            rule,
            variable,
            flag,
        } => {
            if v.code != Some(0) {
                return Err(format!("{what}: validate exit {:?}: {}", v.code, v.stdout));
            }
            let e = file_entry(&vj, &target).ok_or(format!("{what}: not in validate"))?;
            if !has_issue(&e["warnings"], rule, variable, &target) {
                return Err(format!(
                    "{what}: validate lacks warning {variable}: {rule}: {}",
                    e["warnings"]
                ));
            }
            let out = dir.join("out");
            let r = reprocess(&root, &out)?;
            timing += &format!(", reprocess {:.1} s", r.secs);
            no_partial(&out)?;
            if r.code != Some(0) {
                return Err(format!("{what}: reprocess exit {:?}: {}", r.code, r.stdout));
            }
            let i = report_instrument(&r);
            if !has_issue(&i["inputs"]["warnings"], rule, variable, &target) {
                return Err(format!(
                    "{what}: reprocess report lacks the warning: {}",
                    i["inputs"]["warnings"]
                ));
            }
            check_accounting(&i, what)?;
            more_flags(fx, &out, *flag, what)?;
            same_good_days(&fx.baseline, &out, what)?;
            let _ = std::fs::remove_dir_all(&out);
        }
        Expect::CrossFile {
            rule,
            variable,
            flag,
        } => {
            let e = file_entry(&vj, &target).ok_or(format!("{what}: not in validate"))?;
            if v.code != Some(0) || !warnings_of(e).is_subset(&fx.own_warnings) {
                return Err(format!("{what}: validate exit {:?}: {e}", v.code));
            }
            let out = dir.join("out");
            let r = reprocess(&root, &out)?;
            timing += &format!(", reprocess {:.1} s", r.secs);
            no_partial(&out)?;
            let i = report_instrument(&r);
            let named = i["inputs"]["warnings"].as_array().unwrap().iter().any(|w| {
                w["rule"] == *rule
                    && w["variable"] == *variable
                    && w["detail"]
                        .as_str()
                        .is_some_and(|d| d.contains(&target.display().to_string()))
            });
            if r.code != Some(0) || !named {
                return Err(format!(
                    "{what}: reprocess exit {:?}, warnings {}",
                    r.code, i["inputs"]["warnings"]
                ));
            }
            check_accounting(&i, what)?;
            more_flags(fx, &out, *flag, what)?;
            same_good_days(&fx.baseline, &out, what)?;
            let _ = std::fs::remove_dir_all(&out);
        }
        Expect::Accepted => {
            let e = file_entry(&vj, &target).ok_or(format!("{what}: not in validate"))?;
            let got = warnings_of(e);
            if v.code != Some(0) || !got.is_subset(&fx.own_warnings) {
                return Err(format!(
                    "{what}: validate exit {:?}, warnings {got:?}: {}",
                    v.code, e
                ));
            }
            let out = dir.join("out");
            let r = reprocess(&root, &out)?;
            timing += &format!(", reprocess {:.1} s", r.secs);
            no_partial(&out)?;
            if r.code != Some(0) {
                return Err(format!("{what}: reprocess exit {:?}: {}", r.code, r.stdout));
            }
            check_accounting(&report_instrument(&r), what)?;
            same_good_days(&fx.baseline, &out, what)?;
            if c.name == "control/rewritten" {
                // The same values through another writer: the same products, every day.
                let now = products(&out);
                for (k, b) in &fx.baseline {
                    if now.get(k).map(|p| &p.record.data_sha256) != Some(&b.record.data_sha256) {
                        return Err(format!("{what}: {k:?} differs from the clean run"));
                    }
                }
            }
            let _ = std::fs::remove_dir_all(&out);
        }
        Expect::Ignored => {
            if v.code != Some(0) {
                return Err(format!("{what}: validate exit {:?}", v.code));
            }
            let listed = vj["ignored"]
                .as_array()
                .unwrap()
                .iter()
                .any(|i| i["path"].as_str() == Some(&target.display().to_string()));
            if !listed {
                return Err(format!("{what}: not listed as ignored: {}", vj["ignored"]));
            }
            let out = dir.join("out");
            copy_tree(&fx.baseline_out, &out);
            let r = reprocess(&root, &out)?;
            timing += &format!(", reprocess {:.1} s", r.secs);
            no_partial(&out)?;
            let i = report_instrument(&r);
            if r.code != Some(0) || i["products_written"] != 0 {
                return Err(format!("{what}: reprocess exit {:?}: {i}", r.code));
            }
            let _ = std::fs::remove_dir_all(&out);
        }
        Expect::PriorRejected { variable } => {
            if v.code != Some(1) {
                return Err(format!("{what}: validate exit {:?}", v.code));
            }
            let e = file_entry(&vj, &target).ok_or(format!("{what}: not in validate"))?;
            if !has_issue(&e["errors"], "prior_calibration", variable, &target) {
                return Err(format!(
                    "{what}: validate lacks {variable}: {}",
                    e["errors"]
                ));
            }
            let out = dir.join("out");
            let r = reprocess(&root, &out)?;
            timing += &format!(", reprocess {:.1} s", r.secs);
            no_partial(&out)?;
            let j = r.json();
            let needle = format!("{}: {variable}: prior_calibration: ", target.display());
            let named = j["errors"]
                .as_array()
                .unwrap()
                .iter()
                .any(|e| e.as_str().is_some_and(|s| s.contains(&needle)));
            if r.code != Some(1) || !named {
                return Err(format!(
                    "{what}: reprocess exit {:?}, errors {} (want '{needle}')",
                    r.code, j["errors"]
                ));
            }
            if !products(&out).is_empty() {
                return Err(format!("{what}: products written without a valid prior"));
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(timing)
}

fn warnings_of(e: &Value) -> BTreeSet<(String, String)> {
    e["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            (
                w["rule"].as_str().unwrap().into(),
                w["variable"].as_str().unwrap().into(),
            )
        })
        .collect()
}

/// The bad day's products exist at both levels, with more samples carrying
/// `flag` than in the clean run (where a flag is expected).
fn more_flags(fx: &Fixture, out: &Path, flag: u32, what: &str) -> Result<(), String> {
    let now = products(out);
    for level in ["l2pre", "l2"] {
        let key = (level.to_string(), BAD.to_string());
        let p = now
            .get(&key)
            .ok_or(format!("{what}: no {level} product for the day"))?;
        let count = |x: &Prod| x.flags.iter().filter(|&&f| f & flag != 0).count();
        let (n, n0) = (count(p), count(&fx.baseline[&key]));
        if flag != 0 && n <= n0 {
            return Err(format!(
                "{what}: {n} samples of {level} carry flag {flag:#x}, the clean run has {n0}"
            ));
        }
    }
    Ok(())
}

/// read == written + unchanged + dropped, for each level of the report.
fn check_accounting(i: &Value, what: &str) -> Result<(), String> {
    let acc = i["accounting"].as_array().ok_or("no accounting")?;
    if acc.len() != 2 {
        return Err(format!("{what}: accounting for {} levels: {i}", acc.len()));
    }
    for a in acc {
        if a["balanced"] != true {
            return Err(format!("{what}: accounting does not balance: {a}"));
        }
    }
    Ok(())
}

/// The tests of this file share one set-up; the last one to finish removes it.
static FIXTURE: std::sync::OnceLock<Fixture> = std::sync::OnceLock::new();
static FINISHED: AtomicUsize = AtomicUsize::new(0);
const N_TESTS: usize = 4;

fn fixture() -> &'static Fixture {
    FIXTURE.get_or_init(setup)
}

fn finished() {
    if FINISHED.fetch_add(1, Ordering::SeqCst) + 1 == N_TESTS
        && std::env::var_os("FGMCAL_CORPUS_KEEP").is_none()
    {
        let _ = std::fs::remove_dir_all(&fixture().dir);
    }
}

fn setup() -> Fixture {
    // Leftovers of runs that were killed.
    for e in std::fs::read_dir(std::env::temp_dir())
        .into_iter()
        .flatten()
        .flatten()
    {
        let n = e.file_name().to_string_lossy().into_owned();
        if let Some(pid) = n.strip_prefix("fgmcal-corpus-") {
            if !Path::new(&format!("/proc/{pid}")).exists() {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    let dir = std::env::temp_dir().join(format!("fgmcal-corpus-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The clean run and the gap run (bad day absent), side by side.
    let clean = good_archive(&dir.join("clean"), true);
    let gap = good_archive(&dir.join("gap"), false);
    let baseline_out = dir.join("clean/out");
    let gap_out = dir.join("gap/out");
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| reprocess(&clean, &baseline_out));
        let b = s.spawn(|| reprocess(&gap, &gap_out));
        (a.join().unwrap(), b.join().unwrap())
    });
    let (a, b) = (a.unwrap(), b.unwrap());
    assert_eq!(a.code, Some(0), "clean run: {}\n{}", a.stdout, a.stderr);
    assert_eq!(b.code, Some(0), "gap run: {}\n{}", b.stdout, b.stderr);
    println!("clean run {:.1} s, gap run {:.1} s", a.secs, b.secs);
    let baseline = products(&baseline_out);
    assert_eq!(baseline.len(), 2 * DAYS.len(), "{:?}", baseline.keys());
    // The gap run's good days against the clean run: what every refused case gets.
    same_good_days(&baseline, &gap_out, "gap run").unwrap();
    let gap_prods = products(&gap_out);
    for ((level, date), b) in &baseline {
        if let Some(g) = gap_prods.get(&(level.clone(), date.clone())) {
            println!(
                "  gap run vs clean: {level} {date}: {} (max |dB_DMPA| {:.4} nT)",
                if g.record.data_sha256 == b.record.data_sha256 {
                    "same data"
                } else {
                    "differs, recorded"
                },
                max_diff(g, b)
            );
        }
    }
    let own = fgmcal::l1::read_day(&clean.join(l1_rel(BAD))).unwrap();
    let own_warnings = own
        .warnings
        .iter()
        .map(|w| {
            (
                serde_json::to_value(w.rule)
                    .unwrap()
                    .as_str()
                    .unwrap()
                    .to_string(),
                w.variable.clone(),
            )
        })
        .collect();
    Fixture {
        dir,
        baseline,
        baseline_out,
        gap_out,
        own_warnings,
    }
}

#[test]
fn bad_input_corpus() {
    run_corpus(false);
}

/// The same corpus with each bad file in its CDF encoding (contract §2a): the
/// same rule for the same fault. NetCDF-only faults (NetCDF-3, HDF5 without
/// NetCDF, a renamed dimension) and the priors (no L1 file) are left out.
#[test]
fn bad_input_corpus_in_cdf() {
    run_corpus(true);
}

fn run_corpus(cdf: bool) {
    let t0 = Instant::now();
    let fx = fixture();
    let good = testdata().join(l1_rel(BAD));
    let day = fgmcal::l1::read_day(&good).unwrap().day;
    let prior = std::fs::read_to_string(testdata().join(PRIOR_REL)).unwrap();
    let truth_day = fgmcal::sim::read_truth_day(
        &testdata()
            .parent()
            .unwrap()
            .join(format!("truth/mms1/afg/mms1_afg_truth_{BAD}.nc")),
    )
    .unwrap();
    assert_eq!(truth_day.epoch, day.epoch);
    let prior_table = fgmcal::l1::read_prior(&testdata().join(PRIOR_REL)).unwrap();
    let row = |r| prior_table.rows_of(r).next().unwrap().params;
    let truth = corpus::Truth {
        offsets: truth_day.offsets,
        params: [
            row(fgmcal::types::FieldRange::Low),
            row(fgmcal::types::FieldRange::High),
        ],
    };
    let mut cases = corpus::cases(&day, &good, &prior, &truth);
    if cdf {
        cases.retain(|c| c.build_cdf.is_some());
    }
    // FGMCAL_CORPUS=substring runs only the matching cases (debugging).
    if let Ok(f) = std::env::var("FGMCAL_CORPUS") {
        cases.retain(|c| c.name.contains(&f));
    }
    let mut by_kind: BTreeMap<&str, usize> = BTreeMap::new();
    for c in &cases {
        let k = match c.expect {
            Expect::Rejected { .. } => "refused",
            Expect::Warned { .. } => "accepted with a warning",
            Expect::Accepted => "accepted",
            Expect::CrossFile { .. } => "accepted, disagrees with its neighbour",
            Expect::Ignored => "ignored",
            Expect::PriorRejected { .. } => "prior refused",
        };
        *by_kind.entry(k).or_default() += 1;
    }
    let names: BTreeSet<&str> = cases.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names.len(), cases.len(), "case names must be unique");
    let enc = if cdf { "CDF" } else { "NetCDF-4" };
    println!("{} corpus cases in {enc}: {by_kind:?}", cases.len());
    // The slow cases (full runs) first, so that the workers finish together.
    let mut order: Vec<usize> = (0..cases.len()).collect();
    order.sort_by_key(|&i| matches!(cases[i].expect, Expect::Rejected { .. }));
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for w in 0..WORKERS {
            let (cases, order, next, failures) = (&cases, &order, &next, &failures);
            s.spawn(move || {
                let gap_out = fx
                    .dir
                    .join(format!("gap-out-{w}{}", if cdf { "-cdf" } else { "" }));
                copy_tree(&fx.gap_out, &gap_out);
                loop {
                    let n = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&k) = order.get(n) else { break };
                    let c = &cases[k];
                    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        check_case(fx, c, k, &gap_out, cdf)
                    }));
                    match r {
                        Ok(Ok(t)) => println!("ok   {:45} {t}", c.name),
                        Ok(Err(e)) => {
                            println!("FAIL {:45} {e}", c.name);
                            failures.lock().unwrap().push(e);
                        }
                        Err(_) => {
                            println!("FAIL {:45} the check panicked", c.name);
                            failures
                                .lock()
                                .unwrap()
                                .push(format!("{}: check panicked", c.name));
                        }
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    println!(
        "{enc}: {} cases, {} failed, {:.0} s",
        cases.len(),
        failures.len(),
        t0.elapsed().as_secs_f64()
    );
    finished();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn reprocess_fmt(l1: &Path, out: &Path, formats: &str) -> Result<Run, String> {
    run(&[
        "reprocess",
        "--l1",
        &l1.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--format",
        formats,
        "--json",
    ])
}

fn inspect(path: &Path) -> Result<Run, String> {
    run(&["inspect", &path.display().to_string()])
}

/// Damaged output-side files: products cut short or with flipped bytes are
/// rewritten, a cut dynamic-offset product is recomputed, a calibration table
/// with a changed row is refused (its data hash), a stale lock is taken over.
#[test]
fn damaged_outputs() {
    let fx = fixture();
    let dir = fx.dir.join("damaged");
    let root = good_archive(&dir, true);
    let out = dir.join("out");
    copy_tree(&fx.baseline_out, &out);
    let ok = |r: &Run, written: usize, what: &str| {
        let i = report_instrument(r);
        assert_eq!(r.code, Some(0), "{what}: {}\n{}", r.stdout, r.stderr);
        assert_eq!(i["products_written"], written, "{what}: {i}");
        no_partial(&out).unwrap();
        i
    };
    // The CDF products beside the NetCDF ones (all rewritten: not all targets existed).
    let r = reprocess_fmt(&root, &out, "nc,cdf").unwrap();
    ok(&r, 4 * DAYS.len(), "cdf");
    let prod = |level: &str, date: &str, ext: &str| -> PathBuf {
        let mut v = Vec::new();
        files(&out, &mut v);
        v.into_iter()
            .find(|p| {
                let n = p.file_name().unwrap().to_string_lossy().into_owned();
                !p.starts_with(out.join("superseded"))
                    && n.contains(&format!("_srvy_{level}_{date}_"))
                    && n.ends_with(ext)
            })
            .unwrap()
    };
    let cdf_hash = |p: &Path| {
        let f = fgmcal::io::cdf::CdfFile::open(p).unwrap();
        let a = f.global_attr("fgmcal_data_sha256").unwrap();
        a.entries[0].1.as_text().unwrap()
    };
    let n_damage = {
        let mut n = 0;
        for (level, date, ext, how) in [
            ("l2pre", "20160702", "cdf", "half"),
            ("l2", "20160704", "cdf", "flip"),
            ("l2pre", "20160701", "cdf", "empty"),
            ("l2", "20160702", "nc", "half"),
            ("l2pre", "20160704", "nc", "empty"),
        ] {
            let p = prod(level, date, ext);
            let mut b = std::fs::read(&p).unwrap();
            match how {
                "half" => b.truncate(b.len() / 2),
                "empty" => b.clear(),
                _ => {
                    let m = b.len() / 2;
                    b[m] ^= 0x5a;
                }
            }
            std::fs::write(&p, &b).unwrap();
            let what = format!("{level} {date} {ext} {how}");
            // inspect refuses it, naming the file; reprocess rewrites that day alone.
            let e = inspect(&p).unwrap();
            assert!(
                e.code == Some(1) && e.stderr.contains(&p.display().to_string()),
                "{what}: inspect exit {:?}: {}",
                e.code,
                e.stderr
            );
            let r = reprocess_fmt(&root, &out, "nc,cdf").unwrap();
            ok(&r, 2, &what);
            // A version is never rewritten: the day's next version holds the data, and
            // the damaged file moved to superseded/.
            let q = prod(level, date, ext);
            assert_ne!(q, p, "{what}: rewritten under its old name");
            let rel = p.strip_prefix(&out).unwrap();
            assert!(out.join("superseded").join(rel).is_file(), "{what}");
            let b = &fx.baseline[&(level.to_string(), date.to_string())];
            let again = if ext == "cdf" {
                cdf_hash(&q)
            } else {
                h5(|| read_prod(&q)).record.data_sha256
            };
            assert_eq!(again, b.record.data_sha256, "{what}: rewritten data");
            n += 1;
        }
        n
    };
    // A dynamic-offset product cut short: that orbit is recomputed, nothing else.
    let mut v = Vec::new();
    files(&out.join("mms1/afg/offsets"), &mut v);
    v.sort();
    let b = std::fs::read(&v[0]).unwrap();
    std::fs::write(&v[0], &b[..b.len() / 3]).unwrap();
    let r = reprocess_fmt(&root, &out, "nc,cdf").unwrap();
    let i = ok(&r, 0, "offsets cut");
    assert_eq!(
        i["offsets_skipped"].as_u64().unwrap() + 1,
        i["orbits"].as_u64().unwrap(),
        "{i}"
    );
    // A calibration table block with one row changed: refused through its data hash.
    let table = PathBuf::from(i["final_tables"][0].as_str().unwrap());
    let text = std::fs::read_to_string(&table).unwrap();
    assert!(text.contains("# data_sha256: "), "{text}");
    let row = text.lines().rfind(|l| l.contains(",low,")).unwrap();
    let mut f: Vec<String> = row.split(',').map(String::from).collect();
    f[11] = format!("{}", f[11].parse::<f64>().unwrap() + 0.001);
    let changed = text.replacen(row, &f.join(","), 1);
    assert_ne!(changed, text);
    std::fs::write(&table, &changed).unwrap();
    let e = inspect(&table).unwrap();
    assert!(
        e.code == Some(1)
            && e.stderr.contains(&table.display().to_string())
            && e.stderr.contains("data_sha256"),
        "inspect of a changed table: {:?} {}",
        e.code,
        e.stderr
    );
    let r = reprocess_fmt(&root, &out, "nc,cdf").unwrap();
    let j = r.json();
    let named = j["errors"].as_array().unwrap().iter().any(|e| {
        e.as_str()
            .is_some_and(|s| s.contains(&table.display().to_string()) && s.contains("data_sha256"))
    });
    assert!(r.code == Some(1) && named, "changed table: {}", j["errors"]);
    assert_eq!(j["instruments"][0]["products_written"], 0);
    no_partial(&out).unwrap();
    // Restored, all is up to date again; a lock file left by a dead process is no lock.
    std::fs::write(&table, &text).unwrap();
    std::fs::write(out.join(fgmcal::io::lock::LOCK_NAME), "999999999\n").unwrap();
    let r = reprocess_fmt(&root, &out, "nc,cdf").unwrap();
    ok(&r, 0, "restored");
    println!("damaged outputs: {n_damage} products, 1 offsets product, 1 table, 1 stale lock");
    let _ = std::fs::remove_dir_all(&dir);
    finished();
}

/// Every L1 sample ends up in a product or is counted with its reason: on a run
/// with filled, saturated, unphased and unlocated samples and a refused file,
/// read == written + dropped at each level, the report's counts equal what the
/// products hold, and each reason is counted.
#[test]
fn sample_accounting() {
    use fgmcal::calibrate::flag;
    let fx = fixture();
    let dir = fx.dir.join("accounting");
    let root = good_archive(&dir, true);
    // The bad day with something of every kind that can be induced.
    let p = root.join(l1_rel(BAD));
    let mut d = fgmcal::l1::read_day(&p).unwrap().day;
    let t0 = fgmcal::time::Tt2000::from_date(d.date).unwrap().0;
    let h = 3_600_000_000_000i64;
    for i in (100..400).step_by(3) {
        d.b_123[i] = [-1e31; 3];
    }
    let low = 0.99 * 650.0;
    for i in 20_000..20_050 {
        if d.range[i] == 0 {
            d.b_123[i][0] = low as f32 * 1.001;
        }
    }
    d.sun_epoch.retain(|&t| t < t0 + 9 * h || t >= t0 + 10 * h);
    let keep = d.state_epoch.partition_point(|&t| t < t0 + 20 * h);
    d.state_epoch.truncate(keep);
    d.pos_gse.truncate(keep);
    d.spin_axis_gse.truncate(keep);
    std::fs::remove_file(&p).unwrap();
    h5(|| corpus::FileModel::from_day(&d).write(&p));
    // A fifth day that is refused, its samples still countable.
    let extra = "20160705";
    let q = root.join(l1_rel(extra));
    let mut e = fgmcal::l1::read_day(&testdata().join(l1_rel(extra)))
        .unwrap()
        .day;
    e.b_123[5][0] = f32::NAN;
    let n_refused = e.epoch.len();
    std::fs::create_dir_all(q.parent().unwrap()).unwrap();
    h5(|| corpus::FileModel::from_day(&e).write(&q));
    let out = dir.join("out");
    let r = reprocess(&root, &out).unwrap();
    assert_eq!(r.code, Some(1), "{}\n{}", r.stdout, r.stderr);
    no_partial(&out).unwrap();
    let i = report_instrument(&r);
    let prods = products(&out);
    let n_read: usize = DAYS
        .iter()
        .map(|d| {
            let f = if *d == BAD {
                p.clone()
            } else {
                root.join(l1_rel(d))
            };
            h5(|| fgmcal::l1::read_day(&f).unwrap().day.epoch.len())
        })
        .sum::<usize>()
        + n_refused;
    for a in i["accounting"].as_array().unwrap() {
        let level = a["level"].as_str().unwrap();
        let n = |k: &str| a[k].as_u64().unwrap() as usize;
        let dropped: usize = a["dropped"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap() as usize)
            .sum();
        assert_eq!(n("samples_read"), n_read, "{level}: {a}");
        assert_eq!(
            n("samples_read"),
            n("samples_written") + n("samples_unchanged") + dropped,
            "{level}: {a}"
        );
        assert_eq!(a["dropped"]["rejected_file"], n_refused, "{level}: {a}");
        assert_eq!(a["dropped"]["outside_day"], 0, "{level}: {a}");
        // The report against the products themselves.
        let mine: Vec<&Prod> = prods
            .iter()
            .filter(|(k, _)| k.0 == level)
            .map(|(_, p)| p)
            .collect();
        let written: usize = mine.iter().map(|p| p.epoch.len()).sum();
        assert_eq!(n("samples_written"), written, "{level}");
        let count = |bit: u32| -> usize {
            mine.iter()
                .map(|p| p.flags.iter().filter(|&&f| f & bit != 0).count())
                .sum()
        };
        let any: usize = mine
            .iter()
            .map(|p| p.flags.iter().filter(|&&f| f != 0).count())
            .sum();
        assert_eq!(n("flagged_any"), any, "{level}");
        for (k, bit, induced) in [
            ("fill", flag::FILL, true),
            ("saturated_b1", flag::SAT_B1, true),
            ("saturated_b2", flag::SAT_B2, false),
            ("saturated_b3", flag::SAT_B3, false),
            ("range_change", flag::RANGE_CHANGE, false),
            ("no_calibration", flag::NO_CALIBRATION, false),
            ("no_spin_phase", flag::NO_SPIN_PHASE, true),
            ("no_attitude", flag::NO_ATTITUDE, true),
        ] {
            let got = a["flagged"][k]
                .as_u64()
                .unwrap_or_else(|| panic!("{level}: no {k}: {a}"));
            assert_eq!(got as usize, count(bit), "{level} {k}");
            assert!(!induced || got > 0, "{level}: nothing counted for {k}: {a}");
        }
        println!("accounting {level}: {a}");
    }
    // A second run writes nothing: the samples are in up-to-date products.
    let r = reprocess(&root, &out).unwrap();
    for a in report_instrument(&r)["accounting"].as_array().unwrap() {
        assert_eq!(a["samples_written"], 0, "{a}");
        assert_eq!(a["balanced"], true, "{a}");
        assert_eq!(
            a["samples_unchanged"].as_u64().unwrap() as usize + n_refused,
            n_read
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    finished();
}

/// Regenerates the committed fuzz seeds in `fuzz/seeds/` (not part of the suite):
/// `cargo test --test e2e -- --ignored write_fuzz_seeds`. Each seed must get past
/// its target's parser (a seed refused at once explores nothing).
#[test]
#[ignore]
fn write_fuzz_seeds() {
    use fgmcal::io::cdf::{CdfValues, CdfWriter, DataType, VarSpec, WriterOptions};
    let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    let put = |target: &str, name: &str, bytes: &[u8]| {
        let d = seeds.join(target);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(name), bytes).unwrap();
    };
    // CDF: a small file of the shapes a product uses, compressed and not.
    for (name, gzip) in [("small-gzip.cdf", 6u32), ("small-plain.cdf", 0)] {
        let opts = WriterOptions {
            vxr_entries: 3,
            ..WriterOptions::default()
        };
        let mut w = CdfWriter::new(std::io::Cursor::new(Vec::new()), opts).unwrap();
        w.global_attr(
            "Project",
            vec![CdfValues::text("STP>Solar-Terrestrial Physics")],
        )
        .unwrap();
        w.global_attr("fgmcal_data_sha256", vec![CdfValues::text("00ff")])
            .unwrap();
        let t = w
            .add_var(VarSpec::new("Epoch", DataType::TimeTt2000).blocking_factor(16))
            .unwrap();
        let mut spec = VarSpec::new("mms1_fgm_b_gse_srvy_l2", DataType::Real4)
            .dims(&[4])
            .blocking_factor(10);
        if gzip > 0 {
            spec = spec.gzip(gzip);
        }
        let b = w.add_var(spec).unwrap();
        let f = w
            .add_var(VarSpec::new("mms1_fgm_flag_srvy_l2", DataType::Uint4))
            .unwrap();
        let l = w
            .add_var(
                VarSpec::new("label_b_gse", DataType::Char)
                    .num_elems(8)
                    .dims(&[4])
                    .nrv(),
            )
            .unwrap();
        w.var_attr(b, "DEPEND_0", CdfValues::text("Epoch")).unwrap();
        w.var_attr_own_type(b, "FILLVAL", CdfValues::Real8(vec![-1e31]))
            .unwrap();
        w.append_records(
            t,
            &(0..40i64)
                .map(|i| 5e17 as i64 + i * 125_000_000)
                .collect::<Vec<_>>(),
        )
        .unwrap();
        w.append_records(b, &(0..160).map(|i| i as f32 * 0.25).collect::<Vec<_>>())
            .unwrap();
        w.append_records(f, &(0..40u32).collect::<Vec<_>>())
            .unwrap();
        w.append_strings(l, &["Bx GSE", "By GSE", "Bz GSE", "Bt"])
            .unwrap();
        let bytes = w.finish().unwrap().into_inner();
        let read = fgmcal::io::cdf::CdfFile::from_bytes(bytes.clone()).unwrap();
        assert_eq!(read.variables().len(), 4, "{name}");
        put("cdf_read", name, &bytes);
    }
    // Tables, the prior and a provenance record from the clean run.
    let fx = fixture();
    let prior = std::fs::read(testdata().join(PRIOR_REL)).unwrap();
    let text = String::from_utf8(prior.clone()).unwrap();
    fgmcal::l1::parse_prior(Path::new(PRIOR_REL), &text).unwrap();
    put("prior_csv", "prior.csv", &prior);
    put("table_csv", "prior.csv", &prior);
    let mut v = Vec::new();
    files(&fx.baseline_out.join("mms1/afg/cal"), &mut v);
    for p in v {
        let text = std::fs::read_to_string(&p).unwrap();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        put("table_csv", &name, text.as_bytes());
        // Without its hash line the fuzzer also checks format + parse.
        let bare: String = text
            .lines()
            .filter(|l| !l.starts_with("# data_sha256"))
            .map(|l| format!("{l}\n"))
            .collect();
        put("table_csv", &format!("nohash-{name}"), bare.as_bytes());
    }
    let rec = &fx.baseline[&("l2".to_string(), BAD.to_string())].record;
    let json = serde_json::to_string(rec).unwrap();
    fgmcal::provenance::parse_record(&json).unwrap();
    put("provenance_json", "record.json", json.as_bytes());
    // L1 days from bytes: a few sorted series of small counts.
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let bytes: Vec<u8> = (0..4096)
        .map(|i| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            if i < 5 {
                8
            } else {
                (x >> 56) as u8
            }
        })
        .collect();
    put("l1_validate", "seed.bin", &bytes);
    finished();
}
