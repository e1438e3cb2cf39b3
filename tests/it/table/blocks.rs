//! The final table's blocks on the committed 1x archive: each block is fitted on its
//! own orbits and their context, so a change in one orbit leaves every block whose
//! fit (and whose neighbours' fits, through the shared pins) does not hold it
//! unchanged to the bit; and the blocks meet continuously at their edges.

use crate::support;

use fgmcal::io::calcsv;
use fgmcal::pipeline::offsets_instrument::{run_offsets, OffsetsRun};
use fgmcal::pipeline::tables::{run_tables, BlockEdge, BlockTable, TablesRun};
use fgmcal::pipeline::{Config, InstrumentJob};
use fgmcal::table::{CalRow, CalTable, TableEval};
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};
use std::path::Path;

/// Blocks of 2 days: five on the 9-day archive, two of them beyond the reach of
/// its first whole orbit.
const BLOCK_DAYS: u32 = 2;

fn cfg() -> Config {
    let mut cfg = Config::default();
    cfg.products.formats = vec![fgmcal::io::dataset::Format::Nc];
    cfg.tables.block_days = BLOCK_DAYS;
    cfg
}

fn tables(
    archive: &fgmcal::l1::Archive,
    out: &Path,
    cfg: &Config,
    off: &OffsetsRun,
    orbits: &[fgmcal::products::dynoff::OrbitOffsets],
) -> TablesRun {
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let job = InstrumentJob::new(archive, sc, inst, out, cfg);
    run_tables(
        &job,
        &off.plan,
        orbits,
        &off.prior,
        std::slice::from_ref(&off.prior_ref),
    )
    .unwrap()
}

/// Rows as the CSV prints them.
fn csv_rows(rows: &[CalRow]) -> String {
    calcsv::format(&CalTable {
        header: vec![],
        rows: rows.to_vec(),
    })
    .unwrap()
}

/// The stored table's low-range rows in [a, b), as printed.
fn stored_rows(t: &CalTable, a: i64, b: i64) -> String {
    let rows: Vec<CalRow> = t
        .rows_of(FieldRange::Low)
        .filter(|r| r.valid_from.0 >= a && r.valid_from.0 < b)
        .cloned()
        .collect();
    csv_rows(&rows)
}

fn neighbours(blocks: &[BlockTable], k: usize) -> impl Iterator<Item = &BlockTable> {
    let adjacent = |i: usize, j: usize| blocks[i].end == blocks[j].start;
    let left = (k > 0 && adjacent(k - 1, k)).then(|| &blocks[k - 1]);
    let right = (k + 1 < blocks.len() && adjacent(k, k + 1)).then(|| &blocks[k + 1]);
    left.into_iter()
        .chain(std::iter::once(&blocks[k]))
        .chain(right)
}

#[test]
fn blocks_are_local_and_meet_continuously() {
    let root = support::truth::testdata();
    let archive = fgmcal::l1::Archive::scan(&root.join("l1")).unwrap();
    let (sc, inst) = (Spacecraft::new(1).unwrap(), Instrument::Afg);
    let cfg = cfg();
    let out = support::tmpdir("table-blocks");
    let off = run_offsets(&archive, sc, inst, &out, &cfg, None, &|_, _| {}).unwrap();
    let base = tables(&archive, &out, &cfg, &off, &off.orbits);
    let blocks = &base.blocks;
    assert_eq!(blocks.len(), 5, "blocks of {BLOCK_DAYS} days on 9 days");
    for b in blocks {
        println!(
            "block {} ({} rows): orbits {:?}, edges {:?}, max deviation {:.4} pT, tau {:.0} {:.0} s, kappa {:+.3e} {:+.3e}",
            b.first_day,
            b.rows.len(),
            b.orbits,
            b.edges,
            b.max_deviation_nt * 1e3,
            b.tau_s[0],
            b.tau_s[1],
            b.coupling[0],
            b.coupling[1]
        );
        // tolerance_nt, widened by the model's σ by at most widen_max.
        let widest = cfg.compress.tolerance_nt * (1.0 + cfg.compress.sigma.widen_max);
        assert!(b.max_deviation_nt <= widest, "{}", b.max_deviation_nt);
    }

    // Continuity: every boundary of the committed archive is pinned; both blocks end
    // on the pinned knot, the stored table has it once, and is continuous there.
    let stored = base.tables.assembled();
    let eval = TableEval::new(&stored).unwrap();
    let mut worst_seam: f64 = 0.0;
    for w in blocks.windows(2) {
        let (l, r) = (&w[0], &w[1]);
        assert_eq!(l.end, r.start);
        let tb = r.start;
        let BlockEdge::Pinned { o, seam_nt } = r.edges[0] else {
            panic!("boundary {} not pinned: {:?}", r.first_day, r.edges[0]);
        };
        assert_eq!(l.edges[1], r.edges[0]);
        worst_seam = worst_seam.max(seam_nt);
        let (last, first) = (l.rows.last().unwrap(), r.rows.first().unwrap());
        assert_eq!((last.valid_from.0, first.valid_from.0), (tb, tb));
        assert_eq!([last.params.o[0], last.params.o[1]], o);
        assert_eq!([first.params.o[0], first.params.o[1]], o);
        let at: Vec<&CalRow> = stored
            .rows_of(FieldRange::Low)
            .filter(|x| x.valid_from.0 == tb)
            .collect();
        assert_eq!(at.len(), 1, "rows at {}", r.first_day);
        assert_eq!(
            csv_rows(std::slice::from_ref(at[0])),
            csv_rows(std::slice::from_ref(first)),
            "the stored row at {} is the right block's",
            r.first_day
        );
        // From the left (the interpolation 1 ns before) and from the right.
        let left = eval.at(FieldRange::Low, Tt2000(tb - 1)).unwrap().o;
        let right = eval.at(FieldRange::Low, Tt2000(tb)).unwrap().o;
        let jump = (left[0] - right[0]).abs().max((left[1] - right[1]).abs());
        assert!(jump < 1e-12, "step {jump} nT at {}", r.first_day);
        assert_eq!([right[0], right[1]], o);
    }
    // Two fits of the same data differ little where both have their context: measured
    // 1.30 pT at most on the committed archive.
    println!(
        "largest difference of two neighbouring fits at a boundary: {:.3} pT",
        worst_seam * 1e3
    );
    assert!(worst_seam < 0.004, "seam {worst_seam} nT");
    // Each block is its own file with its range; together they hold the blocks'
    // rows, the shared knot once.
    let n_low = stored.rows_of(FieldRange::Low).count();
    let n_blocks: usize = blocks.iter().map(|b| b.rows.len()).sum();
    assert_eq!(n_low, n_blocks - (blocks.len() - 1));
    assert_eq!(base.tables.tables.len(), blocks.len());
    for (t, b) in base.tables.tables.iter().zip(blocks) {
        let name = t.path.file_name().unwrap().to_string_lossy().into_owned();
        let day = b.first_day.format("%Y%m%d");
        assert_eq!(t.block, Some(b.first_day));
        assert!(
            name.starts_with(&format!("mms1_afg_cal_{day}_v1.")),
            "{name}"
        );
        assert_eq!(t.range(), (b.start, b.end), "{name}");
        let low: Vec<CalRow> = t.table.rows_of(FieldRange::Low).cloned().collect();
        assert_eq!(csv_rows(&low), csv_rows(&b.rows), "{name}");
    }
    assert_eq!(blocks[0].first_day.to_string(), "2016-06-30");

    // Locality: the dynamic offsets of the first whole orbit moved by 0.05 nT.
    let moved = off.plan.orbits[0].number;
    let mut orbits = off.orbits.clone();
    let o = orbits.iter_mut().find(|o| o.orbit == moved).unwrap();
    for r in &mut o.rows {
        r.o[0] += 0.05;
        r.o[1] -= 0.05;
    }
    let out2 = support::tmpdir("table-blocks-moved");
    let other = tables(&archive, &out2, &cfg, &off, &orbits);
    let stored2 = other.tables.assembled();
    let (mut same, mut changed) = (0, 0);
    for (k, (a, b)) in blocks.iter().zip(&other.blocks).enumerate() {
        assert_eq!((a.start, &a.orbits), (b.start, &b.orbits));
        let reached = neighbours(blocks, k).any(|n| n.orbits.contains(&moved));
        let equal = csv_rows(&a.rows) == csv_rows(&b.rows);
        let stored_equal =
            stored_rows(&stored, a.start, a.end) == stored_rows(&stored2, a.start, a.end);
        println!(
            "block {}: fit holds orbit {moved}: {}, a neighbour's: {reached}, rows equal: {equal}",
            a.first_day,
            a.orbits.contains(&moved)
        );
        if !reached {
            assert!(equal && stored_equal, "block {} changed", a.first_day);
            same += 1;
        }
        if a.orbits.contains(&moved) {
            assert!(!equal && !stored_equal, "block {} unchanged", a.first_day);
            changed += 1;
        }
    }
    assert!(
        same >= 1 && changed >= 1,
        "{same} unchanged, {changed} changed"
    );
}
