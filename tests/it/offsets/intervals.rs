//! make_intervals: whole spins, ~15 min, and the rejection reasons.
use fgmcal::offsets::synth::{generate, SynthConfig, SynthData};
use fgmcal::offsets::{
    estimate_interval, make_intervals, EstimatorConfig, Interval, IntervalConfig, RejectReason,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn stretch() -> SynthData {
    let c = SynthConfig {
        sample_rate_hz: 8.0,
        duration_s: 7200.0,
        start_s: 1000.0,
        spin_drift: 1e-4,
        ..SynthConfig::default()
    };
    generate(&c, &mut ChaCha8Rng::seed_from_u64(42))
}

fn intervals(s: &SynthData, valid: &[bool], range: &[u8], sun: &[f64]) -> Vec<Interval> {
    make_intervals(&s.times, valid, range, sun, &IntervalConfig::default()).unwrap()
}

/// Index of the interval containing time t.
fn which(iv: &[Interval], t: f64) -> usize {
    iv.iter()
        .position(|i| i.start_s <= t && t < i.end_s)
        .unwrap()
}

#[test]
fn clean_stretch_whole_spins() {
    let s = stretch();
    let n = s.times.len();
    let iv = intervals(&s, &vec![true; n], &vec![0; n], &s.sun_pulses);
    assert!(iv.len() >= 8);
    for (k, i) in iv.iter().enumerate() {
        // boundaries are consecutive sun pulses
        let j = s.sun_pulses.iter().position(|&p| p == i.start_s).unwrap();
        assert_eq!(&s.sun_pulses[j..=j + i.n_spins()], &i.spin_boundaries[..]);
        // samples are exactly those inside
        assert!(s.times[i.samples.start] >= i.start_s);
        assert!(s.times[i.samples.end - 1] < i.end_s);
        assert!(i.samples.start == 0 || s.times[i.samples.start - 1] < i.start_s);
        assert!((i.centre_s - 0.5 * (i.start_s + i.end_s)).abs() < 1e-9);
        if k + 1 < iv.len() {
            assert_eq!(i.end_s, iv[k + 1].start_s);
            assert!(
                (i.end_s - i.start_s - 900.0).abs() <= 10.1,
                "{}",
                i.end_s - i.start_s
            );
            assert_eq!(i.reason, None, "interval {k}: {:?}", i.reason);
        }
    }
    let last = iv.last().unwrap();
    println!(
        "INTERVALS clean 2 h stretch: {} intervals of {} spins ({:.1} s); last {:.1} s -> {:?}",
        iv.len(),
        iv[0].n_spins(),
        iv[0].end_s - iv[0].start_s,
        last.end_s - last.start_s,
        last.reason.map(|r| r.to_string())
    );
    // the accepted intervals give the true offset through the estimator
    for i in iv.iter().filter(|i| i.reason.is_none()) {
        let r = estimate_interval(
            &s.times[i.samples.clone()],
            &s.b_omb[i.samples.clone()],
            &i.spin_boundaries,
            &EstimatorConfig::default(),
        )
        .unwrap();
        let f = r.accepted().expect("accepted");
        for k in 0..2 {
            assert!((f.d_nt[k] - s.offset_nt[k]).abs() < 5.0 * f.sigma_nt[k] + 1e-4);
        }
    }
}

#[test]
fn rejection_reasons() {
    let s = stretch();
    let n = s.times.len();
    let base = intervals(&s, &vec![true; n], &vec![0; n], &s.sun_pulses);
    let mid = |k: usize| base[k].centre_s;

    // 1. data gap of 3 s in interval 1
    let keep: Vec<usize> = (0..n)
        .filter(|&i| !(s.times[i] > mid(1) && s.times[i] < mid(1) + 3.0))
        .collect();
    let t: Vec<f64> = keep.iter().map(|&i| s.times[i]).collect();
    let iv = make_intervals(
        &t,
        &vec![true; t.len()],
        &vec![0; t.len()],
        &s.sun_pulses,
        &IntervalConfig::default(),
    )
    .unwrap();
    let k = which(&iv, mid(1));
    assert!(
        matches!(iv[k].reason, Some(RejectReason::DataGap { max_gap_s }) if (max_gap_s - 3.0).abs() < 0.2)
    );
    assert!(iv
        .iter()
        .enumerate()
        .all(|(j, i)| j == k || j + 1 == iv.len() || i.reason.is_none()));
    // a single dropped sample (gap = 2 cadences) is also a gap at tolerance 1.5
    let t1: Vec<f64> = s
        .times
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != 5000)
        .map(|(_, &t)| t)
        .collect();
    let iv1 = make_intervals(
        &t1,
        &vec![true; n - 1],
        &vec![0; n - 1],
        &s.sun_pulses,
        &IntervalConfig::default(),
    )
    .unwrap();
    assert!(matches!(
        iv1[which(&iv1, s.times[5000])].reason,
        Some(RejectReason::DataGap { .. })
    ));

    // 2. range change inside interval 2
    let mut range = vec![0u8; n];
    for (i, r) in range.iter_mut().enumerate() {
        if s.times[i] > mid(2) {
            *r = 1;
        }
    }
    let iv = intervals(&s, &vec![true; n], &range, &s.sun_pulses);
    assert_eq!(
        iv[which(&iv, mid(2))].reason,
        Some(RejectReason::RangeChange)
    );
    // the following intervals are all in range 1: fine unless a range is required
    assert_eq!(iv[which(&iv, mid(3))].reason, None);
    let req = IntervalConfig {
        required_range: Some(0),
        ..IntervalConfig::default()
    };
    let iv = make_intervals(&s.times, &vec![true; n], &range, &s.sun_pulses, &req).unwrap();
    assert_eq!(
        iv[which(&iv, mid(3))].reason,
        Some(RejectReason::WrongRange { range: 1 })
    );

    // 3. invalid samples: 2 % in interval 3 rejected, 0.5 % in interval 4 accepted
    let mut valid = vec![true; n];
    let r3 = base[3].samples.clone();
    for i in r3.clone().step_by(50) {
        valid[i] = false;
    }
    for i in base[4].samples.clone().step_by(200) {
        valid[i] = false;
    }
    let iv = intervals(&s, &valid, &vec![0; n], &s.sun_pulses);
    assert!(
        matches!(iv[3].reason, Some(RejectReason::TooManyInvalid { fraction }) if (fraction - 0.02).abs() < 0.001)
    );
    assert_eq!(iv[4].reason, None);

    // 4. spin period off nominal: a missing sun pulse in interval 5 (40 s spin), a
    //    sun pulse displaced by 0.3 s in interval 6
    let j5 = s.sun_pulses.iter().position(|&p| p > mid(5)).unwrap();
    let j6 = s.sun_pulses.iter().position(|&p| p > mid(6)).unwrap();
    let mut sun: Vec<f64> = s.sun_pulses.clone();
    sun[j6] += 0.3;
    sun.remove(j5);
    let iv = intervals(&s, &vec![true; n], &vec![0; n], &sun);
    let r5 = iv[which(&iv, mid(5))].reason;
    let r6 = iv[which(&iv, mid(6))].reason;
    assert!(
        matches!(r5, Some(RejectReason::SpinPeriodOffNominal { period_s, .. }) if period_s > 39.0),
        "{r5:?}"
    );
    assert!(
        matches!(r6, Some(RejectReason::SpinPeriodOffNominal { period_s, .. }) if (period_s - 20.3).abs() < 0.05),
        "{r6:?}"
    );
    assert_eq!(iv[which(&iv, mid(4))].reason, None);
    // spin outside [15, 25] s everywhere: a uniformly fast spin
    let fast: Vec<f64> = (0..800).map(|k| 1000.0 + 12.0 * k as f64).collect();
    let iv = intervals(&s, &vec![true; n], &vec![0; n], &fast);
    assert!(iv
        .iter()
        .all(|i| matches!(i.reason, Some(RejectReason::SpinPeriodOffNominal { .. }))));

    for r in [
        r5.unwrap(),
        r6.unwrap(),
        RejectReason::RangeChange,
        iv[0].reason.unwrap(),
    ] {
        println!("INTERVALS reason: {r}");
    }
}

#[test]
fn api_errors_and_edge_cases() {
    let s = stretch();
    let n = s.times.len();
    let cfg = IntervalConfig::default();
    assert!(make_intervals(
        &s.times,
        &vec![true; n - 1],
        &vec![0; n],
        &s.sun_pulses,
        &cfg
    )
    .is_err());
    assert!(make_intervals(
        &s.times,
        &vec![true; n],
        &vec![0; n + 1],
        &s.sun_pulses,
        &cfg
    )
    .is_err());
    let mut t = s.times.clone();
    t.swap(3, 4);
    assert!(make_intervals(&t, &vec![true; n], &vec![0; n], &s.sun_pulses, &cfg).is_err());
    let mut sun = s.sun_pulses.clone();
    sun[3] = f64::NAN;
    assert!(make_intervals(&s.times, &vec![true; n], &vec![0; n], &sun, &cfg).is_err());
    // empty inputs: no intervals, no panic
    assert!(make_intervals(&[], &[], &[], &[], &cfg).unwrap().is_empty());
    assert!(
        make_intervals(&s.times, &vec![true; n], &vec![0; n], &[], &cfg)
            .unwrap()
            .is_empty()
    );
    // sun pulses outside the data
    let late: Vec<f64> = s.sun_pulses.iter().map(|p| p + 1e6).collect();
    assert!(
        make_intervals(&s.times, &vec![true; n], &vec![0; n], &late, &cfg)
            .unwrap()
            .is_empty()
    );
    // bad config
    let bad = IntervalConfig {
        gap_tolerance: 0.5,
        ..cfg
    };
    assert!(make_intervals(&s.times, &vec![true; n], &vec![0; n], &s.sun_pulses, &bad).is_err());
    // short target: 5-spin intervals
    let short = IntervalConfig {
        target_duration_s: 100.0,
        ..cfg
    };
    let iv = make_intervals(&s.times, &vec![true; n], &vec![0; n], &s.sun_pulses, &short).unwrap();
    assert!(iv[..iv.len() - 1]
        .iter()
        .all(|i| i.n_spins() == 5 && i.reason.is_none()));
}

/// Garbage input to make_intervals and estimate_interval: errors or reasons, never a
/// panic.
#[test]
fn garbage_never_panics() {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let fsp = [
        f64::NAN,
        f64::INFINITY,
        -f64::INFINITY,
        0.0,
        1e300,
        -1e300,
        1e-300,
    ];
    let pick = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| {
        if rng.gen_bool(0.1) {
            fsp[rng.gen_range(0..fsp.len())]
        } else {
            rng.gen_range(lo..hi)
        }
    };
    for _ in 0..400 {
        let n = rng.gen_range(0..400);
        let mut t: Vec<f64> = (0..n).map(|_| rng.gen_range(0.0..200.0)).collect();
        if rng.gen_bool(0.7) {
            t.sort_by(|a, b| a.total_cmp(b));
            t.dedup();
        }
        let m = t.len();
        let b: Vec<[f64; 3]> = (0..m)
            .map(|_| {
                [
                    pick(&mut rng, -50.0, 50.0),
                    pick(&mut rng, -50.0, 50.0),
                    0.0,
                ]
            })
            .collect();
        let mut sp: Vec<f64> = (0..rng.gen_range(0..15))
            .map(|_| pick(&mut rng, -10.0, 210.0))
            .collect();
        if rng.gen_bool(0.7) {
            sp.retain(|x| x.is_finite());
            sp.sort_by(|a, b| a.total_cmp(b));
            sp.dedup();
        }
        let valid: Vec<bool> = (0..m).map(|_| rng.gen_bool(0.9)).collect();
        let range: Vec<u8> = (0..m).map(|_| rng.gen_range(0..2)).collect();
        let _ = make_intervals(&t, &valid, &range, &sp, &IntervalConfig::default());
        let cfg = EstimatorConfig {
            min_psd_bins: 1.0,
            ..EstimatorConfig::default()
        };
        let _ = estimate_interval(&t, &b, &sp, &cfg);
        let _ = estimate_interval(&t, &b, &sp, &EstimatorConfig::default());
    }
    // corrupted realistic data
    let c = SynthConfig {
        sample_rate_hz: 8.0,
        duration_s: 300.0,
        ..SynthConfig::default()
    };
    let s = generate(&c, &mut ChaCha8Rng::seed_from_u64(3));
    for k in 0..60 {
        let mut b = s.b_omb.clone();
        for _ in 0..rng.gen_range(0..50) {
            let i = rng.gen_range(0..b.len());
            b[i][rng.gen_range(0..2)] = fsp[rng.gen_range(0..fsp.len())];
        }
        let j0 = rng.gen_range(0..s.spin_boundaries.len());
        let j1 = rng.gen_range(j0..=s.spin_boundaries.len());
        let r = estimate_interval(
            &s.times,
            &b,
            &s.spin_boundaries[j0..j1],
            &EstimatorConfig::default(),
        )
        .expect("valid arrays");
        if let Some(f) = r.accepted() {
            assert!(f.d_nt.iter().all(|x| x.is_finite()), "case {k}: {f:?}");
            assert!(f.sigma_nt.iter().all(|x| x.is_finite() && *x > 0.0));
        }
    }
}
