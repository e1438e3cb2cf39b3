//! The simulated archive follows the L1 contract, and its truth lines up with it:
//! reading, priors, sample-for-sample alignment, the forward sensor model within the
//! documented noise, shared ambient field of AFG and DFG, continuity across days,
//! orbit anchor, tetrahedron, config errors.

use crate::support;

use fgmcal::l1::{read_day, read_prior, L1Day, B123_FILL};
use fgmcal::sim::instrument::{noise_sigma, LSB_HIGH, LSB_LOW};
use fgmcal::sim::{read_events, read_truth_day, truth, Phase, SimError};
use fgmcal::time::Tt2000;
use fgmcal::types::{FieldRange, Instrument, Spacecraft};
use support::sim::*;

type FieldBySc = std::collections::BTreeMap<(u8, String), Vec<(i64, [f32; 3])>>;

#[test]
fn archive_reads_and_truth_matches_sensor_model() {
    let dir = tempfile::tempdir().unwrap();
    let c = cfg(
        dir.path(),
        Phase::P1x,
        "2016-07-01",
        2,
        &[1, 3],
        &Instrument::ALL,
    );
    let s = run(&c);
    let days = nc_files(&s);
    assert_eq!(days.len(), 2 * 2 * 2);
    assert_eq!(s.l1_files.len(), 8 + 4, "daily files and priors");
    assert!(s.samples > 0 && s.eclipses >= 2 * 2);
    let l1_root = dir.path().join("l1");
    let truth_root = dir.path().join("truth");
    // Expected per-sample residual rms of b_123 − M·B_OMB − O (noise ⊕ quantisation).
    let expect = |inst: Instrument, fs: f64, lsb: f64| {
        (noise_sigma(inst, fs).powi(2) + lsb * lsb / 12.0).sqrt()
    };
    let mut by_sc: FieldBySc = Default::default();
    for path in &days {
        let r = read_day(path).unwrap_or_else(|e| panic!("{e}"));
        let day: L1Day = r.day;
        for w in &r.warnings {
            assert!(
                matches!(w.rule, fgmcal::l1::WarnRule::FilledSamples),
                "unexpected warning {w}"
            );
        }
        let t = read_truth_day(&truth::truth_path(
            &truth_root,
            day.spacecraft,
            day.instrument,
            day.date,
        ))
        .unwrap();
        assert_eq!(t.epoch, day.epoch, "truth and L1 epochs");
        assert_eq!(t.hk_epoch, day.hk_epoch);
        assert_eq!(t.range, day.range);
        let n_fill = day.b_123.iter().filter(|b| b[0] == B123_FILL).count();
        assert_eq!(n_fill, r.n_fill);
        for (b, &inv) in day.b_123.iter().zip(&t.invalid) {
            assert_eq!(b[0] == B123_FILL, inv == 1);
        }
        // Aux series reach 5-10 min into the neighbouring days.
        let d0 = Tt2000::from_date(day.date).unwrap().0;
        let d1 = Tt2000::from_date(day.date.succ_opt().unwrap()).unwrap().0;
        for s in [&day.hk_epoch, &day.sun_epoch, &day.state_epoch] {
            assert!(s[0] <= d0 - 300_000_000_000 && s[0] >= d0 - 600_000_000_000);
            let l = *s.last().unwrap();
            assert!(l >= d1 + 300_000_000_000 - 20_000_000_000 && l < d1 + 600_000_000_000);
        }
        // Forward model with the prior's ten exact parameters and the true offsets.
        let prior_path = l1_root
            .join(day.spacecraft.to_string())
            .join(day.instrument.as_str())
            .join("cal")
            .join(format!(
                "{}_{}_prior_cal_v1.0.0.csv",
                day.spacecraft, day.instrument
            ));
        let prior = read_prior(&prior_path).unwrap();
        let alpha = day.sensor1_azimuth_deg.to_radians();
        // [range][fast] sums of squared residuals and counts.
        let mut acc = [[(0.0f64, 0usize); 2]; 2];
        for k in 0..day.epoch.len() {
            if t.invalid[k] == 1 {
                continue;
            }
            let tk = day.epoch[k];
            let psi = spin_phase(&day.sun_epoch, tk) + alpha;
            let b = t.b_dmpa[k].map(|x| x as f64);
            let (s, c) = psi.sin_cos();
            let omb = [c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2]];
            let rg = if day.range[k] == 1 {
                FieldRange::High
            } else {
                FieldRange::Low
            };
            let mut p = prior.row_at(rg, Tt2000(tk)).unwrap().params;
            p.o = t.offsets[k].map(|x| x as f64);
            let model = p.forward(omb);
            let fast = k + 1 < day.epoch.len() && day.epoch[k + 1] - tk < 700_000_000
                || k > 0 && tk - day.epoch[k - 1] < 700_000_000;
            let a = &mut acc[day.range[k] as usize][fast as usize];
            for (i, mi) in model.iter().enumerate() {
                let d = day.b_123[k][i] as f64 - mi;
                a.0 += d * d;
                a.1 += 1;
            }
        }
        for (rg, lsb) in [(0usize, LSB_LOW), (1, LSB_HIGH)] {
            for (fast, fs) in [(false, 1.0), (true, 2.0)] {
                let (ss, n) = acc[rg][fast as usize];
                if n < 3000 {
                    continue;
                }
                let rms = (ss / n as f64).sqrt();
                let want = expect(day.instrument, fs, lsb);
                assert!(
                    (rms / want - 1.0).abs() < 0.15,
                    "{} range {rg} fast {fast}: residual rms {rms:.5} nT, documented {want:.5} nT",
                    path.display()
                );
            }
        }
        for (k, b) in t.b_dmpa.iter().enumerate() {
            by_sc
                .entry((day.spacecraft.number(), day.date.to_string()))
                .or_default()
                .push((t.epoch[k], *b));
        }
    }
    // AFG and DFG of a spacecraft see the same field on the same grid.
    for v in by_sc.values() {
        let mut m: std::collections::BTreeMap<i64, Vec<[f32; 3]>> = Default::default();
        for (t, b) in v {
            m.entry(*t).or_default().push(*b);
        }
        let both: Vec<_> = m.values().filter(|x| x.len() == 2).collect();
        assert!(both.len() > 10_000);
        assert!(both.iter().all(|x| x[0] == x[1]));
    }
    // Priors and events.
    for sc in [1u8, 3] {
        let sc = Spacecraft::new(sc).unwrap();
        for inst in Instrument::ALL {
            let ev = read_events(&truth::events_path(&truth_root, sc, inst)).unwrap();
            assert_eq!(ev.seed, 1);
            let p = &ev.perigees[0];
            let anchor = Tt2000::parse_utc("2016-07-01T18:07:00Z").unwrap().0;
            assert_eq!(p.orbit, 479);
            assert!((p.tt2000 - anchor).abs() < 60_000_000_000, "{}", p.time);
            // The prior's O1/O2 errors are 0.1-0.5 nT; the other ten parameters are exact.
            let m = &ev.instrument_model;
            let prior = read_prior(
                &l1_root
                    .join(sc.to_string())
                    .join(inst.as_str())
                    .join(format!("cal/{sc}_{inst}_prior_cal_v1.0.0.csv")),
            )
            .unwrap();
            let low = prior.rows_of(FieldRange::Low).next().unwrap().params;
            assert_eq!(
                (low.g, low.dtheta, low.dphi, low.u3),
                (m.cal_low.g, m.cal_low.dtheta, m.cal_low.dphi, m.cal_low.u3)
            );
            assert_eq!(low.o[2], m.offsets.o3_low_nt);
            let e =
                ((low.o[0] - m.cal_low.o[0]).powi(2) + (low.o[1] - m.cal_low.o[1]).powi(2)).sqrt();
            assert!((0.099..0.501).contains(&e), "prior error {e}");
            for g in m.cal_low.g.iter().chain(&m.cal_high.g) {
                assert!((g - 1.0).abs() <= 0.02);
            }
        }
    }
}

#[test]
fn days_join_seamlessly() {
    let dir = tempfile::tempdir().unwrap();
    let c = cfg(
        dir.path(),
        Phase::P1x,
        "2016-07-01",
        2,
        &[2],
        &[Instrument::Dfg],
    );
    let s = run(&c);
    let days = nc_files(&s);
    let a = read_day(&days[0]).unwrap().day;
    let b = read_day(&days[1]).unwrap().day;
    // Overlapping aux samples carry identical values in both files.
    for (ta, tb, va, vb) in [
        (&a.hk_epoch, &b.hk_epoch, &a.temp_sensor, &b.temp_sensor),
        (
            &a.hk_epoch,
            &b.hk_epoch,
            &a.temp_electronics,
            &b.temp_electronics,
        ),
    ] {
        let mut common = 0;
        for (i, t) in ta.iter().enumerate() {
            if let Ok(j) = tb.binary_search(t) {
                assert_eq!(va[i], vb[j]);
                common += 1;
            }
        }
        assert!(common > 60, "{common} overlapping hk samples");
    }
    for (i, t) in a.sun_epoch.iter().enumerate() {
        if let Some(j) = b.sun_epoch.iter().position(|x| x == t) {
            assert_eq!(a.sun_epoch[i], b.sun_epoch[j]);
        }
    }
    let overlap = a
        .sun_epoch
        .iter()
        .filter(|t| b.sun_epoch.contains(t))
        .count();
    assert!(overlap > 30);
    for (i, t) in a.state_epoch.iter().enumerate() {
        if let Ok(j) = b.state_epoch.binary_search(t) {
            assert_eq!(a.pos_gse[i], b.pos_gse[j]);
            assert_eq!(a.spin_axis_gse[i], b.spin_axis_gse[j]);
        }
    }
    // The field and the offsets are continuous over midnight.
    let root = dir.path().join("truth");
    let ta = read_truth_day(&truth::truth_path(
        &root,
        a.spacecraft,
        a.instrument,
        a.date,
    ))
    .unwrap();
    let tb = read_truth_day(&truth::truth_path(
        &root,
        b.spacecraft,
        b.instrument,
        b.date,
    ))
    .unwrap();
    let (la, fb) = (ta.epoch.len() - 1, 0);
    let dt = (tb.epoch[fb] - ta.epoch[la]) as f64 * 1e-9;
    assert!(dt <= 1.0 + 1e-9, "spacing over midnight {dt} s");
    for i in 0..3 {
        assert!((ta.b_dmpa[la][i] - tb.b_dmpa[fb][i]).abs() < 1.0);
        assert!((ta.offsets[la][i] - tb.offsets[fb][i]).abs() < 1e-3);
    }
}

#[test]
fn tetrahedron_separations_near_apogee() {
    use fgmcal::sim::orbit::{self, Orbit, Orientation};
    let t_ref = Tt2000::parse_utc("2016-07-04T12:00:00Z").unwrap().0;
    let day = 86_400_000_000_000i64;
    let d = orbit::design(
        Orientation::Nightside,
        t_ref,
        (t_ref - 5 * day, t_ref + 5 * day),
    )
    .unwrap();
    let orbits: Vec<Orbit> = (1..=4).map(|k| Orbit::new(&d, &orbit::tetra(k))).collect();
    let apo = orbits[0].perigee_time(481) + (d.period_s * 0.5e9) as i64;
    let p: Vec<_> = orbits.iter().map(|o| o.pos_gei(apo)).collect();
    for i in 0..4 {
        for j in i + 1..4 {
            let s = orbit::separation(p[i], p[j]);
            assert!(
                (10.0..=100.0).contains(&s),
                "mms{} - mms{}: {s:.1} km",
                i + 1,
                j + 1
            );
        }
        let r = fgmcal::sim::geo::norm(p[i]) / fgmcal::sim::geo::RE_KM;
        assert!((r - 12.0).abs() < 0.05, "apogee {r} RE");
    }
    assert!((d.period_s / 3600.0 - 23.84).abs() < 0.02);
}

#[test]
fn bad_config_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let base = cfg(
        dir.path(),
        Phase::P1a,
        "2016-07-01",
        1,
        &[1],
        &[Instrument::Afg],
    );
    let mut cases = Vec::new();
    let mut c = base.clone();
    c.days = 0;
    cases.push(c);
    let mut c = base.clone();
    c.rate_slow = -1.0;
    cases.push(c);
    let mut c = base.clone();
    c.rate_fast = f64::NAN;
    cases.push(c);
    let mut c = base.clone();
    c.deflate = Some(12);
    cases.push(c);
    let mut c = base.clone();
    c.spacecraft.clear();
    cases.push(c);
    let mut c = base.clone();
    c.instruments.clear();
    cases.push(c);
    let mut c = base.clone();
    c.start = chrono::NaiveDate::from_ymd_opt(1960, 1, 1).unwrap();
    cases.push(c);
    for c in cases {
        match fgmcal::sim::simulate(&c, &|_, _| {}) {
            Err(SimError::Config(m)) => assert!(!m.is_empty()),
            other => panic!("expected a config error, got {other:?}"),
        }
    }
    assert_eq!("1x".parse::<Phase>().unwrap(), Phase::P1x);
    assert!("2b".parse::<Phase>().is_err());
    // A missing truth file is a typed error.
    assert!(matches!(
        fgmcal::sim::read_truth_day(&dir.path().join("nope.nc")),
        Err(fgmcal::io::IoError::Read { .. })
    ));
}
