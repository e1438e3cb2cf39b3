//! Accuracy at eclipse entry and exit on a small hard archive (issue 18): the final
//! table against the simulator's true O1, O2 at every low-range sample, in the 30 min
//! after each exit, the 30 min around each entry, inside the eclipses and in the
//! sunlit ROI. `make accuracy` measures the same on whole weeks of all 8 instruments.

use crate::support;

use fgmcal::sim::score::{rms, EdgeScore};
use fgmcal::table::TableEval;
use fgmcal::types::FieldRange;
use support::truth::hard_chain;

#[test]
fn edge_eclipse_and_sunlit_accuracy_on_a_hard_archive() {
    let c = hard_chain();
    let truth = &c.truth;
    let ev = &truth.events;
    let table = TableEval::new(&c.tab.tables.assembled()).unwrap();
    let mut score = EdgeScore::new(ev);
    for k in 0..truth.epoch.len() {
        let x = truth.epoch[k];
        if truth.range[k] != 0 {
            continue;
        }
        let Some(row) = table.at(FieldRange::Low, fgmcal::time::Tt2000(x)) else {
            continue;
        };
        score.add(
            x,
            [
                row.o[0] - truth.offsets[k][0] as f64,
                row.o[1] - truth.offsets[k][1] as f64,
            ],
        );
    }
    let n_ecl = ev.eclipses.len();
    let (ecl, sun) = (&score.eclipse, &score.sunlit);
    let (n_exit, exit) = score.worst_exit();
    let (n_entry, entry) = score.worst_entry();
    println!(
        "{n_ecl} eclipses: worst 30 min after exit {:.1} pT ({n_exit} exits), worst 30 min around entry {:.1} pT ({n_entry} entries), eclipse {:.1} pT ({} values), sunlit ROI {:.1} pT ({} values)",
        exit * 1e3,
        entry * 1e3,
        rms(ecl) * 1e3,
        ecl.len(),
        rms(sun) * 1e3,
        sun.len()
    );
    // Every figure on real data: three eclipses, each edge scored.
    assert!(n_ecl >= 3, "{n_ecl} eclipses");
    assert!(
        n_exit >= 3 && n_entry >= 3,
        "{n_exit} exits, {n_entry} entries scored"
    );
    assert!(ecl.len() > 10_000 && sun.len() > 50_000);
    // Bounds about 1.5x the measured figures (issue 18's goals are 20 pT at the
    // edges, 30 pT in eclipse, 10 pT sunlit).
    assert!(exit < EXIT_MAX, "after exit {exit} nT");
    assert!(entry < ENTRY_MAX, "around entry {entry} nT");
    assert!(rms(ecl) < ECLIPSE_MAX, "eclipse {} nT", rms(ecl));
    assert!(rms(sun) < SUNLIT_MAX, "sunlit {} nT", rms(sun));
}

// Measured (debug): 8.6, 9.6, 8.0 and 7.1 pT; 8.1, 8.6, 8.0 and 6.5 pT without the
// cooling-rate terms of the eclipse drive (docs/temperature-model.md §10).
const EXIT_MAX: f64 = 0.012;
const ENTRY_MAX: f64 = 0.013;
const ECLIPSE_MAX: f64 = 0.012;
const SUNLIT_MAX: f64 = 0.0098;
