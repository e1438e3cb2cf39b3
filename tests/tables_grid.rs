//! The tables stage compresses o(t) on its nodes, not at every sample: the final
//! table must still be within the tolerance of the model at every low-range sample
//! time of the archive, and the node form of o(t) must equal the model itself there.

mod common;

use fgmcal::l1::read_epoch_range;
use fgmcal::table::TableEval;
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;

#[test]
fn final_table_holds_at_every_low_range_sample() {
    let c = common::truth::run_chain("tables-grid");
    let sc = fgmcal::types::Spacecraft::new(1).unwrap();
    let days = &c.archive.days[&(sc, fgmcal::types::Instrument::Afg)];
    let mut epoch = Vec::new();
    for f in days.values() {
        let (e, r) = read_epoch_range(&f.path).unwrap();
        epoch.extend(e.into_iter().zip(r).filter(|x| x.1 == 0).map(|x| x.0));
    }
    let model = &c.tab.model;
    let [g1, g2] = model.eval(&epoch);
    let [x1, x2] = model.eval_exact(&epoch);
    // The table as written: read back, interpolated by the products' own lookup.
    let stored = fgmcal::io::calcsv::read(&c.tab.table.path).unwrap();
    let eval = TableEval::new(&stored).unwrap();
    let tol = c.cfg.compress.tolerance_nt;
    let (mut n, mut dev_grid, mut dev_exact, mut node_vs_exact) = (0usize, 0f64, 0f64, 0f64);
    for (i, &t) in epoch.iter().enumerate() {
        if !(g1[i].is_finite() && g2[i].is_finite()) {
            assert!(
                !(x1[i].is_finite() && x2[i].is_finite()),
                "o(t) is finite at {t} but its node form is not"
            );
            continue;
        }
        let o = eval.at(FieldRange::Low, Tt2000(t)).unwrap().o;
        n += 1;
        dev_grid = dev_grid.max((o[0] - g1[i]).abs()).max((o[1] - g2[i]).abs());
        dev_exact = dev_exact
            .max((o[0] - x1[i]).abs())
            .max((o[1] - x2[i]).abs());
        node_vs_exact = node_vs_exact
            .max((g1[i] - x1[i]).abs())
            .max((g2[i] - x2[i]).abs());
    }
    println!(
        "{n} of {} low-range samples: table - o(t) max {:.4} pT, table - exact model max {:.4} pT, node form - exact model max {:.2e} pT",
        epoch.len(),
        dev_grid * 1e3,
        dev_exact * 1e3,
        node_vs_exact * 1e3
    );
    // Every low-range sample has a model value here (T_S covers the archive).
    assert!(
        epoch.len() > 500_000,
        "only {} low-range samples",
        epoch.len()
    );
    assert_eq!(n, epoch.len(), "samples without a model value");
    // The bound itself, at every sample (the CSV keeps every digit of the knots).
    assert!(
        dev_grid <= tol * (1.0 + 1e-9),
        "table - o(t) = {dev_grid} nT > {tol}"
    );
    // The compressor uses its whole budget: the table is not trivially exact.
    assert!(dev_grid > 0.9 * tol, "max deviation {dev_grid} nT");
    // Between nodes the model is linear but for the blend of two windows: measured
    // 1.3e-8 nT on the committed archive, against ~1e-8 nT from the curvature.
    assert!(
        node_vs_exact < 5e-8,
        "node form - model = {node_vs_exact} nT"
    );
    assert!(
        dev_exact <= tol * (1.0 + 1e-9) + node_vs_exact,
        "table - model = {dev_exact} nT"
    );
}
