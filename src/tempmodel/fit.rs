//! The penalised least-squares fit of one window of orbits, one sensor axis:
//!
//! y_i = A(T_i) + e_i·δ(T_i) + L_{p(i)} + noise(σ_i),
//!
//! A a linear B-spline on knots every `a_bin_width` °C, δ a linear B-spline on adaptive
//! knots (bins of ≥ `e_min_per_bin` eclipse points), e_i = 1 for eclipse-branch points,
//! L_p a free level per piece (orbit or segment) with the first piece fixed at 0. The
//! objective is Σ (y_i − ŷ_i)²/σ_i² + λ_A w̄ Σ (Δ²a)² + λ_E w̄ Σ (h̄ Δ(Δδ/h))² with w̄ the
//! mean weight, solved through the normal equations (Cholesky), with iterated clipping
//! of outliers. Optionally a linear drift r·(t − t_ref) is added (segment-level fits),
//! so that a slow drift does not bias the segment levels and the jump sizes.

use super::pwlin::{PwLinear, Spd};
use super::TempModelConfig;

/// One usable offset sample, one axis.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Obs {
    pub temp: f64,
    pub y: f64,
    pub w: f64,
    pub eclipse: bool,
    pub piece: usize,
    /// Time from the window's reference, days (used with the drift term).
    pub days: f64,
    /// Seconds since the end of the last eclipse stretch for an ambient-branch
    /// point inside the recovery span; NaN otherwise.
    pub rec: f64,
    /// Seconds since the start of the eclipse stretch for an eclipse-branch point
    /// inside the onset span; NaN otherwise.
    pub ons: f64,
}

#[derive(Clone, Debug)]
pub(crate) struct AxisFit {
    pub a: PwLinear,
    pub e: Option<PwLinear>,
    /// Post-eclipse recovery term ρ(τ), τ = s since the stretch end (last coef 0).
    pub r: Option<PwLinear>,
    /// Eclipse onset term on the eclipse branch, τ = s since the stretch start (last coef 0).
    pub s: Option<PwLinear>,
    /// Level per piece (None: no data in that piece).
    pub levels: Vec<Option<f64>>,
    /// Linear drift in time, nT/day (0 without the drift term).
    pub drift: f64,
    /// Covariance of the levels (P×P, scaled by max(1, χ²/dof)); NaN where no level.
    pub level_cov: Vec<f64>,
    pub n_used: usize,
    pub n_clipped: usize,
    /// √(χ²/dof) of the used points.
    pub chi_red: f64,
    /// χ² of the used points.
    pub chi2: f64,
}

pub(crate) enum FitFail {
    TooFew,
    Singular,
}

fn a_knots(temps: impl Iterator<Item = f64>, h: f64) -> Vec<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in temps {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let k0 = (lo / h).floor();
    let mut k1 = (hi / h).ceil();
    if k1 <= k0 {
        k1 = k0 + 1.0;
    }
    let m = (k1 - k0).round() as usize + 1;
    (0..m).map(|j| (k0 + j as f64) * h).collect()
}

/// Adaptive knots for δ: bin edges at quantiles so every bin holds ≥ `per_bin` points.
fn e_knots(mut temps: Vec<f64>, per_bin: usize, min_points: usize) -> Option<Vec<f64>> {
    let n = temps.len();
    if n < min_points.max(1) {
        return None;
    }
    temps.sort_by(f64::total_cmp);
    let nb = n / per_bin.max(1);
    if nb == 0 {
        // Fewer than one full bin: a constant difference.
        return Some(vec![temps[n / 2]]);
    }
    let mut k: Vec<f64> = (0..=nb).map(|b| temps[(b * (n - 1)) / nb]).collect();
    k.dedup_by(|b, a| *b <= *a + 1e-9);
    if k.len() < 2 {
        return Some(vec![temps[n / 2]]);
    }
    Some(k)
}

pub(crate) fn fit_axis(
    obs: &[Obs],
    n_pieces: usize,
    drift: bool,
    cfg: &TempModelConfig,
) -> Result<AxisFit, FitFail> {
    let mut active = vec![true; obs.len()];
    let mut iter = 0;
    loop {
        let used: Vec<usize> = (0..obs.len()).filter(|&i| active[i]).collect();
        if used.len() < cfg.min_window_points.max(3) {
            return Err(FitFail::TooFew);
        }
        let n_a_pts = used.iter().filter(|&&i| !obs[i].eclipse).count();
        let ak = if n_a_pts > 0 {
            a_knots(
                used.iter()
                    .filter(|&&i| !obs[i].eclipse)
                    .map(|&i| obs[i].temp),
                cfg.a_bin_width,
            )
        } else {
            // Only eclipse points: A carries them, δ is not identifiable.
            a_knots(used.iter().map(|&i| obs[i].temp), cfg.a_bin_width)
        };
        let ek = if n_a_pts > 0 {
            e_knots(
                used.iter()
                    .filter(|&&i| obs[i].eclipse)
                    .map(|&i| obs[i].temp)
                    .collect(),
                cfg.e_min_per_bin,
                cfg.e_min_points,
            )
        } else {
            None
        };
        let ma = ak.len();
        let me = ek.as_ref().map_or(0, |k| k.len());
        // Recovery knots: only where the window holds recovery points; the last
        // knot's value is fixed at 0 (no column).
        let rk: Option<&[f64]> = (cfg.recovery_knots_s.len() >= 2
            && n_a_pts > 0
            && used.iter().any(|&i| obs[i].rec.is_finite()))
        .then_some(&cfg.recovery_knots_s[..]);
        let mr = rk.map_or(0, |k| k.len() - 1);
        let r0 = ma + me;
        let sk: Option<&[f64]> = (cfg.onset_knots_s.len() >= 2
            && ek.is_some()
            && used
                .iter()
                .any(|&i| obs[i].eclipse && obs[i].ons.is_finite()))
        .then_some(&cfg.onset_knots_s[..]);
        let ms = sk.map_or(0, |k| k.len() - 1);
        let s0 = r0 + mr;
        // Level columns: pieces with data, the first of them fixed at 0.
        let mut has = vec![false; n_pieces];
        for &i in &used {
            has[obs[i].piece] = true;
        }
        let mut col: Vec<Option<usize>> = vec![None; n_pieces];
        let mut np = ma + me + mr + ms;
        let mut first = true;
        for p in 0..n_pieces {
            if has[p] {
                if first {
                    first = false;
                } else {
                    col[p] = Some(np);
                    np += 1;
                }
            }
        }
        let dcol = drift.then(|| {
            np += 1;
            np - 1
        });
        let mut nm = Spd::zeros(np);
        let mut rhs = vec![0.0; np];
        let mut wsum = 0.0;
        let mut row: Vec<(usize, f64)> = Vec::with_capacity(5);
        let design = |o: &Obs, row: &mut Vec<(usize, f64)>| {
            row.clear();
            let (j, w) = PwLinear::basis(&ak, o.temp);
            row.push((j, 1.0 - w));
            if ma > 1 {
                row.push((j + 1, w));
            }
            if o.eclipse {
                if let Some(k) = &ek {
                    if k.len() == 1 {
                        row.push((ma, 1.0));
                    } else {
                        let (j, w) = PwLinear::basis(k, o.temp);
                        row.push((ma + j, 1.0 - w));
                        row.push((ma + j + 1, w));
                    }
                }
            }
            if let (Some(k), false) = (rk, o.eclipse) {
                if o.rec.is_finite() && o.rec < k[mr] {
                    let (j, w) = PwLinear::basis(k, o.rec);
                    row.push((r0 + j, 1.0 - w));
                    if j + 1 < mr {
                        row.push((r0 + j + 1, w));
                    }
                }
            }
            if let (Some(k), true) = (sk, o.eclipse) {
                if o.ons.is_finite() && o.ons < k[ms] {
                    let (j, w) = PwLinear::basis(k, o.ons);
                    row.push((s0 + j, 1.0 - w));
                    if j + 1 < ms {
                        row.push((s0 + j + 1, w));
                    }
                }
            }
            if let Some(c) = col[o.piece] {
                row.push((c, 1.0));
            }
            if let Some(c) = dcol {
                row.push((c, o.days));
            }
        };
        for &i in &used {
            let o = &obs[i];
            design(o, &mut row);
            for &(r, xr) in &row {
                rhs[r] += o.w * xr * o.y;
                for &(c, xc) in &row {
                    nm.add(r, c, o.w * xr * xc);
                }
            }
            wsum += o.w;
        }
        let wbar = wsum / used.len() as f64;
        // Second-difference penalty on A (uniform knots), slope-difference
        // penalties on δ, ρ and the onset term (non-uniform knots; the last value of
        // ρ and of the onset term fixed at 0).
        nm.add_second_difference(0, ma, cfg.a_penalty * wbar);
        if let Some(k) = &ek {
            nm.add_slope_penalty(ma, k, me, cfg.e_penalty * wbar);
            for j in 0..me {
                nm.add(ma + j, ma + j, 1e-6 * wbar);
            }
        }
        for (k, off, m, pen) in [
            (rk, r0, mr, cfg.recovery_penalty),
            (sk, s0, ms, cfg.onset_penalty),
        ] {
            let Some(k) = k else { continue };
            nm.add_slope_penalty(off, k, m, pen * wbar);
            for j in 0..m {
                nm.add(off + j, off + j, 1e-6 * wbar);
            }
        }
        for j in 0..ma {
            nm.add(j, j, 1e-9 * wbar);
        }
        if let Some(c) = dcol {
            nm.add(c, c, 1e-9 * wbar);
        }
        if !nm.factor() {
            return Err(FitFail::Singular);
        }
        let x = nm.solve(&rhs);
        if x.iter().any(|v| !v.is_finite()) {
            return Err(FitFail::Singular);
        }
        // Residuals of every point (clipped ones may come back).
        let mut z = vec![0.0; obs.len()];
        let mut chi2 = 0.0;
        for (i, o) in obs.iter().enumerate() {
            design(o, &mut row);
            let pred: f64 = row.iter().map(|&(c, v)| v * x[c]).sum();
            z[i] = (o.y - pred) * o.w.sqrt();
            if active[i] {
                chi2 += z[i] * z[i];
            }
        }
        let dof = used.len() as f64 - np as f64;
        let chi_red = if dof > 0.0 { (chi2 / dof).sqrt() } else { 1.0 };
        let mut az: Vec<f64> = used.iter().map(|&i| z[i].abs()).collect();
        az.sort_by(f64::total_cmp);
        let mad = 1.4826 * az[az.len() / 2];
        let lim = cfg.clip_nsigma * mad.max(1.0);
        let new_active: Vec<bool> = z.iter().map(|v| v.abs() <= lim).collect();
        let changed = new_active != active;
        if changed && iter < cfg.clip_iterations {
            active = new_active;
            iter += 1;
            continue;
        }
        // Level covariance: N⁻¹ columns of the level parameters.
        let s2 = chi_red.max(1.0).powi(2);
        let mut cov = vec![f64::NAN; n_pieces * n_pieces];
        let cols: Vec<(usize, usize)> = (0..n_pieces)
            .filter_map(|p| col[p].map(|c| (p, c)))
            .collect();
        let fixed = (0..n_pieces).find(|&p| has[p] && col[p].is_none());
        for &(p, c) in &cols {
            let mut e = vec![0.0; np];
            e[c] = 1.0;
            let v = nm.solve(&e);
            for &(q, d) in &cols {
                cov[p * n_pieces + q] = v[d] * s2;
            }
            if let Some(f) = fixed {
                cov[p * n_pieces + f] = 0.0;
                cov[f * n_pieces + p] = 0.0;
            }
        }
        if let Some(f) = fixed {
            cov[f * n_pieces + f] = 0.0;
        }
        let levels = (0..n_pieces)
            .map(|p| {
                if !has[p] {
                    None
                } else {
                    Some(col[p].map_or(0.0, |c| x[c]))
                }
            })
            .collect();
        let n_used = used.len();
        return Ok(AxisFit {
            a: PwLinear {
                knots: ak,
                coef: x[..ma].to_vec(),
            },
            e: ek.map(|k| PwLinear {
                knots: k,
                coef: x[ma..ma + me].to_vec(),
            }),
            r: rk.map(|k| PwLinear {
                knots: k.to_vec(),
                coef: x[r0..r0 + mr].iter().copied().chain([0.0]).collect(),
            }),
            s: sk.map(|k| PwLinear {
                knots: k.to_vec(),
                coef: x[s0..s0 + ms].iter().copied().chain([0.0]).collect(),
            }),
            levels,
            drift: dcol.map_or(0.0, |c| x[c]),
            level_cov: cov,
            n_used,
            n_clipped: obs.len() - n_used,
            chi_red,
            chi2,
        });
    }
}

impl AxisFit {
    /// Level difference L_q − L_p and its standard deviation.
    pub fn level_diff(&self, p: usize, q: usize) -> Option<(f64, f64)> {
        let n = self.levels.len();
        let (lp, lq) = (self.levels[p]?, self.levels[q]?);
        let c = |i: usize, j: usize| self.level_cov[i * n + j];
        let var = c(p, p) + c(q, q) - 2.0 * c(p, q);
        Some((lq - lp, var.max(0.0).sqrt()))
    }
}
