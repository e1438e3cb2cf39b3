//! Table compression on random signals: the bound holds at every sample (checked by
//! the independent evaluator), breaks are honoured, few rows.
use fgmcal::table::compress::{compress, max_deviation, CompressConfig, Compressor, Knot};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn bound_holds_on_random_smooth_signals_with_steps() {
    let mut rows = Vec::new();
    for seed in 0..20u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 20_000;
        let mut t = Vec::with_capacity(n);
        let mut x = 0i64;
        for _ in 0..n {
            x += rng.gen_range(1..3) * 500_000_000; // 0.5–1 s, irregular
            t.push(x);
        }
        let f: Vec<[f64; 3]> = (0..4)
            .map(|_| {
                [
                    rng.gen_range(0.01..0.3),
                    rng.gen_range(1e-4..2e-3),
                    rng.gen_range(0.0..6.3),
                ]
            })
            .collect();
        let breaks: Vec<i64> = (0..3).map(|_| t[rng.gen_range(1..n)]).collect();
        let mut o1 = Vec::with_capacity(n);
        let mut o2 = Vec::with_capacity(n);
        for &ti in &t {
            let s = ti as f64 * 1e-9;
            let step: f64 = breaks.iter().filter(|&&b| ti >= b).count() as f64 * 0.15;
            o1.push(
                f[0][0] * (f[0][1] * s + f[0][2]).sin()
                    + f[1][0] * (f[1][1] * s + f[1][2]).sin()
                    + step,
            );
            o2.push(f[2][0] * (f[2][1] * s + f[2][2]).cos() - step + 1e-3 * rng.gen::<f64>());
        }
        let tol = [0.010, 0.002, 0.05][seed as usize % 3];
        let cfg = CompressConfig {
            tolerance_nt: tol,
            ..CompressConfig::default()
        };
        let c = compress(&t, &o1, &o2, &breaks, &cfg).unwrap();
        // Streamed in uneven chunks (the tables stage pushes a day at a time, and a
        // chunk may end on a break or a repeated time): the same knots.
        let mut s = Compressor::new(&breaks, &cfg).unwrap();
        let mut i = 0;
        while i < n {
            let j = (i + rng.gen_range(1..3000)).min(n);
            s.push(&t[i..j], &o1[i..j], &o2[i..j]).unwrap();
            i = j;
        }
        assert_eq!(s.finish().0, c.knots, "seed {seed}: streamed knots differ");
        let dev = max_deviation(&c.knots, &t, &o1, &o2);
        assert!(dev <= tol, "seed {seed}: {dev} > {tol}");
        assert!(c.knots.windows(2).all(|w| w[0].t < w[1].t));
        // Every break is reproduced: a row at the break and one 1 ns before.
        for &b in &breaks {
            assert!(c.knots.iter().any(|k| k.t == b) && c.knots.iter().any(|k| k.t == b - 1));
        }
        rows.push(c.knots.len());
    }
    println!("rows for 20 000 samples: {rows:?}");
}

#[test]
fn checker_is_independent_and_strict() {
    // A hand-made table: 0 → 1 nT over 10 ns, then constant.
    let k = [
        Knot {
            t: 0,
            o: [0.0, 0.0],
        },
        Knot {
            t: 10,
            o: [1.0, -1.0],
        },
    ];
    assert_eq!(
        max_deviation(
            &k,
            &[0, 5, 10, 20],
            &[0.0, 0.5, 1.0, 1.0],
            &[0.0, -0.5, -1.0, -1.0]
        ),
        0.0
    );
    assert!((max_deviation(&k, &[5], &[0.6], &[-0.5]) - 0.1).abs() < 1e-12);
    assert_eq!(max_deviation(&k, &[-1], &[0.0], &[0.0]), f64::INFINITY);
    assert_eq!(max_deviation(&k, &[5], &[f64::NAN], &[0.0]), 0.0);
}

#[test]
fn repeated_times_and_gaps() {
    let t = vec![0, 0, 1_000_000_000, 5_000_000_000_000, 5_000_000_000_001];
    let o1 = vec![0.0, 0.015, 0.01, 3.0, 3.0];
    let o2 = vec![0.0; 5];
    let c = compress(&t, &o1, &o2, &[], &CompressConfig::default()).unwrap();
    assert!(max_deviation(&c.knots, &t, &o1, &o2) <= 0.01);
}
