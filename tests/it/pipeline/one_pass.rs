//! `reprocess` writes L2pre and L2 of a day in one pass over its L1 (one read, one
//! despin, the frames shared, two tables). Its products must equal, byte for byte,
//! those of the stages run one after the other, each product level in a pass of
//! its own, with the same tables.

use crate::support;
use fgmcal::io::dataset::Format;
use fgmcal::l1::Archive;
use fgmcal::pipeline::offsets_instrument::{run_offsets_with, OffsetsOptions, OFFSETS_VERSION};
use fgmcal::pipeline::products_instrument::{run_products_in, LevelJob};
use fgmcal::pipeline::reprocess::{reprocess_with, Options};
use fgmcal::pipeline::tables::run_tables;
use fgmcal::pipeline::{Config, InstrumentJob};
use fgmcal::products::{dynoff, Level};
use fgmcal::provenance::{input_ref, parse_epoch, RunContext};
use fgmcal::types::{Instrument, Spacecraft};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every product and table under `root`, by relative path.
fn outputs(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    support::contents_under(root, |rel| {
        let n = rel.to_string_lossy();
        n.contains("_l2") || n.contains("/cal/")
    })
}

#[test]
fn one_pass_products_equal_two_pass_products() {
    // Both runs record one generation time, passed as a value (no SOURCE_DATE_EPOCH).
    let run = RunContext::new(std::env::args().collect(), parse_epoch("1780000000"));
    let root = support::truth::testdata();
    let archive = Archive::scan(&root.join("l1")).unwrap();
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let mut cfg = Config::default();
    cfg.products.formats = vec![Format::Nc, Format::Cdf];

    let a = support::tmpdir("one-pass");
    let opts = Options {
        run: run.clone(),
        ..Options::new(&|_, _| true)
    };
    let report = reprocess_with(&archive, &a, &opts, &cfg, &|_| {}).unwrap();
    assert!(report.errors.is_empty(), "{:?}", report.errors);

    let b = support::tmpdir("two-pass");
    let oopts = OffsetsOptions {
        orbit_filter: None,
        partial: None,
        progress: &|_, _| {},
        dry_run: None,
        plan: None,
        run: Some(&run),
    };
    let off = run_offsets_with(&archive, sc, inst, &b, &cfg, &oopts).unwrap();
    let pre_parents = vec![off.prior_ref.clone()];
    let orbits = off.plan.orbits.clone();
    let job = InstrumentJob::new(&archive, sc, inst, &b, &cfg).with_run(&run);
    let lj = LevelJob {
        level: Level::L2pre,
        table: &off.preliminary,
        table_parents: &pre_parents,
    };
    let pre = run_products_in(&job, &lj, &orbits, None, &|_, _| {}).unwrap();
    // The final table's parents as reprocess gives them: the prior and every
    // dynamic-offset product.
    let mut parents = pre_parents.clone();
    for o in &off.orbits {
        let p = dynoff::dir(&b, sc, inst).join(o.file_name(&OFFSETS_VERSION.to_string()));
        parents.push(input_ref(&b, &p, &OFFSETS_VERSION.to_string()).unwrap());
    }
    let tab = run_tables(&job, &off.plan, &off.orbits, &off.prior, &parents).unwrap();
    let lj = LevelJob {
        level: Level::L2,
        table: &tab.tables,
        table_parents: &parents,
    };
    let l2 = run_products_in(&job, &lj, &orbits, None, &|_, _| {}).unwrap();

    let (fa, fb) = (outputs(&a), outputs(&b));
    let n_days = job.days.len();
    assert_eq!(pre.len(), n_days);
    assert_eq!(l2.len(), n_days);
    // 2 levels x 2 formats a day, a preliminary and a final table per block of days.
    let n_blocks = tab.tables.tables.len();
    assert_eq!(
        n_blocks, 5,
        "blocks from 2016-06-30, 2 days each, over 1-9 July"
    );
    assert_eq!(
        fa.len(),
        4 * n_days + 2 * n_blocks,
        "{:?}",
        fa.keys().collect::<Vec<_>>()
    );
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(
            v == &fb[k],
            "{} differs between one pass and two",
            k.display()
        );
    }
}
