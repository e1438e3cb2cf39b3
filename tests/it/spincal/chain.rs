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

/// The final table's values against the true sensor at every housekeeping time of
/// the orbits with in-flight values. The simulator's parameters drift with T_S
/// (about 1e-5 per °C in G2/G1) and slowly in time; the table follows T_S with a
/// line per orbit window, in rows that hold a value while its step leaves at most
/// `spincal.row_tolerance_nt` (1 pT) of field error, so where the field is weak a
/// row may lie 5e-5 from the line (G2/G1 at 40 nT). Measured on this archive: rms
/// 5.7e-5, 1.52e-3°, 4.9e-5 and 2.9e-5, worst 2.5e-4, 6.4e-3°, 2.1e-4 and 1.3e-4,
/// against 1.11e-4, 2.84e-3°, 9.9e-5 and 5.5e-5 rms for the orbits' values at their
/// reference T_S held over the orbit, and a prior 2.0e-3, 0.081°, 6.5e-4 and 6.3e-4
/// off. The bounds are the measured values and 25 %.
const BOUND_RMS: [f64; 4] = [7.1e-5, 1.9e-3, 6.1e-5, 3.7e-5];
const BOUND_MAX: [f64; 4] = [3.1e-4, 8e-3, 2.6e-4, 1.65e-4];
/// The line's rms against the values held over the orbit: measured 0.51–0.54.
const BOUND_GAIN: f64 = 0.65;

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

#[test]
fn the_final_table_of_a_hard_archive_carries_the_true_sensor() {
    let c = hard_chain();
    let truth = true_params(c);
    let prior = Observed::of(&c.off.prior.rows_of(FieldRange::Low).next().unwrap().params).values();
    let names = ["G2/G1", "orthogonality", "U3a", "U3b"];
    // The orbits whose values are in flight, from the blocks' in_flight lines.
    let mut spans = Vec::new();
    for t in &c.tab.tables.tables {
        assert!(t
            .table
            .header_value("determined")
            .is_some_and(|s| s.contains("U3a") && s.contains("line in T_S")));
        for e in fgmcal::pipeline::tables::in_flight_of(&t.table).unwrap() {
            if let Some(v) = e.values {
                spans.push((e.span().unwrap(), v));
            }
        }
    }
    let table = c.tab.tables.assembled();
    let (mut ss, mut worst, mut prior_off, mut n) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4], 0);
    let mut ss_const = [0.0f64; 4];
    for (t, p) in &truth {
        let Some((_, at_ref)) = spans.iter().find(|((a, b), _)| a.0 <= *t && *t < b.0) else {
            continue;
        };
        let Some(row) = table.row_at(FieldRange::Low, Tt2000(*t)) else {
            continue;
        };
        let (v, w) = (Observed::of(&row.params).values(), p.values());
        n += 1;
        for k in 0..4 {
            let e = v[k] - w[k];
            ss[k] += e * e;
            ss_const[k] += (at_ref[k] - w[k]).powi(2);
            worst[k] = worst[k].max(e.abs());
            prior_off[k] = prior_off[k].max((prior[k] - w[k]).abs());
        }
    }
    let rms = ss.map(|x| (x / n.max(1) as f64).sqrt());
    let rms_const = ss_const.map(|x| (x / n.max(1) as f64).sqrt());
    eprintln!(
        "{n} samples: |table − truth| rms {rms:?} worst {worst:?}; the orbits' values at \
         their reference T_S alone: rms {rms_const:?}; prior {prior_off:?}"
    );
    assert!(n > 10_000, "{n} samples in orbits with in-flight values");
    // The prior is far off: the test sees the in-flight values, not the prior's.
    assert!(prior_off[0] > 4e-4 && prior_off[1] > 0.01, "{prior_off:?}");
    for k in 0..4 {
        assert!(
            rms[k] < BOUND_GAIN * rms_const[k],
            "{}: the line in T_S gives rms {:.2e}, the orbit's value {:.2e}",
            names[k],
            rms[k],
            rms_const[k]
        );
        assert!(
            rms[k] < BOUND_RMS[k] && worst[k] < BOUND_MAX[k],
            "{}: rms {:.2e} (bound {:.1e}), worst {:.2e} (bound {:.1e})",
            names[k],
            rms[k],
            BOUND_RMS[k],
            worst[k],
            BOUND_MAX[k]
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
    // The final table's values, a line in T_S over the orbit windows, keep the
    // prior too: no value and no slope leaves it.
    let near = |o: &fgmcal::products::dynoff::OrbitOffsets, n: usize| -> Vec<_> {
        off.orbits
            .iter()
            .filter(|q| q.orbit.abs_diff(o.orbit) as usize <= n / 2)
            .flat_map(|q| q.rows.iter().cloned())
            .collect()
    };
    for o in &off.orbits {
        let s = fgmcal::pipeline::spincal_orbit::OrbitSpan::of_rows(
            &near(o, cfg.spincal.window_orbits),
            &near(o, cfg.spincal.slope_window_orbits),
            &off.prior,
            (o.orbit_start, o.orbit_end),
            &cfg.spincal,
        );
        eprintln!(
            "orbit {}: slopes' σ {:?}, values {:?}",
            o.orbit, s.slope_sigma, s.low
        );
        assert!(s.low.is_none(), "orbit {}: {s:?}", o.orbit);
    }
}
