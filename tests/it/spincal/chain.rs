//! The in-flight parameters through the chain: the final table of a hard archive
//! (its prior off by 0.5–1.5e-3 in the gains, 0.01–0.05° in the angles) carries the
//! true sensor's G2/G1, orthogonality and U3, and that of an archive with an exact
//! prior keeps the prior's.

use crate::support::{
    self,
    truth::{hard_chain, Chain},
};
use fgmcal::sim::instrument::InstModel;
use fgmcal::spincal::Observed;
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};

/// The low-range rows of every final block, with the prior row in force.
fn rows(c: &Chain) -> Vec<(Observed, Observed)> {
    let mut out = Vec::new();
    for t in &c.tab.tables.tables {
        for r in t.table.rows_of(FieldRange::Low) {
            let p = c.off.prior.row_at(FieldRange::Low, r.valid_from).unwrap();
            out.push((Observed::of(&r.params), Observed::of(&p.params)));
        }
    }
    out
}

#[test]
fn the_final_table_of_a_hard_archive_carries_the_true_sensor() {
    let c = hard_chain();
    let t0 = Tt2000::from_date(chrono::NaiveDate::from_ymd_opt(2016, 7, 1).unwrap()).unwrap();
    let m = InstModel::generate(7, Spacecraft::new(1).unwrap(), Instrument::Afg, t0.0);
    let truth = Observed::of(&m.cal_low).values();
    let rows = rows(c);
    assert!(rows.len() > 10, "{} rows", rows.len());
    let names = ["G2/G1", "orthogonality", "U3a", "U3b"];
    let mut worst = [0.0f64; 4];
    let mut prior_off = [0.0f64; 4];
    for (r, p) in &rows {
        let (v, pv) = (r.values(), p.values());
        for k in 0..4 {
            worst[k] = worst[k].max((v[k] - truth[k]).abs());
            prior_off[k] = prior_off[k].max((pv[k] - truth[k]).abs());
        }
    }
    eprintln!("worst |table − truth| {worst:?}, prior − truth {prior_off:?}");
    // The prior is far off: the test sees the in-flight values, not the prior's.
    assert!(prior_off[0] > 4e-4 && prior_off[1] > 0.01, "{prior_off:?}");
    // Issue goals (G2/G1 2e-5, 0.002°, U3 2e-5) on 3 days at 0.5 S/s; measured
    // 9.2e-6, 3.8e-4°, 1.4e-5, 1.2e-5.
    let bound = [2e-5, 0.002, 2.5e-5, 2.5e-5];
    for k in 0..4 {
        assert!(
            worst[k] < bound[k],
            "{}: {:.2e} ≥ {:.1e}",
            names[k],
            worst[k],
            bound[k]
        );
    }
    // Each block says what it determined and with which σ.
    let t = &c.tab.tables.tables[0].table;
    let line = t.header_value("in_flight").expect("an in_flight line");
    let v: serde_json::Value = serde_json::from_str(line).unwrap();
    assert!(v.as_array().is_some_and(|a| !a.is_empty()), "{line}");
    assert!(t
        .header_value("determined")
        .is_some_and(|s| s.contains("U3a")));
}

/// An archive with an exact prior (default realism): no orbit's estimate leaves
/// the prior, and each lies within 3σ of it (the truth).
#[test]
fn an_exact_prior_is_kept() {
    use fgmcal::pipeline::spincal_orbit::OrbitInFlight;
    use fgmcal::sim::Phase;
    let root = support::tmpdir("spincal-exact");
    let mut sc = support::sim::cfg(
        &root.join("sim"),
        Phase::P1x,
        "2016-07-01",
        3,
        &[1],
        &[Instrument::Afg],
    );
    sc.rate_slow = 0.5;
    sc.rate_fast = 1.0;
    support::sim::run(&sc);
    let archive = fgmcal::l1::Archive::scan(&root.join("sim/l1")).unwrap();
    let mut cfg = fgmcal::pipeline::Config::default();
    cfg.products.formats = vec![fgmcal::io::dataset::Format::Nc];
    let off = fgmcal::pipeline::offsets_instrument::run_offsets(
        &archive,
        Spacecraft::new(1).unwrap(),
        Instrument::Afg,
        &root.join("out"),
        &cfg,
        None,
        &|_, _| {},
    )
    .unwrap();
    let mut pulls = Vec::new();
    for o in &off.orbits {
        let mid = Tt2000(o.orbit_start / 2 + o.orbit_end / 2);
        let f = OrbitInFlight::from_rows(&o.rows, &off.prior, mid, &cfg.spincal);
        assert!(
            !f.changes_anything(),
            "orbit {}: {:?}",
            o.orbit,
            f.ranges[0]
        );
        if let Some(e) = &f.ranges[0] {
            let (ev, bv) = (e.estimate.values(), e.base.values());
            pulls.extend((0..4).map(|k| (ev[k] - bv[k]) / e.sigma[k]));
        }
    }
    eprintln!("pulls against the exact prior: {pulls:?}");
    assert!(pulls.len() >= 8, "{} estimates", pulls.len());
    assert!(pulls.iter().all(|p| p.abs() < 3.0), "{pulls:?}");
}
