//! Candidate jump times from steps in the residuals of a fitted model.
//!
//! A jump inside an orbit that no spin-period step announced (a manoeuvre that
//! barely changed the spin rate) leaves the fitted model with one level for the
//! whole orbit: the residuals r_i = o_i − o(t_i) of the good dynamic offsets then
//! step by the jump's size d at its time. For every split k of an orbit's samples
//! (at least `min_side` on each side) the weighted level difference
//!
//!   d_k = Σ_{i≥k} w_i r_i / Σ_{i≥k} w_i − Σ_{i<k} w_i r_i / Σ_{i<k} w_i,  w_i = 1/σ_i²,
//!
//! has 1σ s_k = √(1/Σ_{i<k} w_i + 1/Σ_{i≥k} w_i)·χ, with χ the residuals' reduced χ
//! (at least 1). The split of largest |d_k|/s_k over both axes is a candidate when
//! |d_k| ≥ `min_nt` and |d_k|/s_k ≥ `nsigma` on one axis. A candidate only splits
//! the orbit for the fit; the jump itself is still decided by the level-difference
//! test there, so a spurious candidate costs a cell, not a false jump.

use super::{OffsetSample, TempModel};

/// Fewest samples on each side of a residual split.
const MIN_SIDE: usize = 4;

/// Candidate times (between the two samples of the best split) per orbit, sorted.
pub fn residual_step_candidates(
    model: &TempModel,
    samples: &[OffsetSample],
    min_nt: f64,
    nsigma: f64,
) -> Vec<i64> {
    let mut by_orbit: std::collections::BTreeMap<i64, Vec<&OffsetSample>> = Default::default();
    for s in samples {
        let ok = s.good
            && s.o.iter().all(|v| v.is_finite())
            && s.sigma.iter().all(|v| v.is_finite() && *v > 0.0);
        if ok {
            by_orbit.entry(s.orbit).or_default().push(s);
        }
    }
    let mut out = Vec::new();
    for (_, mut v) in by_orbit {
        if v.len() < 2 * MIN_SIDE {
            continue;
        }
        v.sort_by_key(|s| s.t);
        let t: Vec<i64> = v.iter().map(|s| s.t).collect();
        let [m1, m2] = model.eval(&t);
        let mut best: Option<(f64, i64)> = None;
        for axis in 0..2 {
            let m = if axis == 0 { &m1 } else { &m2 };
            let r: Vec<f64> = v.iter().zip(m).map(|(s, m)| s.o[axis] - m).collect();
            let w: Vec<f64> = v
                .iter()
                .map(|s| 1.0 / (s.sigma[axis] * s.sigma[axis]))
                .collect();
            if r.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let n = r.len();
            let chi = (r.iter().zip(&w).map(|(r, w)| r * r * w).sum::<f64>() / n as f64)
                .sqrt()
                .max(1.0);
            let (sw, swr) = w
                .iter()
                .zip(&r)
                .fold((0.0, 0.0), |(a, b), (w, r)| (a + w, b + w * r));
            let (mut bw, mut bwr) = (0.0, 0.0);
            for k in 0..n {
                if k >= MIN_SIDE && n - k >= MIN_SIDE {
                    let (aw, awr) = (sw - bw, swr - bwr);
                    let d = awr / aw - bwr / bw;
                    let s = (1.0 / bw + 1.0 / aw).sqrt() * chi;
                    let z = d.abs() / s;
                    if d.abs() >= min_nt && z >= nsigma && best.is_none_or(|(b, _)| z > b) {
                        best = Some((z, t[k - 1] / 2 + t[k] / 2));
                    }
                }
                bw += w[k];
                bwr += w[k] * r[k];
            }
        }
        if let Some((_, tc)) = best {
            out.push(tc);
        }
    }
    out.sort_unstable();
    out
}
