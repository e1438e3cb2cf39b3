//! The spin tone spin by spin, and the time of a step in it (docs/offsets.md §14).
//!
//! Within one spin [t_k, t_{k+1}) the spin-plane magnitude is, to first order,
//! m(t) = |B⊥| + d_x cos θ + d_y sin θ (θ the azimuth of the measured spin-plane field
//! in OMB): a least-squares fit of m = α + β (t − t_mid) + d_x cos θ + d_y sin θ gives
//! the spin's tone d_k, the offset error of the spin-plane field in OMB. An offset
//! jump steps d_k by the jump (in OMB) between two spins; [`locate_step`] finds that
//! spin boundary by least squares: the two-level model d_k = μ + γ (t_k − t_c) + Δ·[k ≥
//! j] (a common trend for the slow, temperature-driven change) is fitted for every
//! split j, and the split of least residual wins. With a 0.1–0.2 nT jump and the
//! ~50 pT per-spin scatter of quiet lobe fluctuations, the split is right to a spin or
//! two.

/// The tone of one spin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpinTone {
    /// Start and end of the spin (its sun pulses), s.
    pub start_s: f64,
    pub end_s: f64,
    /// In-phase and quadrature amplitude of the spin-frequency line of |B⊥| (the
    /// residual spin-plane offset in OMB), nT.
    pub d: [f64; 2],
    /// Samples used.
    pub n: usize,
}

/// Solves the small symmetric system `a x = b` (Gaussian elimination, partial pivot).
fn solve<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for c in 0..N {
        let p = (c..N).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..N {
            let f = a[r][c] / a[c][c];
            for k in c..N {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; N];
    for c in (0..N).rev() {
        let s: f64 = (c + 1..N).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The tone of every whole spin between consecutive `sun` pulses (s) in the samples
/// `times` (s, increasing) with the spin-plane field `b_omb` (OMB, nT; non-finite
/// samples skipped). A spin with fewer than 8 samples, or longer than 1.5 times the
/// median spin (a missing pulse), is left out.
pub fn per_spin_tones(times: &[f64], b_omb: &[[f64; 3]], sun: &[f64]) -> Vec<SpinTone> {
    let mut periods: Vec<f64> = sun.windows(2).map(|w| w[1] - w[0]).collect();
    periods.sort_by(f64::total_cmp);
    let med = periods.get(periods.len() / 2).copied().unwrap_or(f64::NAN);
    let mut out = Vec::new();
    for w in sun.windows(2) {
        let (a, b) = (w[0], w[1]);
        if !(b - a < 1.5 * med) {
            continue;
        }
        let i0 = times.partition_point(|&t| t < a);
        let i1 = times.partition_point(|&t| t < b);
        let mid = 0.5 * (a + b);
        let mut ata = [[0.0; 4]; 4];
        let mut atb = [0.0; 4];
        let mut n = 0;
        for i in i0..i1.min(b_omb.len()) {
            let v = b_omb[i];
            if !(v[0].is_finite() && v[1].is_finite()) {
                continue;
            }
            let m = v[0].hypot(v[1]);
            if m <= 0.0 {
                continue;
            }
            let row = [1.0, times[i] - mid, v[0] / m, v[1] / m];
            for r in 0..4 {
                atb[r] += row[r] * m;
                for c in 0..4 {
                    ata[r][c] += row[r] * row[c];
                }
            }
            n += 1;
        }
        if n < 8 {
            continue;
        }
        if let Some(x) = solve(ata, atb) {
            out.push(SpinTone {
                start_s: a,
                end_s: b,
                d: [x[2], x[3]],
                n,
            });
        }
    }
    out
}

/// A located step of the spin tone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToneStep {
    /// The spin boundary where the step lies (the start of the first spin after it), s.
    pub t_s: f64,
    /// The step Δ (after − before), OMB, nT.
    pub d: [f64; 2],
    /// The tone just before the step (trend included), OMB, nT.
    pub before: [f64; 2],
    /// |Δ| over its standard error (from the residual scatter).
    pub significance: f64,
    /// Variance of one spin's tone about the two-level model, per component, nT²:
    /// the spin-to-spin scatter plus the tone's own estimation noise.
    pub scatter: f64,
    /// The splits the tones do not tell from the best, s: the first and last spin
    /// boundary whose residual sum lies within [`SPLIT_DRSS`] scatter variances of the
    /// least (a likelihood-ratio interval of the split, both components).
    pub span_s: (f64, f64),
}

/// Residual sum, in scatter variances, by which a split may exceed the best one and
/// still be taken as possible (about 99 % for the two components' χ²₂).
pub const SPLIT_DRSS: f64 = 9.2;

/// The spin boundary in (lo_s, hi_s) at which the tones step (see the module text),
/// with at least `min_side` spins on each side; None with too few spins. Spins are
/// weighted down where they scatter (Huber weights from the residuals of a first
/// pass, k = 2 robust σ), so a burst of activity does not pull the split.
pub fn locate_step(tones: &[SpinTone], lo_s: f64, hi_s: f64, min_side: usize) -> Option<ToneStep> {
    let mut w = vec![1.0; tones.len()];
    let first = locate_weighted(tones, &w, lo_s, hi_s, min_side)?;
    // Huber weights from the first pass's residuals.
    let mut r: Vec<f64> = first.1.iter().map(|v| v.abs()).collect();
    r.sort_by(f64::total_cmp);
    let scale = 1.4826 * r[r.len() / 2] / std::f64::consts::SQRT_2;
    if scale > 0.0 {
        for (wi, ri) in w.iter_mut().zip(&first.1) {
            let z = ri.abs() / (2.0 * scale);
            *wi = if z > 1.0 { 1.0 / z } else { 1.0 };
        }
    }
    Some(locate_weighted(tones, &w, lo_s, hi_s, min_side)?.0)
}

/// The weighted least-squares split, with each spin's residual length.
fn locate_weighted(
    tones: &[SpinTone],
    wt: &[f64],
    lo_s: f64,
    hi_s: f64,
    min_side: usize,
) -> Option<(ToneStep, Vec<f64>)> {
    let n = tones.len();
    let min_side = min_side.max(2);
    if n < 2 * min_side + 3 {
        return None;
    }
    let tc = 0.5 * (tones[0].start_s + tones[n - 1].end_s);
    let x: Vec<f64> = tones
        .iter()
        .map(|s| 0.5 * (s.start_s + s.end_s) - tc)
        .collect();
    // For split j (first spin after the step) fit both components with (1, x, [k ≥ j]).
    type Best = (f64, usize, [f64; 2], Vec<f64>, [f64; 2]);
    let mut best: Option<Best> = None;
    let mut profile: Vec<(f64, f64)> = Vec::new();
    for j in min_side..=n - min_side {
        let tb = tones[j].start_s;
        if tb <= lo_s || tb >= hi_s {
            continue;
        }
        let mut ata = [[0.0; 3]; 3];
        let mut atb = [[0.0; 3]; 2];
        for (k, s) in tones.iter().enumerate() {
            let row = [1.0, x[k], if k >= j { 1.0 } else { 0.0 }];
            for r in 0..3 {
                for c in 0..3 {
                    ata[r][c] += wt[k] * row[r] * row[c];
                }
                for comp in 0..2 {
                    atb[comp][r] += wt[k] * row[r] * s.d[comp];
                }
            }
        }
        let (Some(p0), Some(p1)) = (solve(ata, atb[0]), solve(ata, atb[1])) else {
            continue;
        };
        let res: Vec<f64> = tones
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let step = if k >= j { 1.0 } else { 0.0 };
                let r0 = s.d[0] - (p0[0] + p0[1] * x[k] + p0[2] * step);
                let r1 = s.d[1] - (p1[0] + p1[1] * x[k] + p1[2] * step);
                r0.hypot(r1)
            })
            .collect();
        let rss: f64 = res.iter().zip(wt).map(|(r, w)| w * r * r).sum();
        profile.push((tb, rss));
        if best.as_ref().is_none_or(|b| rss < b.0) {
            let xb = tones[j].start_s - tc;
            let before = [p0[0] + p0[1] * xb, p1[0] + p1[1] * xb];
            best = Some((rss, j, [p0[2], p1[2]], res, before));
        }
    }
    let (rss, j, d, res, before) = best?;
    // Standard error of Δ for a step with j before and n − j after, per component
    // (weighted counts).
    let wsum: f64 = wt.iter().sum();
    let (wb, wa) = (wt[..j].iter().sum::<f64>(), wt[j..].iter().sum::<f64>());
    let s2 = rss / (2.0 * (wsum - 3.0)).max(1.0);
    let se = (s2 * (1.0 / wb.max(1e-9) + 1.0 / wa.max(1e-9))).sqrt();
    let near: Vec<f64> = profile
        .iter()
        .filter(|p| p.1 <= rss + SPLIT_DRSS * s2)
        .map(|p| p.0)
        .collect();
    let span_s = (
        near.iter().copied().fold(tones[j].start_s, f64::min),
        near.iter().copied().fold(tones[j].start_s, f64::max),
    );
    Some((
        ToneStep {
            t_s: tones[j].start_s,
            d,
            before,
            significance: d[0].hypot(d[1]) / se.max(1e-300),
            scatter: s2,
            span_s,
        },
        res,
    ))
}

/// One spin's samples: (t, m = |B⊥|, û = B⊥/|B⊥|).
type SpinPts = Vec<(f64, f64, [f64; 2])>;
/// A spin: its start and end (s) and its samples.
type Spin = (f64, f64, SpinPts);

/// The normal equations of y = α + β (t − mid) + c·û over one spin's samples, with
/// y = `y(t, m, û)`, and Σy².
fn spin_normal(
    pts: &SpinPts,
    mid: f64,
    y: impl Fn(f64, f64, [f64; 2]) -> f64,
) -> ([[f64; 4]; 4], [f64; 4], f64) {
    let mut ata = [[0.0; 4]; 4];
    let mut atb = [0.0; 4];
    let mut yy = 0.0;
    for &(t, m, u) in pts {
        let y = y(t, m, u);
        let row = [1.0, t - mid, u[0], u[1]];
        for r in 0..4 {
            for c in 0..4 {
                ata[r][c] += row[r] * row[c];
            }
            atb[r] += row[r] * y;
        }
        yy += y * y;
    }
    (ata, atb, yy)
}

/// The `REFINE_SPINS` whole spins either side of the sun pulse at `t_s`, each with its
/// valid samples; None where the pulses do not reach that far.
fn spins_at(times: &[f64], b_omb: &[[f64; 3]], sun: &[f64], t_s: f64) -> Option<Vec<Spin>> {
    let k = sun.partition_point(|&x| x < t_s - 1e-6);
    if k < REFINE_SPINS || k + REFINE_SPINS >= sun.len() {
        return None;
    }
    let spins = (k - REFINE_SPINS..k + REFINE_SPINS)
        .map(|i| {
            let (a, b) = (sun[i], sun[i + 1]);
            let i0 = times.partition_point(|&t| t < a);
            let i1 = times.partition_point(|&t| t < b).min(b_omb.len());
            let pts = (i0..i1)
                .filter_map(|j| {
                    let v = b_omb[j];
                    let m = v[0].hypot(v[1]);
                    (m > 0.0 && m.is_finite()).then(|| (times[j], m, [v[0] / m, v[1] / m]))
                })
                .collect();
            (a, b, pts)
        })
        .collect();
    Some(spins)
}

/// How much the residuals of the spins' free fits (m = α + β (t − t_mid) + c·û) are
/// worth less than white noise: (1 + ρ)/(1 − ρ), ρ their pooled lag-one
/// autocorrelation clamped to [0, 0.9] (so 1 ≤ F ≤ 19). The sky's fluctuations are
/// red, so the samples of one spin say less about where a step lies than their count
/// suggests (docs/offsets.md §14).
fn red_factor(spins: &[Spin]) -> f64 {
    let (mut c0, mut c1) = (0.0, 0.0);
    for (a, b, pts) in spins {
        let mid = 0.5 * (a + b);
        let (ata, atb, _) = spin_normal(pts, mid, |_, m, _| m);
        let Some(x) = solve(ata, atb) else { continue };
        let res: Vec<f64> = pts
            .iter()
            .map(|&(t, m, u)| m - (x[0] + x[1] * (t - mid) + x[2] * u[0] + x[3] * u[1]))
            .collect();
        c0 += res.iter().map(|r| r * r).sum::<f64>();
        c1 += res.windows(2).map(|w| w[0] * w[1]).sum::<f64>();
    }
    let rho = if c0 > 0.0 {
        (c1 / c0).clamp(0.0, 0.9)
    } else {
        0.0
    };
    (1.0 + rho) / (1.0 - rho)
}

/// Spins searched on each side of the split by [`refine_step`].
pub const REFINE_SPINS: usize = 3;

/// The step time to a sample: among the samples of the `REFINE_SPINS` spins either
/// side of `step.t_s` (the spin boundaries `sun`), the one at which a step of `step.d`
/// in the tone best explains the spins (docs/offsets.md §14). Each spin k is fitted
/// with m(t) = α + β (t − t_mid) + (c_k + Δ·[t ≥ t_s])·û(t), and its tone c_k is a
/// random effect about the two-level model: `before` ahead of the step, `before + d`
/// after it, with the spin-to-spin variance σ_s² that the tones' scatter leaves once
/// their estimation noise is taken out, and the spins' data weighed down by
/// [`red_factor`]. Where σ_s² is small the neighbouring spins
/// say which spin holds the step; where it is large only the shape inside a spin
/// can. Returns `step.t_s` where the spins are missing.
pub fn refine_step(times: &[f64], b_omb: &[[f64; 3]], sun: &[f64], step: &ToneStep) -> f64 {
    let Some(spins) = spins_at(times, b_omb, sun, step.t_s) else {
        return step.t_s;
    };
    if spins.iter().any(|s| s.2.len() < 8) {
        return step.t_s;
    }
    let after = [step.before[0] + step.d[0], step.before[1] + step.d[1]];
    // Least-squares cost of one spin with its tone drawn toward c0 with weight lam,
    // the step applied from ts on. Also returns the residual variance per sample and
    // the tone's estimation variance (for the weight).
    let cost =
        |pts: &SpinPts, mid: f64, ts: f64, c0: [f64; 2], lam: f64| -> Option<(f64, f64, f64)> {
            let (mut ata, mut atb, mut yy) = spin_normal(pts, mid, |t, m, u| {
                if t >= ts {
                    m - (step.d[0] * u[0] + step.d[1] * u[1])
                } else {
                    m
                }
            });
            let n = pts.len() as f64;
            let tr_inv = {
                // Estimation variance of the tone per unit noise: (AᵀA)⁻¹ of the tone, averaged.
                let e2 = solve(ata, [0.0, 0.0, 1.0, 0.0])?;
                let e3 = solve(ata, [0.0, 0.0, 0.0, 1.0])?;
                0.5 * (e2[2] + e3[3])
            };
            for c in 0..2 {
                ata[2 + c][2 + c] += lam;
                atb[2 + c] += lam * c0[c];
            }
            yy += lam * (c0[0] * c0[0] + c0[1] * c0[1]);
            let x = solve(ata, atb)?;
            let rss = yy - (0..4).map(|r| x[r] * atb[r]).sum::<f64>();
            Some((rss, rss / (n - 4.0).max(1.0), tr_inv))
        };
    // The noise per sample and the tone's estimation variance, from free fits.
    let mut noise = 0.0;
    let mut est = 0.0;
    for (a, b, pts) in &spins {
        let Some((_, v, tr)) = cost(pts, 0.5 * (a + b), f64::INFINITY, [0.0; 2], 0.0) else {
            return step.t_s;
        };
        noise += v / spins.len() as f64;
        est += tr / spins.len() as f64;
    }
    // σ_s² = scatter − estimation noise (floored at a tenth of the scatter).
    let var_s = (step.scatter - noise * est)
        .max(0.1 * step.scatter)
        .max(1e-12);
    let lam = noise * red_factor(&spins) / var_s;
    let mut whole = Vec::with_capacity(spins.len());
    for (a, b, pts) in &spins {
        let mid = 0.5 * (a + b);
        let (Some(x0), Some(x1)) = (
            cost(pts, mid, f64::INFINITY, step.before, lam),
            cost(pts, mid, f64::INFINITY, after, lam),
        ) else {
            return step.t_s;
        };
        whole.push((x0.0, x1.0));
    }
    let mut best = (f64::INFINITY, step.t_s);
    for (i, (a, b, pts)) in spins.iter().enumerate() {
        let mid = 0.5 * (a + b);
        let rest: f64 = whole[..i].iter().map(|w| w.0).sum::<f64>()
            + whole[i + 1..].iter().map(|w| w.1).sum::<f64>();
        for &(t, _, _) in pts {
            if let Some((c, _, _)) = cost(pts, mid, t, step.before, lam) {
                if rest + c < best.0 {
                    best = (rest + c, t);
                }
            }
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    /// A rotating 30 nT spin-plane field with an offset error that steps at `t_jump`.
    /// `noise`: the per-spin scatter of the tone; `sample_noise`: white noise per sample.
    fn data(
        t_jump: f64,
        step: [f64; 2],
        noise: f64,
        sample_noise: f64,
    ) -> (Vec<f64>, Vec<[f64; 3]>, Vec<f64>) {
        data_ar(t_jump, step, noise, sample_noise, 0.0)
    }

    /// As [`data`], with the sample noise red: AR(1) with coefficient `ar` per sample.
    fn data_ar(
        t_jump: f64,
        step: [f64; 2],
        noise: f64,
        sample_noise: f64,
        ar: f64,
    ) -> (Vec<f64>, Vec<[f64; 3]>, Vec<f64>) {
        let mut prev = [0.0f64; 2];
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let p = 20.0;
        let sun: Vec<f64> = (0..=180).map(|k| k as f64 * p).collect();
        let times: Vec<f64> = (0..(180.0 * p * 4.0) as usize)
            .map(|i| i as f64 * 0.25)
            .collect();
        let mut spin_noise = [0.0; 2];
        let b = times
            .iter()
            .map(|&t| {
                if (t / p).fract() < 1e-9 {
                    spin_noise = [
                        noise * r.sample::<f64, _>(StandardNormal),
                        noise * r.sample::<f64, _>(StandardNormal),
                    ];
                }
                let ph = std::f64::consts::TAU * t / p;
                let mut d = [0.02, -0.01];
                if t >= t_jump {
                    d[0] += step[0];
                    d[1] += step[1];
                }
                let n: [f64; 2] = [r.sample(StandardNormal), r.sample(StandardNormal)];
                let w = [0, 1].map(|c| ar * prev[c] + (1.0 - ar * ar).sqrt() * n[c]);
                prev = w;
                [
                    30.0 * ph.cos() + d[0] + spin_noise[0] + sample_noise * w[0],
                    -30.0 * ph.sin() + d[1] + spin_noise[1] + sample_noise * w[1],
                    5.0,
                ]
            })
            .collect();
        (times, b, sun)
    }

    #[test]
    fn a_jump_is_placed_to_a_spin() {
        let (t, b, sun) = data(1234.0, [0.1, -0.08], 0.05, 0.0);
        let tones = per_spin_tones(&t, &b, &sun);
        assert_eq!(tones.len(), 180);
        let s = locate_step(&tones, 0.0, 1e9, 5).unwrap();
        // The jump lies in the spin [1220, 1240): its boundary is 1220 or 1240.
        assert!((s.t_s - 1234.0).abs() <= 2.0 * 20.0, "{s:?}");
        assert!(
            (s.d[0] - 0.1).abs() < 0.03 && (s.d[1] + 0.08).abs() < 0.03,
            "{s:?}"
        );
        assert!(s.significance > 5.0);
        // Inside its spin the step is found to the sample (0.25 s) although the
        // spin-to-spin scatter (50 pT) is half the step.
        let r = refine_step(&t, &b, &sun, &s);
        assert!((r - 1234.0).abs() <= 0.25, "refined {r}");
        // With 20 pT of white noise per sample as well: measured 1234.0 s.
        let (t, b, sun) = data(1234.0, [0.1, -0.08], 0.05, 0.02);
        let s = locate_step(&per_spin_tones(&t, &b, &sun), 0.0, 1e9, 5).unwrap();
        let r = refine_step(&t, &b, &sun, &s);
        assert!((r - 1234.0).abs() <= 0.5, "refined with sample noise {r}");
        // No step: the best split is not significant.
        let (t, b, sun) = data(1e9, [0.0, 0.0], 0.05, 0.0);
        let s = locate_step(&per_spin_tones(&t, &b, &sun), 0.0, 1e9, 5).unwrap();
        assert!(s.significance < 5.0, "{s:?}");
    }

    #[test]
    fn red_sample_noise_is_weighed_as_such() {
        // White sample noise: the factor stays near 1 (measured 1.03).
        let (t, b, sun) = data_ar(1234.0, [0.1, -0.08], 0.05, 0.04, 0.0);
        let f = red_factor(&spins_at(&t, &b, &sun, 1240.0).unwrap());
        eprintln!("white factor {f:.3}");
        assert!((1.0..1.15).contains(&f), "white: {f}");
        // AR(1) at 0.8 per 0.25-s sample (9 for an unfitted series; the fit of α, β
        // and the tone in each spin takes some out): measured 4.72.
        let (t, b, sun) = data_ar(1234.0, [0.1, -0.08], 0.05, 0.04, 0.8);
        let f = red_factor(&spins_at(&t, &b, &sun, 1240.0).unwrap());
        assert!((4.2..5.2).contains(&f), "red: {f}");
        // The step is still placed within a spin or two (measured 1249.75 s, the same
        // without the factor here: on the hard 1a week the factor is what moved mms1
        // AFG from 50 s to 10 s, docs/offsets.md §14).
        let s = locate_step(&per_spin_tones(&t, &b, &sun), 0.0, 1e9, 5).unwrap();
        let r = refine_step(&t, &b, &sun, &s);
        assert!(
            (r - 1234.0).abs() <= 40.0,
            "refined with red noise {r}, split {}",
            s.t_s
        );
        eprintln!("red factor {f:.2}, split {} refined {r}", s.t_s);
    }
}
