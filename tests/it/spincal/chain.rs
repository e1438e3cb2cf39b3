//! The in-flight parameters through the chain: the final table of a hard archive
//! (its prior off by 0.5–1.5e-3 in the gains, 0.01–0.05° in the angles) carries the
//! true sensor's G2/G1, orthogonality and U3, and that of an archive with an exact
//! prior keeps the prior's.

use crate::support::{
    self,
    truth::{hard_chain, Chain},
};
use fgmcal::spincal::Observed;
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};

/// One value per orbit cannot follow the simulator's drift with T_S (G2/G1 moves by
/// about 1e-5 per °C, and T_S by 20 °C in an eclipse): measured 1.55e-4, 3.8e-3°,
/// 1.35e-4 and 8.0e-5 against the orbit's mean truth, with the prior 2.0e-3, 0.080°,
/// 5.7e-4 and 5.5e-4 off. The goals (2e-5, 0.002°, 2e-5) need a model of
/// the parameters in T_S (docs/spin-harmonics.md §8).
const BOUND_RATIO: f64 = 2e-4;
const BOUND_ORTH_DEG: f64 = 5e-3;
const BOUND_U3: f64 = 1.7e-4;

/// The true low-range parameters at the truth's housekeeping times.
fn true_params(c: &Chain) -> Vec<(i64, Observed)> {
    let dir = c.root.join("truth/mms1/afg");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "nc"))
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let d = fgmcal::sim::read_truth_day(&f).unwrap();
        for (k, &t) in d.hk_epoch.iter().enumerate() {
            out.push((t, Observed::of(&d.cal(false, k, [0.0; 3]).unwrap())));
        }
    }
    out
}

/// The final table's in-flight values per orbit against the truth's mean over the
/// orbit (the simulator's parameters drift with T_S; the table's are one value per
/// orbit), and the prior's distance from the same.
#[test]
fn the_final_table_of_a_hard_archive_carries_the_true_sensor() {
    let c = hard_chain();
    let truth = true_params(c);
    let prior = Observed::of(&c.off.prior.rows_of(FieldRange::Low).next().unwrap().params).values();
    let names = ["G2/G1", "orthogonality", "U3a", "U3b"];
    let (mut worst, mut prior_off, mut n) = ([0.0f64; 4], [0.0f64; 4], 0);
    for t in &c.tab.tables.tables {
        let line = t
            .table
            .header_value("in_flight")
            .expect("an in_flight line");
        assert!(t
            .table
            .header_value("determined")
            .is_some_and(|s| s.contains("U3a")));
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        for o in v.as_array().unwrap() {
            let (Some(vals), Some(a), Some(b)) = (
                o["values"].as_array(),
                o["from"].as_str().and_then(|x| Tt2000::parse_utc(x).ok()),
                o["to"].as_str().and_then(|x| Tt2000::parse_utc(x).ok()),
            ) else {
                continue;
            };
            let inside: Vec<[f64; 4]> = truth
                .iter()
                .filter(|(t, _)| *t >= a.0 && *t < b.0)
                .map(|(_, p)| p.values())
                .collect();
            if inside.len() < 1000 {
                continue; // a partial orbit at the archive's end
            }
            n += 1;
            for k in 0..4 {
                let m = inside.iter().map(|x| x[k]).sum::<f64>() / inside.len() as f64;
                worst[k] = worst[k].max((vals[k].as_f64().unwrap() - m).abs());
                prior_off[k] = prior_off[k].max((prior[k] - m).abs());
            }
        }
    }
    eprintln!("{n} orbits: worst |table − orbit-mean truth| {worst:?}, prior {prior_off:?}");
    assert!(n >= 2, "{n} orbits with in-flight values");
    // The prior is far off: the test sees the in-flight values, not the prior's.
    assert!(prior_off[0] > 4e-4 && prior_off[1] > 0.01, "{prior_off:?}");
    let bound = [BOUND_RATIO, BOUND_ORTH_DEG, BOUND_U3, BOUND_U3];
    for k in 0..4 {
        assert!(
            worst[k] < bound[k],
            "{}: {:.2e} ≥ {:.1e}",
            names[k],
            worst[k],
            bound[k]
        );
    }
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
