//! Orbit module on a synthetic Keplerian MMS-like orbit (1.2 × 12 R_E).
use fgmcal::orbit::{
    find_perigees, number_orbits, orbit_info, radius_re, roi_mask, OrbitAnchor, OrbitConfig,
    OrbitError, EARTH_RADIUS_KM,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const MU: f64 = 398_600.441_8; // km³/s²

struct Kepler {
    a: f64,
    e: f64,
    period_s: f64,
    t_perigee_ns: i64,
}

impl Kepler {
    fn mms() -> Self {
        let rp = 1.2 * EARTH_RADIUS_KM;
        let ra = 12.0 * EARTH_RADIUS_KM;
        let a = 0.5 * (rp + ra);
        Kepler {
            a,
            e: (ra - rp) / (ra + rp),
            period_s: 2.0 * std::f64::consts::PI * (a * a * a / MU).sqrt(),
            // the default anchor epoch, minus 3 min: "a few minutes off"
            t_perigee_ns: 520_668_488_184_000_000 - 180_000_000_000,
        }
    }
    /// Position (km) in a plane inclined by 28° with some argument of perigee.
    fn pos(&self, t_ns: i64) -> [f64; 3] {
        let n = 2.0 * std::f64::consts::PI / self.period_s;
        let m = n * ((t_ns - self.t_perigee_ns) as f64 * 1e-9);
        let mut e_an = m;
        for _ in 0..50 {
            let f = e_an - self.e * e_an.sin() - m;
            e_an -= f / (1.0 - self.e * e_an.cos());
        }
        let x = self.a * (e_an.cos() - self.e);
        let y = self.a * (1.0 - self.e * self.e).sqrt() * e_an.sin();
        let (w, i) = (1.1_f64, 28f64.to_radians());
        let (xr, yr) = (x * w.cos() - y * w.sin(), x * w.sin() + y * w.cos());
        [xr, yr * i.cos(), yr * i.sin()]
    }
    fn r(&self, t_ns: i64) -> f64 {
        let p = self.pos(t_ns);
        (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
    }
    fn perigee(&self, k: i64) -> i64 {
        self.t_perigee_ns + (k as f64 * self.period_s * 1e9).round() as i64
    }
}

/// States at 30 s from orbit `k0` to `k1`, with position noise, duplicates and
/// shuffled order.
fn states(kp: &Kepler, k0: i64, k1: i64, noise_km: f64, seed: u64) -> (Vec<i64>, Vec<[f64; 3]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nd = Normal::new(0.0, noise_km.max(1e-12)).unwrap();
    let t0 = kp.perigee(k0) - 4 * 3600 * 1_000_000_000 + 7_300_000_000; // off-grid
    let t1 = kp.perigee(k1) + 4 * 3600 * 1_000_000_000;
    let mut ep = vec![];
    let mut pos = vec![];
    let mut t = t0;
    while t < t1 {
        let p = kp.pos(t);
        let mut q = p;
        for c in q.iter_mut() {
            *c += nd.sample(&mut rng);
        }
        ep.push(t);
        pos.push(q);
        if rng.gen_bool(0.01) {
            ep.push(t); // duplicate epoch
            pos.push(q);
        }
        t += 30_000_000_000;
    }
    // shuffle a little (swap neighbours)
    for i in (1..ep.len()).step_by(37) {
        ep.swap(i - 1, i);
        pos.swap(i - 1, i);
    }
    (ep, pos)
}

#[test]
fn perigees_to_better_than_one_second() {
    let kp = Kepler::mms();
    println!(
        "ORBIT synthetic: a = {:.1} km, e = {:.4}, period {:.1} s = {:.3} h",
        kp.a,
        kp.e,
        kp.period_s,
        kp.period_s / 3600.0
    );
    let cfg = OrbitConfig::default();
    for noise in [0.0, 0.01, 0.1] {
        let (ep, pos) = states(&kp, -20, 20, noise, 11);
        let per = find_perigees(&ep, &pos, &cfg).unwrap();
        assert_eq!(per.len(), 41, "noise {noise}: {} perigees", per.len());
        let mut worst: f64 = 0.0;
        let mut worst_r: f64 = 0.0;
        for (k, p) in (-20..=20).zip(&per) {
            let dt = (p.tt2000_ns - kp.perigee(k)) as f64 * 1e-9;
            worst = worst.max(dt.abs());
            worst_r = worst_r.max((p.r_km - kp.r(kp.perigee(k))).abs());
        }
        println!(
            "ORBIT perigees (41, 30 s sampling, noise {noise} km per axis): max |dt| = {worst:.4} s, \
             max |dr| = {worst_r:.4} km"
        );
        assert!(worst < 1.0);
    }
}

#[test]
fn numbering_with_anchor() {
    let kp = Kepler::mms();
    let cfg = OrbitConfig::default();
    let (ep, pos) = states(&kp, -30, 30, 0.01, 12);
    let per = find_perigees(&ep, &pos, &cfg).unwrap();
    // anchor a few minutes off the perigee k = 0
    let anchor = OrbitAnchor {
        tt2000_ns: kp.perigee(0) + 240_000_000_000,
        number: 479,
    };
    let orbits = number_orbits(&per, &anchor).unwrap();
    assert_eq!(orbits.len(), 60);
    for o in &orbits {
        let k = o.number - 479;
        assert!((o.start_tt2000_ns - kp.perigee(k)).abs() < 1_000_000_000);
        assert!((o.end_tt2000_ns - kp.perigee(k + 1)).abs() < 1_000_000_000);
    }
    println!(
        "ORBIT numbering: orbits {}..={} over 60 orbits, anchor 4 min off -> 479 at k=0",
        orbits[0].number,
        orbits[orbits.len() - 1].number
    );
    // anchor anywhere within half an orbit of the perigee gives the same numbering
    for off_h in [-11.5, -5.0, 3.0, 11.5] {
        let a = OrbitAnchor {
            tt2000_ns: kp.perigee(0) + (off_h * 3600e9) as i64,
            number: 479,
        };
        assert_eq!(number_orbits(&per, &a).unwrap(), orbits);
    }
    // anchor on another perigee, numbered accordingly
    let a = OrbitAnchor {
        tt2000_ns: kp.perigee(-17) - 120_000_000_000,
        number: 462,
    };
    assert_eq!(number_orbits(&per, &a).unwrap(), orbits);
    // anchor far outside the data
    let a = OrbitAnchor {
        tt2000_ns: kp.perigee(100),
        number: 579,
    };
    assert!(matches!(
        number_orbits(&per, &a),
        Err(OrbitError::AnchorNotCovered { .. })
    ));
    // a state gap hiding perigee k = 5: numbering continues correctly after it
    let lo = kp.perigee(5) - 3 * 3600 * 1_000_000_000;
    let hi = kp.perigee(5) + 3 * 3600 * 1_000_000_000;
    let keep: Vec<usize> = (0..ep.len())
        .filter(|&i| ep[i] < lo || ep[i] > hi)
        .collect();
    let ep2: Vec<i64> = keep.iter().map(|&i| ep[i]).collect();
    let pos2: Vec<[f64; 3]> = keep.iter().map(|&i| pos[i]).collect();
    let per2 = find_perigees(&ep2, &pos2, &cfg).unwrap();
    assert_eq!(per2.len(), per.len() - 1);
    let orb2 = number_orbits(&per2, &anchor).unwrap();
    assert_eq!(orb2.len(), 58); // orbits 483 and 484 lack a perigee
    assert!(orb2.iter().all(|o| orbits.contains(o)));
    assert!(!orb2.iter().any(|o| o.number == 483 || o.number == 484));
}

#[test]
fn roi_mask_and_sample_info() {
    let kp = Kepler::mms();
    let cfg = OrbitConfig::default();
    let (ep, pos) = states(&kp, -2, 2, 0.0, 13);
    let per = find_perigees(&ep, &pos, &cfg).unwrap();
    let orbits = number_orbits(
        &per,
        &OrbitAnchor {
            tt2000_ns: kp.perigee(0),
            number: 479,
        },
    )
    .unwrap();
    // state-level mask against the analytic radius
    let r = radius_re(&pos);
    let m = roi_mask(&r, cfg.roi_min_re);
    for (i, &f) in m.iter().enumerate() {
        assert_eq!(f, kp.r(ep[i]) / EARTH_RADIUS_KM >= 9.0);
    }
    // sample-level info at 1 s over one orbit (orbit 479), every 7 s to keep it fast
    let t0 = kp.perigee(0);
    let samples: Vec<i64> = (0..(kp.period_s as i64 / 7))
        .map(|k| t0 + k * 7_000_000_000)
        .collect();
    let info = orbit_info(&samples, &ep, &pos, &orbits, &cfg).unwrap();
    let mut mismatches = 0;
    let mut max_dr: f64 = 0.0;
    let mut roi_time = 0.0;
    for (&t, inf) in samples.iter().zip(&info) {
        assert_eq!(inf.orbit, Some(479), "t = {t}");
        let r_true = kp.r(t) / EARTH_RADIUS_KM;
        let r_i = inf.r_re.unwrap();
        max_dr = max_dr.max((r_i - r_true).abs());
        if inf.in_roi != (r_true >= 9.0) {
            mismatches += 1;
        }
        if inf.in_roi {
            roi_time += 7.0;
        }
    }
    println!(
        "ORBIT sample info: max |r_interp - r| = {:.2e} R_E; ROI {:.2} h per orbit; \
         {mismatches} ROI flag mismatches at the threshold crossing",
        max_dr,
        roi_time / 3600.0
    );
    assert!(max_dr < 1e-3);
    assert!(mismatches <= 2);
    // outside coverage
    let out = orbit_info(&[ep.iter().min().unwrap() - 1], &ep, &pos, &orbits, &cfg).unwrap();
    assert_eq!(out[0].r_re, None);
    assert!(!out[0].in_roi && out[0].orbit.is_none());
    // errors, not panics
    assert!(find_perigees(&ep[1..], &pos, &cfg).is_err());
    assert!(matches!(
        find_perigees(&[], &[], &cfg),
        Err(OrbitError::TooFewStates(0))
    ));
    let nan = vec![[f64::NAN; 3]; 10];
    assert!(find_perigees(&ep[..10], &nan, &cfg).is_err());
    assert!(number_orbits(&[], &OrbitAnchor::default()).is_err());
}

/// Garbage input: errors or empty results, never a panic.
#[test]
fn garbage_never_panics() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let cfg = OrbitConfig::default();
    let specials = [i64::MIN, i64::MAX, 0, -1, 1, 520_668_488_184_000_000];
    let fspecial = [
        f64::NAN,
        f64::INFINITY,
        -f64::INFINITY,
        0.0,
        1e300,
        -1e300,
        7000.0,
    ];
    for _ in 0..300 {
        let n = rng.gen_range(0..60);
        let ep: Vec<i64> = (0..n)
            .map(|_| {
                if rng.gen_bool(0.2) {
                    specials[rng.gen_range(0..specials.len())]
                } else {
                    rng.gen_range(-1_000_000_000_000i64..1_000_000_000_000)
                }
            })
            .collect();
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|_| {
                [0, 1, 2].map(|_| {
                    if rng.gen_bool(0.2) {
                        fspecial[rng.gen_range(0..fspecial.len())]
                    } else {
                        rng.gen_range(-50_000.0..50_000.0)
                    }
                })
            })
            .collect();
        let per = find_perigees(&ep, &pos, &cfg).unwrap_or_default();
        let anchor = OrbitAnchor {
            tt2000_ns: specials[rng.gen_range(0..specials.len())],
            number: if rng.gen_bool(0.5) { i64::MIN } else { 479 },
        };
        let orbits = number_orbits(&per, &anchor).unwrap_or_default();
        let _ = orbit_info(&ep, &ep, &pos, &orbits, &cfg);
        let _ = roi_mask(&radius_re(&pos), 9.0);
    }
}
