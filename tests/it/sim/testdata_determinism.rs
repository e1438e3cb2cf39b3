//! `make testdata` is deterministic: simulating the committed archive's
//! configuration again gives the same bytes (regenerate with `make testdata` when
//! the simulator changes).

use crate::support;

use chrono::NaiveDate;
use fgmcal::sim::{simulate, Phase, SimConfig};
use fgmcal::types::{Instrument, Spacecraft};

#[test]
fn committed_archive_is_what_make_testdata_writes() {
    let out = support::tmpdir("testdata-again");
    let mut cfg = SimConfig::new(
        out.clone(),
        Phase::P1x,
        NaiveDate::from_ymd_opt(2016, 7, 1).unwrap(),
        9,
    );
    cfg.spacecraft = vec![Spacecraft::new(1).unwrap()];
    cfg.instruments = vec![Instrument::Afg];
    cfg.seed = 479;
    cfg.rate_slow = 0.5;
    cfg.rate_fast = 1.0;
    cfg.deflate = Some(9);
    cfg.realism = fgmcal::sim::Realism::HARD;
    let s = simulate(&cfg, &|_, _| {}).unwrap();
    let root = support::truth::testdata();
    let mut n = 0;
    for f in s.l1_files.iter().chain(&s.truth_files) {
        let rel = f.strip_prefix(&out).unwrap();
        let committed =
            std::fs::read(root.join(rel)).unwrap_or_else(|e| panic!("{}: {e}", rel.display()));
        assert!(
            std::fs::read(f).unwrap() == committed,
            "{} differs: run `make testdata`",
            rel.display()
        );
        n += 1;
    }
    assert_eq!(n, 20, "9 L1 days, 1 prior, 9 truth days, 1 events file");
}
