//! σ columns on the rows of a compressed table (docs/temperature-model.md §12).
//!
//! The offsets' rows come first ([`super::compress`]); σ then takes those rows and
//! adds one only where it must. Per component the stored σ, linear between rows like
//! O, is an upper envelope of the target σ at every point: never below it, and at
//! most [`SigmaBound::rel`]·σ + [`SigmaBound::abs_nt`] above it.
//!
//! 1. Each row starts at the target there. A segment whose line falls below a point
//!    is raised at both ends by the least-squares amount that lifts the line to that
//!    point, until no point lies above it (raising only ever helps the neighbours).
//! 2. Where the line then lies more than the bound above a point, a row is inserted
//!    at the worst point with the target there; its O1, O2 are the table's own
//!    values there, so the offsets between rows do not change.
//! 3. At a σ break (where σ steps: the span of a jump whose time the data do not
//!    fix), two rows 1 ns apart, as at an offset jump.
//!
//! Repeated until nothing changes. The stored σ is then within the bound of the
//! target at every point, and at or above it.

use super::compress::Knot;
pub use super::compress::SigmaBound;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SigmaError {
    #[error("sigma: {t} times, {s1} and {s2} values")]
    Length { t: usize, s1: usize, s2: usize },
    #[error("sigma: an upper limit lies below its target")]
    Bound,
    #[error("sigma: no rows")]
    NoRows,
}

/// The table's rows (with any rows σ needs inserted) and σ1, σ2 at each.
#[derive(Clone, Debug, PartialEq)]
pub struct SigmaRows {
    pub knots: Vec<Knot>,
    pub sigma: Vec<[f64; 2]>,
    /// Rows inserted for σ.
    pub inserted: usize,
}

/// The offsets of `knots` at t, linear between rows, the first held before the start
/// and the last after the end.
fn table_at(knots: &[Knot], t: i64) -> [f64; 2] {
    super::compress::table_at(knots, t).unwrap_or(knots[0].o)
}

/// σ on the rows of `knots` for the target σ `s` at the sorted points `t` (NaN:
/// not constrained), at most `hi` there (≥ `s`), with σ steps at `breaks` (module
/// text).
pub fn sigma_rows(
    knots: &[Knot],
    t: &[i64],
    s: [&[f64]; 2],
    hi: [&[f64]; 2],
    breaks: &[i64],
) -> Result<SigmaRows, SigmaError> {
    if [s[0].len(), s[1].len(), hi[0].len(), hi[1].len()]
        .iter()
        .any(|&n| n != t.len())
    {
        return Err(SigmaError::Length {
            t: t.len(),
            s1: s[0].len(),
            s2: s[1].len(),
        });
    }
    if (0..t.len()).any(|i| (0..2).any(|c| hi[c][i] < s[c][i])) {
        return Err(SigmaError::Bound);
    }
    if knots.is_empty() {
        return Err(SigmaError::NoRows);
    }
    let mut kn: Vec<Knot> = knots.to_vec();
    let mut inserted = 0;
    // σ breaks: rows at tb − 1 ns and tb where the table has none.
    for &tb in breaks {
        if tb <= kn[0].t || tb > kn[kn.len() - 1].t {
            continue;
        }
        for x in [tb - 1, tb] {
            let k = kn.partition_point(|k| k.t < x);
            if kn.get(k).is_none_or(|k| k.t != x) {
                kn.insert(
                    k,
                    Knot {
                        t: x,
                        o: table_at(knots, x),
                    },
                );
                inserted += 1;
            }
        }
    }
    // The target at a row: the points' value there, linear between points, the
    // nearest point's beyond them; at a break's left row, from the left.
    let target_at = |x: i64, c: usize| -> f64 {
        let k = t.partition_point(|&v| v <= x);
        let (a, b) = (k.checked_sub(1), (k < t.len()).then_some(k));
        let v = |i: usize| s[c][i];
        match (a, b) {
            (Some(i), _) if t[i] == x && v(i).is_finite() => v(i),
            (Some(i), Some(j)) if v(i).is_finite() && v(j).is_finite() => {
                let f = (x - t[i]) as f64 / (t[j] - t[i]) as f64;
                v(i) + f * (v(j) - v(i))
            }
            (Some(i), _) if v(i).is_finite() => v(i),
            (_, Some(j)) if v(j).is_finite() => v(j),
            _ => 0.0,
        }
    };
    let mut sig: Vec<[f64; 2]> = Vec::new();
    // Each round inserts at interior points only, so the rounds end; the cap only
    // bounds the time on a pathological target.
    for round in 0.. {
        // 1: each row at its target, raised by the most that either of its two
        // segments needs to lie at or above every point (a raised end only lifts a
        // line, so one pass holds every segment).
        sig.clear();
        sig.extend(kn.iter().map(|k| [target_at(k.t, 0), target_at(k.t, 1)]));
        let mut need = vec![[0.0f64; 2]; kn.len()];
        // Per segment, the point of its largest deficit (where a row would help most).
        let mut low: Vec<Option<i64>> = vec![None; kn.len()];
        for k in 0..kn.len().saturating_sub(1) {
            let (t0, t1) = (kn[k].t, kn[k + 1].t);
            let (i0, i1) = (
                t.partition_point(|&v| v < t0),
                t.partition_point(|&v| v < t1),
            );
            let mut worst = 0.0f64;
            for c in 0..2 {
                let mut d = 0.0f64;
                for i in i0..i1 {
                    let w = (t[i] - t0) as f64 / (t1 - t0) as f64;
                    let di = s[c][i] - (sig[k][c] + w * (sig[k + 1][c] - sig[k][c]));
                    if di > d {
                        d = di;
                        if di > worst && t[i] > t0 {
                            worst = di;
                            low[k] = Some(t[i]);
                        }
                    }
                }
                // A slight excess so that rounding cannot leave a point above.
                let d = if d > 0.0 {
                    d * (1.0 + 1e-9) + 1e-15
                } else {
                    0.0
                };
                need[k][c] = need[k][c].max(d);
                need[k + 1][c] = need[k + 1][c].max(d);
            }
        }
        for (v, n) in sig.iter_mut().zip(&need) {
            v[0] += n[0];
            v[1] += n[1];
        }
        lower(&kn, t, s, &mut sig, &target_at);
        // 2: where a segment lies too far above a point (its rows included), a row
        // at its largest deficit (or, without one, at its worst point).
        let mut add: Vec<i64> = Vec::new();
        for k in 0..kn.len().saturating_sub(1) {
            let (t0, t1) = (kn[k].t, kn[k + 1].t);
            let (i0, i1) = (
                t.partition_point(|&v| v < t0),
                t.partition_point(|&v| v <= t1),
            );
            let mut worst = (0.0, None);
            for i in i0..i1 {
                let w = (t[i] - t0) as f64 / (t1 - t0) as f64;
                for c in 0..2 {
                    if !s[c][i].is_finite() {
                        continue;
                    }
                    let over = sig[k][c] + w * (sig[k + 1][c] - sig[k][c]) - hi[c][i];
                    if over > worst.0 {
                        worst = (over, Some(t[i]).filter(|&x| x > t0 && x < t1));
                    }
                }
            }
            if worst.0 > 0.0 {
                if let Some(x) = low[k].or(worst.1) {
                    add.push(x);
                }
            }
        }
        add.sort_unstable();
        add.dedup();
        if add.is_empty() || round == 64 {
            break;
        }
        for x in add {
            let k = kn.partition_point(|k| k.t < x);
            kn.insert(
                k,
                Knot {
                    t: x,
                    o: table_at(knots, x),
                },
            );
            inserted += 1;
        }
    }
    Ok(SigmaRows {
        knots: kn,
        sigma: sig,
        inserted,
    })
}

/// Lowers each row's σ as far as the points of its two segments allow with its
/// neighbours held (and not below its own target), sweep after sweep: every step
/// keeps each point at or below the lines, so the envelope stays one and only its
/// excess shrinks where a row was raised for a point near the other end.
fn lower(
    kn: &[Knot],
    t: &[i64],
    s: [&[f64]; 2],
    sig: &mut [[f64; 2]],
    target_at: &dyn Fn(i64, usize) -> f64,
) {
    const SWEEPS: usize = 8;
    let n = kn.len();
    let seg = |k: usize| {
        let a = t.partition_point(|&v| v < kn[k].t);
        let b = match kn.get(k + 1) {
            Some(q) => t.partition_point(|&v| v < q.t),
            None => a,
        };
        (a, b)
    };
    for _ in 0..SWEEPS {
        for k in 0..n {
            for c in 0..2 {
                let mut need = target_at(kn[k].t, c);
                if k > 0 {
                    let (a, b) = seg(k - 1);
                    let (t0, t1) = (kn[k - 1].t, kn[k].t);
                    for i in a..b {
                        let w = (t[i] - t0) as f64 / (t1 - t0) as f64;
                        if w > 1e-9 && s[c][i].is_finite() {
                            need = need.max((s[c][i] - (1.0 - w) * sig[k - 1][c]) / w);
                        }
                    }
                }
                if k + 1 < n {
                    let (a, b) = seg(k);
                    let (t0, t1) = (kn[k].t, kn[k + 1].t);
                    for i in a..b {
                        let w = (t[i] - t0) as f64 / (t1 - t0) as f64;
                        if w < 1.0 - 1e-9 && s[c][i].is_finite() {
                            need = need.max((s[c][i] - w * sig[k + 1][c]) / (1.0 - w));
                        }
                    }
                }
                // A slight excess against rounding; never raised here.
                let v = need * (1.0 + 1e-9) + 1e-15;
                if v < sig[k][c] {
                    sig[k][c] = v;
                }
            }
        }
    }
}

/// Adds the compression's part to each row's σ in quadrature: `scale` times the rms
/// of `dev` (table − o(t) at the sorted points `t`, per axis) over the row's two
/// segments, each point weighted by the time it stands for (half the distance to its
/// neighbours, at most 2 min). A row whose segments hold no point keeps its σ.
pub fn add_deviation(rows: &mut SigmaRows, t: &[i64], dev: &[[f64; 2]], scale: f64) {
    let n = t.len().min(dev.len());
    let kn = &rows.knots;
    // Per segment [k, k+1) (the last to the end): Σ w·dev² and Σ w per axis.
    let mut acc = vec![[(0.0f64, 0.0f64); 2]; kn.len()];
    for i in 0..n {
        let k = kn.partition_point(|q| q.t <= t[i]);
        if k == 0 {
            continue;
        }
        let a = if i > 0 { t[i] - t[i - 1] } else { 0 };
        let b = if i + 1 < n { t[i + 1] - t[i] } else { 0 };
        let w = (0.5 * (a + b) as f64).clamp(1e9, 120e9);
        for (a, &d) in acc[k - 1].iter_mut().zip(&dev[i]) {
            if d.is_finite() {
                a.0 += w * d * d;
                a.1 += w;
            }
        }
    }
    for (k, sk) in rows.sigma.iter_mut().enumerate().take(kn.len()) {
        for (c, s) in sk.iter_mut().enumerate() {
            let (mut num, mut den) = acc[k][c];
            if k > 0 {
                num += acc[k - 1][c].0;
                den += acc[k - 1][c].1;
            }
            if den > 0.0 {
                *s = s.hypot(scale * (num / den).sqrt());
            }
        }
    }
}

/// The largest amount by which the σ of `rows` lies below the target at the points
/// (≤ 0: an upper envelope), and the largest by which it exceeds the upper limit.
pub fn sigma_check(rows: &SigmaRows, t: &[i64], s: [&[f64]; 2], hi: [&[f64]; 2]) -> (f64, f64) {
    let (mut below, mut over) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let kn = &rows.knots;
    for (i, &x) in t.iter().enumerate() {
        let k = kn.partition_point(|k| k.t <= x);
        if k == 0 {
            continue;
        }
        let (a, sa) = (&kn[k - 1], rows.sigma[k - 1]);
        let v = match kn.get(k) {
            Some(b) => {
                let f = (x - a.t) as f64 / (b.t - a.t) as f64;
                let sb = rows.sigma[k];
                [sa[0] + f * (sb[0] - sa[0]), sa[1] + f * (sb[1] - sa[1])]
            }
            None => sa,
        };
        for c in 0..2 {
            if s[c][i].is_finite() {
                below = below.max(s[c][i] - v[c]);
                over = over.max(v[c] - hi[c][i]);
            }
        }
    }
    (below, over)
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: i64 = 3_600_000_000_000;

    #[test]
    fn envelope_holds_and_steps_cost_rows_only_where_needed() {
        // Rows every 2 h; σ a slow bump with a 40-min step of 0.15 nT in the middle.
        let knots: Vec<Knot> = (0..7)
            .map(|k| Knot {
                t: k * 2 * H,
                o: [k as f64, 0.0],
            })
            .collect();
        let t: Vec<i64> = (0..=1200).map(|i| i * 12 * H / 1200).collect();
        let (lo, hi) = (5 * H + H / 3, 6 * H);
        let s1: Vec<f64> = t
            .iter()
            .map(|&x| {
                let base = 0.006 + 0.002 * ((x as f64 / H as f64) * 0.5).sin();
                if x >= lo && x < hi {
                    0.15
                } else {
                    base
                }
            })
            .collect();
        let s2: Vec<f64> = s1.iter().map(|v| v * 0.8).collect();
        let b = SigmaBound {
            rel: 0.25,
            abs_nt: 0.002,
            free_nt: 0.0,
            ..SigmaBound::default()
        };
        let lim = |v: &[f64], b: &SigmaBound| -> Vec<f64> {
            v.iter().map(|&x| b.upper(x, 0.0)).collect()
        };
        let (h1, h2) = (lim(&s1, &b), lim(&s2, &b));
        let r = sigma_rows(&knots, &t, [&s1, &s2], [&h1, &h2], &[lo, hi]).unwrap();
        let (below, over) = sigma_check(&r, &t, [&s1, &s2], [&h1, &h2]);
        assert!(below <= 1e-12, "below {below}");
        assert!(over <= 1e-12, "over {over}");
        // The step's four rows, and few others for the slow part.
        assert!(
            r.inserted >= 4 && r.inserted <= 8,
            "{} rows inserted",
            r.inserted
        );
        // The offsets are the table's own at every inserted row.
        for k in &r.knots {
            let o = table_at(&knots, k.t);
            assert!((k.o[0] - o[0]).abs() < 1e-12);
        }
        // Without the breaks the envelope still holds, at more rows.
        let r2 = sigma_rows(&knots, &t, [&s1, &s2], [&h1, &h2], &[]).unwrap();
        let (below, over) = sigma_check(&r2, &t, [&s1, &s2], [&h1, &h2]);
        assert!(below <= 1e-12 && over <= 1e-12);
        // A smooth σ on the same rows needs no row at all.
        let loose = SigmaBound {
            rel: 10.0,
            abs_nt: 1.0,
            ..b
        };
        let h3 = lim(&s2, &loose);
        let r3 = sigma_rows(&knots, &t, [&s2, &s2], [&h3, &h3], &[]).unwrap();
        assert_eq!(r3.inserted, 0);
        // With a part added in quadrature the envelope may lie further above σ.
        assert!(b.upper(0.003, 0.004) - 0.003 > b.upper(0.003, 0.0) - 0.003);
        assert!(b.upper(0.003, 0.004).hypot(0.004) <= 1.25 * 0.005 + 0.002 + 1e-15);
        // Below free_nt a σ may stand anywhere up to it.
        let free = SigmaBound {
            free_nt: 0.025,
            ..b
        };
        assert!((free.upper(0.003, 0.004).hypot(0.004) - 0.025).abs() < 1e-15);
    }
}
