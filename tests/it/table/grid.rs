//! The tables stage compresses o(t) on its nodes, not at every sample: the final
//! table must still be within the tolerance of the model at every low-range sample
//! time of the archive, and the node form of o(t) must equal the model itself there.

use crate::support;

use fgmcal::l1::read_epoch_range;
use fgmcal::table::TableEval;
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;

/// What [`check`] measured (nT).
struct Measured {
    /// Node form − model, max, outside / inside the spans where the eclipse
    /// response's lag is curved.
    flat: f64,
    curved: f64,
    /// Low-range samples inside the curved spans.
    n_curved: usize,
    /// Sample axes beyond tol (inside their widened tolerance).
    widened: usize,
}

/// The table against o(t) at every low-range sample, and o(t)'s node form against
/// the model itself.
fn check(c: &support::truth::Chain, min_samples: usize) -> Measured {
    let sc = fgmcal::types::Spacecraft::new(1).unwrap();
    let days = &c.archive.days[&(sc, fgmcal::types::Instrument::Afg)];
    let mut epoch = Vec::new();
    for f in days.values() {
        let (e, r) = read_epoch_range(&f.path).unwrap();
        epoch.extend(e.into_iter().zip(r).filter(|x| x.1 == 0).map(|x| x.0));
    }
    // Each block's model in its days.
    let model = support::truth::block_models(c);
    let [g1, g2] = model.eval(&epoch);
    let [x1, x2] = model.eval_exact(&epoch);
    // The table as written: read back, interpolated by the products' own lookup.
    let stored = c.tab.tables.assembled();
    let eval = TableEval::new(&stored).unwrap();
    let tol = c.cfg.compress.tolerance_nt;
    let (widen, widen_max) = (c.cfg.compress.sigma.widen, c.cfg.compress.sigma.widen_max);
    let spans = model.curved_spans();
    let (mut n, mut dev_grid, mut dev_exact) = (0usize, 0f64, 0f64);
    let mut m = Measured {
        flat: 0.0,
        curved: 0.0,
        n_curved: 0,
        widened: 0,
    };
    for (i, &t) in epoch.iter().enumerate() {
        if !(g1[i].is_finite() && g2[i].is_finite()) {
            assert!(
                !(x1[i].is_finite() && x2[i].is_finite()),
                "o(t) is finite at {t} but its node form is not"
            );
            continue;
        }
        let cal = eval.at(FieldRange::Low, Tt2000(t)).unwrap();
        let o = cal.o;
        n += 1;
        // Beyond tol only where the model's σ widened it: the stored σ, an envelope
        // of the model's, is at least the widening the deviation needs.
        for a in 0..2 {
            let d = (o[a] - [g1[i], g2[i]][a]).abs();
            if d > tol * (1.0 + 1e-9) {
                let need = (d * d - tol * tol).sqrt() / widen;
                assert!(
                    cal.sigma[a] >= need * (1.0 - 1e-6),
                    "O{} off o(t) by {d} nT at {t} with a stored σ of {} nT (< {need})",
                    a + 1,
                    cal.sigma[a]
                );
                m.widened += 1;
            }
        }
        dev_grid = dev_grid.max((o[0] - g1[i]).abs()).max((o[1] - g2[i]).abs());
        dev_exact = dev_exact
            .max((o[0] - x1[i]).abs())
            .max((o[1] - x2[i]).abs());
        let d = (g1[i] - x1[i]).abs().max((g2[i] - x2[i]).abs());
        let k = spans.partition_point(|s| s.0 <= t);
        if spans[..k].iter().any(|s| s.1 >= t) {
            m.curved = m.curved.max(d);
            m.n_curved += 1;
        } else {
            m.flat = m.flat.max(d);
        }
    }
    println!(
        "{n} of {} low-range samples ({} where the lag is curved): table - o(t) max {:.4} pT, \
         table - exact model max {:.4} pT, node form - exact model max {:.2e} pT (elsewhere {:.2e} pT); {} sample axes beyond tol",
        epoch.len(),
        m.n_curved,
        dev_grid * 1e3,
        dev_exact * 1e3,
        m.curved * 1e3,
        m.flat * 1e3,
        m.widened
    );
    assert!(
        epoch.len() > min_samples,
        "only {} low-range samples",
        epoch.len()
    );
    assert_eq!(n, epoch.len(), "samples without a model value");
    // The bound itself, at every sample (the CSV keeps every digit of the knots):
    // tol, widened by the model's σ by at most widen_max.
    assert!(
        dev_grid <= tol * (1.0 + widen_max) * (1.0 + 1e-9),
        "table - o(t) = {dev_grid} nT > {tol}"
    );
    // The compressor uses its whole budget: the table is not trivially exact.
    assert!(dev_grid > 0.9 * tol, "max deviation {dev_grid} nT");
    assert!(
        dev_exact <= tol * (1.0 + widen_max) * (1.0 + 1e-9) + m.curved.max(m.flat),
        "table - model = {dev_exact} nT"
    );
    m
}

#[test]
fn final_table_holds_at_every_low_range_sample() {
    let m = check(support::truth::chain(), 500_000);
    // Away from the eclipse response the model is linear between nodes but for the
    // blend of two windows: measured 4.7e-10 nT on the committed archive.
    assert!(m.flat < 1e-9, "node form - model = {} nT", m.flat);
    // Where the lag is curved (nodes ≤ 10 s apart): measured 4.86e-6 nT (3.7e-6 before the
    // cooling-rate inputs of the eclipse drive).
    assert!(
        m.n_curved > 10_000,
        "{} samples in curved spans",
        m.n_curved
    );
    assert!(m.curved < 6e-6, "node form - model = {} nT", m.curved);
}

/// The same on a hard archive: penumbrae (profile points, the dT_S/dt cut points
/// inside them), long eclipses, cooling spells, jumps placed to a spin.
#[test]
fn final_table_holds_on_a_hard_archive() {
    let c = support::truth::hard_chain();
    let ecl = c.tab.model.eclipses.iter().filter(|e| e.thermal).count();
    let pen = c
        .tab
        .model
        .eclipses
        .iter()
        .filter(|e| e.shadow.umbra.is_some_and(|u| u.0 > e.shadow.start))
        .count();
    println!("{ecl} thermal eclipses, {pen} with a penumbra");
    assert!(
        ecl >= 3 && pen >= 2,
        "{ecl} eclipses, {pen} with a penumbra"
    );
    let m = check(c, 150_000);
    // Here every sample lies where the lag is curved (an eclipse a day, 12 τ ≈ 13 h,
    // and the cooling spells): measured 1.76e-5 nT (0.018 pT, beside the 10 pT
    // tolerance), before the end of a sunlit cooling spell, whose hinge inputs are
    // larger than the eclipse's.
    assert!(
        m.n_curved > 150_000,
        "{} samples in curved spans",
        m.n_curved
    );
    assert!(m.flat < 1e-9, "node form - model = {} nT", m.flat);
    assert!(m.curved < 2.5e-5, "node form - model = {} nT", m.curved);
}
