//! What a newcomer meets first: a wrong or empty L1 root is refused with the layout
//! and the files passed over; fill-value warnings come as one line per instrument;
//! without a terminal each stage prints a line as it starts and ends.

use crate::support;

use std::path::{Path, PathBuf};
use std::process::Output;

fn fgmcal(args: &[&str]) -> Output {
    support::spawn::command(env!("CARGO_BIN_EXE_fgmcal"))
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A root with files, none of them where the contract puts L1 files.
fn wrong_root(root: &Path) -> PathBuf {
    let l1 = root.join("wrong");
    std::fs::create_dir_all(l1.join("2016/07")).unwrap();
    std::fs::write(l1.join("README.txt"), "not L1").unwrap();
    // A real L1 name, but not under <sc>/<inst>/srvy/l1/<YYYY>/<MM>/.
    std::fs::write(
        l1.join("2016/07/mms1_afg_srvy_l1_20160701_v1.0.0.nc"),
        "misplaced",
    )
    .unwrap();
    l1
}

#[test]
fn an_empty_root_is_refused_by_every_archive_command() {
    let root = support::tmpdir("newcomer-empty");
    let l1 = root.join("empty");
    std::fs::create_dir_all(&l1).unwrap();
    let out = root.join("out");
    let (l1s, outs) = (l1.to_str().unwrap(), out.to_str().unwrap());
    for args in [
        vec!["reprocess", "--l1", l1s, "--out", outs],
        vec!["offsets", "--l1", l1s, "--out", outs],
        vec!["products", "--level", "l2pre", "--l1", l1s, "--out", outs],
        vec!["validate", l1s],
    ] {
        let o = fgmcal(&args);
        let (stdout, stderr) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stdout}{stderr}");
        assert!(
            stderr.contains(&format!("{l1s}: no L1 daily file found under this root")),
            "{args:?}: {stderr}"
        );
        assert!(
            stderr.contains("/srvy/l1/<YYYY>/<MM>/"),
            "{args:?}: {stderr}"
        );
        assert!(
            stderr.contains("holds no files at all"),
            "{args:?}: {stderr}"
        );
        assert!(!stdout.contains("nothing to do"), "{args:?}: {stdout}");
        assert!(!out.exists(), "{args:?} wrote into {}", out.display());
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_wrong_root_names_the_files_it_ignored() {
    let root = support::tmpdir("newcomer-wrong");
    let l1 = wrong_root(&root);
    let out = root.join("out");
    let (l1s, outs) = (l1.to_str().unwrap(), out.to_str().unwrap());
    for args in [
        vec!["reprocess", "--l1", l1s, "--out", outs],
        vec!["validate", l1s],
    ] {
        let o = fgmcal(&args);
        let (_, stderr) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("2 file(s) found and ignored"), "{stderr}");
        assert!(
            stderr.contains(&format!(
                "{l1s}/2016/07/mms1_afg_srvy_l1_20160701_v1.0.0.nc: L1 file outside its place \
                 (expected mms1/afg/srvy/l1/2016/07/mms1_afg_srvy_l1_20160701_v1.0.0.nc)"
            )),
            "{stderr}"
        );
        assert!(
            stderr.contains(&format!("{l1s}/README.txt: not an L1 file")),
            "{stderr}"
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn warnings_are_summarised_and_stages_print_lines_without_a_terminal() {
    let root = support::tmpdir("newcomer-report");
    let l1 = support::four_days(&root);
    let out = root.join("out");
    let (l1s, outs) = (l1.to_str().unwrap(), out.to_str().unwrap());
    // Output captured: stderr is a pipe, not a terminal.
    let o = fgmcal(&["reprocess", "--l1", l1s, "--out", outs, "--jobs", "1"]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}{stderr}");
    let warnings: Vec<&str> = stdout.lines().filter(|l| l.contains("warning:")).collect();
    assert_eq!(
        warnings,
        [
            "  warning: b_123: filled_samples in 4 files (mms1_afg_srvy_l1_20160701_v1.0.0.nc to \
          mms1_afg_srvy_l1_20160704_v1.0.0.nc; each in --json, or with --log info)",
            // The hard archive drops one sun pulse in ~2000.
            "  warning: sun_epoch: missing_sun_pulses in 4 files (mms1_afg_srvy_l1_20160701_v1.0.0.nc to \
          mms1_afg_srvy_l1_20160704_v1.0.0.nc; each in --json, or with --log info)"
        ],
        "{stdout}"
    );
    for stage in ["offsets", "tables", "products"] {
        let started = format!("started mms1 afg {stage}");
        let finished = format!("finished mms1 afg {stage}: ");
        assert_eq!(stderr.matches(&started).count(), 1, "{stage}: {stderr}");
        assert_eq!(stderr.matches(&finished).count(), 1, "{stage}: {stderr}");
    }
    assert!(
        stderr.contains("finished mms1 afg products: 4 days in "),
        "{stderr}"
    );

    // The details: every file in --json (a second run finds all up to date, and
    // still reads and reports the inputs).
    let o = fgmcal(&["reprocess", "--l1", l1s, "--out", outs, "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let ws = v["instruments"][0]["inputs"]["warnings"]
        .as_array()
        .unwrap();
    let filled: Vec<_> = ws
        .iter()
        .filter(|w| w["rule"] == "filled_samples" && w["variable"] == "b_123")
        .collect();
    assert_eq!(filled.len(), 4, "{ws:?}");
    let _ = std::fs::remove_dir_all(&root);
}
