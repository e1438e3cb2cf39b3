//! Least-squares values for the rows the compressor chose (docs/temperature-model.md
//! §5.2).
//!
//! The compressor ([`super::compress`]) fixes the rows' times and finds values within
//! ε of every point; of all such values it takes the middle of each reachable
//! interval, so the table's deviation from o(t) spreads over the whole band (rms
//! ε/√3). With the times kept, the values that minimise Σ (table − o)² under the same
//! bound are found by projected coordinate descent: each row in turn takes the value
//! that minimises the squared deviation over its two segments, clipped to the
//! interval its points allow, the others held. Every step keeps the bound and lowers
//! the sum, so the rows and the bound stay as they were and only the deviation
//! shrinks. Pinned rows keep their values (the blocks meet on them); a break's two
//! rows belong to the pieces on either side.

use super::compress::Knot;

/// Sweeps over the rows (each lowers Σ dev²; the last ones move by < 10⁻¹⁵ nT).
const SWEEPS: usize = 12;

/// New values for `knots` (times kept) that lower the squared deviation from the
/// points `(t, o1, o2)` (sorted; non-finite values free), keeping every point i within
/// `eps[i]` of the table; knots at `fixed` times keep their values. The table is
/// linear between rows and holds the last row after the end, as the contract reads
/// it. Returns the knots unchanged where a point lies outside the band to begin with.
pub fn refine(knots: &[Knot], t: &[i64], o: [&[f64]; 2], eps: &[f64], fixed: &[i64]) -> Vec<Knot> {
    let mut kn = knots.to_vec();
    let n = kn.len();
    let bad_eps = eps.len() != t.len() || eps.iter().any(|e| !(e.is_finite() && *e > 0.0));
    if n < 2 || t.is_empty() || bad_eps || o[0].len() != t.len() || o[1].len() != t.len() {
        return kn;
    }
    // The points of each segment [k, k+1): indices into t.
    let seg: Vec<(usize, usize)> = (0..n)
        .map(|k| {
            let a = t.partition_point(|&x| x < kn[k].t);
            let b = match kn.get(k + 1) {
                Some(q) => t.partition_point(|&x| x < q.t),
                None => t.len(),
            };
            (a, b)
        })
        .collect();
    let lerp = |kn: &[Knot], k: usize, x: i64, c: usize| -> (f64, f64) {
        // Value at x in segment k, and the weight of row k + 1 there.
        match kn.get(k + 1) {
            Some(q) => {
                let w = (x - kn[k].t) as f64 / (q.t - kn[k].t) as f64;
                (kn[k].o[c] + w * (q.o[c] - kn[k].o[c]), w)
            }
            None => (kn[k].o[c], 0.0),
        }
    };
    // The start must be feasible (it is, from the compressor; a slack for rounding).
    for (k, &(a, b)) in seg.iter().enumerate() {
        for i in a..b {
            let tol = eps[i] * (1.0 + 1e-12);
            for (c, oc) in o.iter().enumerate() {
                if oc[i].is_finite() && (lerp(&kn, k, t[i], c).0 - oc[i]).abs() > tol {
                    return kn;
                }
            }
        }
    }
    let is_fixed: Vec<bool> = kn.iter().map(|k| fixed.contains(&k.t)).collect();
    for _ in 0..SWEEPS {
        for k in 0..n {
            if is_fixed[k] {
                continue;
            }
            for (c, oc) in o.iter().enumerate() {
                // Row k's weight b at each point of its two segments, and the rest r:
                // table = r + b·v.
                let (mut num, mut den) = (0.0, 0.0);
                let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
                let mut take = |r: f64, b: f64, y: f64, eps: f64| {
                    if !y.is_finite() || b <= 0.0 {
                        return;
                    }
                    num += b * (y - r);
                    den += b * b;
                    lo = lo.max((y - eps - r) / b);
                    hi = hi.min((y + eps - r) / b);
                };
                if k > 0 {
                    let (a, e) = seg[k - 1];
                    for i in a..e {
                        let (_, w) = lerp(&kn, k - 1, t[i], c);
                        take((1.0 - w) * kn[k - 1].o[c], w, oc[i], eps[i]);
                    }
                }
                let (a, e) = seg[k];
                for i in a..e {
                    let (_, w) = lerp(&kn, k, t[i], c);
                    let next = kn.get(k + 1).map_or(0.0, |q| q.o[c]);
                    take(w * next, 1.0 - w, oc[i], eps[i]);
                }
                if den <= 0.0 || lo > hi {
                    continue;
                }
                let v = (num / den).clamp(lo, hi);
                if v.is_finite() {
                    kn[k].o[c] = v;
                }
            }
        }
    }
    kn
}

#[cfg(test)]
mod tests {
    use super::super::compress::{compress, max_deviation, CompressConfig};
    use super::*;

    #[test]
    fn values_move_inside_the_band_and_the_rms_drops() {
        // A curved o(t) with a step: the rows stay, the bound holds, the rms falls.
        let t: Vec<i64> = (0..20_000).map(|i| i * 5_000_000_000).collect();
        let f = |i: usize, c: usize| {
            let x = i as f64 / 2000.0;
            let base = if c == 0 {
                0.3 * x.sin()
            } else {
                0.1 * (x * 1.7).cos() + 0.02 * x
            };
            base + if i >= 12_345 { 0.12 } else { 0.0 }
        };
        let o1: Vec<f64> = (0..t.len()).map(|i| f(i, 0)).collect();
        let o2: Vec<f64> = (0..t.len()).map(|i| f(i, 1)).collect();
        let cfg = CompressConfig::default();
        let tb = t[12_345];
        let c = compress(&t, &o1, &o2, &[tb], &cfg).unwrap();
        let rms = |k: &[Knot]| {
            let mut s = 0.0;
            for (i, &x) in t.iter().enumerate() {
                let j = k.partition_point(|q| q.t <= x) - 1;
                let v = match k.get(j + 1) {
                    Some(q) => {
                        let w = (x - k[j].t) as f64 / (q.t - k[j].t) as f64;
                        k[j].o[0] + w * (q.o[0] - k[j].o[0])
                    }
                    None => k[j].o[0],
                };
                s += (v - o1[i]).powi(2);
            }
            (s / t.len() as f64).sqrt()
        };
        let eps = vec![cfg.pin_reach(); t.len()];
        let first = c.knots[0].t;
        let r = refine(&c.knots, &t, [&o1, &o2], &eps, &[first]);
        assert_eq!(r.len(), c.knots.len());
        assert!(r.iter().zip(&c.knots).all(|(a, b)| a.t == b.t));
        assert_eq!(r[0].o, c.knots[0].o, "a fixed row keeps its value");
        assert!(max_deviation(&r, &t, &o1, &o2) <= cfg.tolerance_nt);
        let (before, after) = (rms(&c.knots), rms(&r));
        assert!(after < 0.98 * before, "rms {before} -> {after}");
    }
}
