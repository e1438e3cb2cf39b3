//! A reprocess killed part-way (SIGKILL, after some products exist) and run again
//! at once gives the same bytes as an uninterrupted run, and leaves no temporary
//! file and no partial product; its lock was released with the process. A further
//! run has nothing to do and says so. Two runs at once: one is refused.

use crate::support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fgmcal::io::lock::{OutLock, LOCK_NAME};

const BIN: &str = env!("CARGO_BIN_EXE_fgmcal");

/// Every file but the catalogue (compared by what it says, below), the lock and the
/// run report (a resumed run is another run: its page and figures tell it).
fn files(root: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
    out.extend(support::contents_under(root, |rel| {
        let n = rel.to_string_lossy();
        !n.starts_with("catalogue.sqlite") && n != LOCK_NAME && !n.starts_with("report/")
    }));
}

fn is_temp(p: &Path) -> bool {
    fgmcal::io::atomic::is_temp_name(&p.file_name().unwrap().to_string_lossy())
}

fn cmd(l1: &Path, out: &Path) -> Command {
    let mut c = support::spawn::command(BIN);
    c.args(["reprocess", "--jobs", "2", "--l1"])
        .arg(l1)
        .arg("--out")
        .arg(out)
        .env("SOURCE_DATE_EPOCH", "1780000000")
        .env_remove("FGMCAL_LOG");
    c
}

fn run(l1: &Path, out: &Path) -> String {
    let o = cmd(l1, out).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

/// Names only: files come and go (temporary names renamed) while the run goes on.
fn names(d: &Path, out: &mut Vec<PathBuf>) {
    out.extend(support::files_under(d));
}

fn products(out: &Path) -> usize {
    let mut v = Vec::new();
    names(out, &mut v);
    v.iter()
        .filter(|p| !is_temp(p) && p.to_string_lossy().contains("/srvy/l2pre/"))
        .count()
}

/// Run uninterrupted, then killed after two products and run again, into the same
/// path (the records hold the command line); compare every file. `--jobs 2`.
fn kill_and_resume(root: &Path, l1: &Path, n_products: usize) {
    // Both runs write to the same path: the records hold the command line.
    let cut = root.join("out");
    let t = Instant::now();
    run(l1, &cut);
    let t_whole = t.elapsed();
    let whole = root.join("whole");
    std::fs::rename(&cut, &whole).unwrap();

    // Kill as soon as the first products are in place.
    let mut child = cmd(l1, &cut)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let mut finished = false;
    while products(&cut) < 2 {
        if child.try_wait().unwrap().is_some() {
            finished = true;
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "no product appeared"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!finished, "the run ended before it could be killed");
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let mut left = BTreeMap::new();
    files(&cut, &mut left);
    // The kernel releases the killed run's lock when its last process (workers
    // share it) has ended: at once, or within the moment workers take to die.
    assert!(cut.join(LOCK_NAME).is_file());
    let t = Instant::now();
    loop {
        match OutLock::take(&cut) {
            Ok(l) => break drop(l),
            Err(e) => assert!(t.elapsed() < Duration::from_secs(5), "{e}"),
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    eprintln!(
        "lock free {:.1} ms after the kill",
        t.elapsed().as_secs_f64() * 1e3
    );
    // A leftover of an older killed run, wherever products go.
    let stale =
        cut.join("mms1/afg/srvy/l2pre/2016/07/.mms1_afg_srvy_l2pre_20160703_v1.1.0.nc.4194305.tmp");
    std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
    std::fs::write(&stale, b"partial").unwrap();

    let text = run(l1, &cut);
    assert!(
        text.contains("temporary file(s) left by an interrupted run"),
        "{text}"
    );
    let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
    files(&whole, &mut a);
    files(&cut, &mut b);
    let temps: Vec<_> = b.keys().filter(|p| is_temp(p)).collect();
    assert!(temps.is_empty(), "temporary files left: {temps:?}");
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "the resumed run made other files"
    );
    assert!(a.len() > n_products, "{} files", a.len());
    for (k, v) in &a {
        assert!(
            v == &b[k],
            "{} differs from the uninterrupted run (kept under {})",
            k.display(),
            root.display()
        );
    }
    // The catalogue of the resumed run says what the uninterrupted one says.
    let dump = |d: &Path| {
        fgmcal::catalogue::Catalogue::open_existing(d)
            .unwrap()
            .expect("catalogue.sqlite")
            .dump()
            .unwrap()
    };
    let (da, db) = (dump(&whole), dump(&cut));
    assert!(!da.products.is_empty());
    assert!(
        da == db,
        "the catalogues differ (kept under {})",
        root.display()
    );

    // Once more: nothing to do, and the report says so.
    let text = run(l1, &cut);
    assert!(text.contains("nothing to do"), "{text}");
    assert!(text.contains("0 products written") || text.contains("products skipped"));
    let mut c = BTreeMap::new();
    files(&cut, &mut c);
    assert_eq!(b, c, "a run with nothing to do changed files");
    eprintln!(
        "uninterrupted run {:.1} s; killed after {} products",
        t_whole.as_secs_f64(),
        left.keys()
            .filter(|p| p.to_string_lossy().contains("/srvy/"))
            .count()
    );
}

#[test]
fn killed_run_resumes_to_the_same_bytes() {
    let root = support::tmpdir("kill");
    let l1 = support::four_days(&root);
    kill_and_resume(&root, &l1, 16);
    let _ = std::fs::remove_dir_all(&root);
}

/// Two runs into one tree at once: the second is refused at once, with exit code 2
/// and a message naming the lock and the first run's process; the first finishes.
#[test]
fn a_second_concurrent_run_is_refused() {
    let root = support::tmpdir("lock2");
    let l1 = support::four_days(&root);
    let out = root.join("out");
    let mut first = cmd(&l1, &out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait, without touching the lock, until the first run has written its pid.
    let pid = first.id().to_string();
    let t = Instant::now();
    while std::fs::read_to_string(out.join(LOCK_NAME)).map_or(true, |s| s.trim() != pid) {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the first run took no lock"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let t = Instant::now();
    let second = cmd(&l1, &out).output().unwrap();
    let refused_in = t.elapsed();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    let want = format!(
        "{} is locked by process {pid}",
        out.join(LOCK_NAME).display()
    );
    assert!(err.contains(&want), "{err}");
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first run ended too soon to test"
    );
    assert!(first.wait().unwrap().success(), "the first run failed");
    eprintln!("refused in {:.0} ms", refused_in.as_secs_f64() * 1e3);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn killed_worker_pool_resumes_to_the_same_bytes() {
    // Two instruments: `--jobs 2` runs one worker process each; killing the parent
    // kills the workers (PR_SET_PDEATHSIG).
    let root = support::tmpdir("kill-pool");
    let mut c = fgmcal::sim::SimConfig::new(
        root.join("sim"),
        fgmcal::sim::Phase::P1x,
        chrono::NaiveDate::from_ymd_opt(2016, 7, 1).unwrap(),
        3,
    );
    c.spacecraft = vec![fgmcal::types::Spacecraft::new(1).unwrap()];
    c.instruments = vec![
        fgmcal::types::Instrument::Afg,
        fgmcal::types::Instrument::Dfg,
    ];
    c.rate_slow = 0.5;
    c.rate_fast = 1.0;
    fgmcal::sim::simulate(&c, &|_, _| {}).unwrap();
    kill_and_resume(&root, &root.join("sim/l1"), 20);
    let _ = std::fs::remove_dir_all(&root);
}

/// Issue 10's crash test: SIGKILL at 20 moments drawn with a fixed seed over the
/// length of an uninterrupted run. After each kill no partial product is visible
/// (every product on disk equals the uninterrupted run's file) and every product row
/// of the catalogue names a file on disk with that SHA-256; the run is then
/// finished and must end with the uninterrupted run's files and catalogue.
#[test]
fn twenty_kills_at_seeded_moments() {
    use rand::{Rng, SeedableRng};
    let src = support::truth::testdata().join("l1");
    let root = support::tmpdir("kill20");
    let l1 = root.join("l1");
    let rel = Path::new("mms1/afg/srvy/l1/2016/07");
    std::fs::create_dir_all(l1.join(rel)).unwrap();
    std::fs::create_dir_all(l1.join("mms1/afg/cal")).unwrap();
    for d in 1..=3 {
        let n = format!("mms1_afg_srvy_l1_2016070{d}_v1.0.0.nc");
        std::fs::copy(src.join(rel).join(&n), l1.join(rel).join(&n)).unwrap();
    }
    let prior = "mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv";
    std::fs::copy(src.join(prior), l1.join(prior)).unwrap();

    let cut = root.join("out");
    let t = Instant::now();
    run(&l1, &cut);
    let t_whole = t.elapsed();
    let whole = root.join("whole");
    std::fs::rename(&cut, &whole).unwrap();
    let mut a = BTreeMap::new();
    files(&whole, &mut a);
    let cat = |d: &Path| {
        fgmcal::catalogue::Catalogue::open_existing(d)
            .unwrap()
            .map(|c| c.dump().unwrap())
    };
    let dump_whole = cat(&whole).expect("catalogue of the uninterrupted run");

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let (mut killed, mut rows_checked) = (0, 0);
    for k in 0..20 {
        // A run that ended before its moment (the machine got faster) is tried again
        // from scratch with half the delay, so that every kill hits a running process.
        let mut at = t_whole.mul_f64(rng.gen_range(0.02..0.98));
        loop {
            let _ = std::fs::remove_dir_all(&cut);
            let mut child = cmd(&l1, &cut)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            std::thread::sleep(at);
            let running = child.try_wait().unwrap().is_none();
            child.kill().unwrap(); // SIGKILL
            child.wait().unwrap();
            if running {
                killed += 1;
                break;
            }
            assert!(
                at > Duration::from_millis(20),
                "kill {k}: the run is too short"
            );
            at /= 2;
        }
        // No partial product: what is visible is the uninterrupted run's file.
        let mut left = BTreeMap::new();
        files(&cut, &mut left);
        for (p, v) in &left {
            if is_temp(p) {
                continue;
            }
            assert!(
                a.get(p) == Some(v),
                "kill {k} at {at:?}: {} is not the uninterrupted run's",
                p.display()
            );
        }
        // The catalogue never names a file that is not there as it says.
        if let Some(d) = cat(&cut) {
            for (row, _) in &d.products {
                let f = cut.join(&row.path);
                let bytes = std::fs::read(&f)
                    .unwrap_or_else(|_| panic!("kill {k}: catalogue row {} has no file", row.path));
                let sha = fgmcal::provenance::hash_file(&f).unwrap().0;
                assert_eq!(sha, row.file_sha256, "kill {k}: {}", row.path);
                assert!(!bytes.is_empty());
                rows_checked += 1;
            }
        }
        run(&l1, &cut);
        let mut b = BTreeMap::new();
        files(&cut, &mut b);
        assert_eq!(
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>(),
            "kill {k} at {at:?}: the resumed run made other files"
        );
        for (p, v) in &a {
            assert!(v == &b[p], "kill {k} at {at:?}: {} differs", p.display());
        }
        assert!(
            cat(&cut).as_ref() == Some(&dump_whole),
            "kill {k}: catalogue differs"
        );
    }
    eprintln!(
        "20 kills over a {:.1} s run: {killed} hit a running process, {rows_checked} catalogue rows checked after the kills; all 20 resumed to the same bytes",
        t_whole.as_secs_f64()
    );
    assert_eq!(killed, 20);
    let _ = std::fs::remove_dir_all(&root);
}
