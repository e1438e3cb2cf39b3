//! The 1-σ uncertainty of o(t) (docs/temperature-model.md §12).
//!
//! At every node of o(t) the model's σ per axis is the root sum of squares of:
//!
//! - **the fit's covariance**: gᵀ·Σ·g of each blended window, g the design row at t
//!   (o^A's basis at T_S(t), the lagged drive terms, the step, the segment's level,
//!   the drift) and Σ = N⁻¹·max(1, χ²/dof) of the penalised normal equations, so a
//!   part the data do not constrain keeps the spread its penalty allows; the two
//!   windows' σ blended like their values (their data overlap, so they are taken as
//!   fully correlated);
//! - **T_S beyond the window's knots**: o^A is held constant there, so the end
//!   slope times the distance in °C;
//! - **the windows' disagreement**: the blended windows are fitted on different
//!   orbits; where they differ, either may be wrong: |F_c − F_{c+1}|·`window_spread`;
//! - **the local misfit**: the residuals of the good intervals against o(t), the
//!   excess of their mean square over their own σ², in a triangular kernel of
//!   half-width `misfit_half_s`: where the model leaves its own data, σ says so;
//! - **an eclipse's own amplitude** (in the covariance term): its column where the
//!   window fitted it, its prior (`eclipse_spread_nt`·x_0(t)) where the window saw
//!   none of that eclipse;
//! - **a jump's time**: inside the span where the data cannot tell when a jump
//!   happened ([`super::Jump::t_lo`] … `t_hi`), the table may be off by the jump.
//!
//! Pure science: the model and its observations in, σ at the nodes out.

use super::fit::{ParamCov, NSUB};
use super::{TempModel, WindowFit, DAY_NS};
use crate::time::Tt2000;
use serde::{Deserialize, Serialize};

/// How the terms of σ are weighed (the defaults are measured against the simulator's
/// truth, docs/temperature-model.md §12).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SigmaConfig {
    /// Scale of the fit's covariance term (default 1).
    pub stat_scale: f64,
    /// Scale of the coupling term, σ_κ·|B̄_z| (default 1).
    pub coupling_scale: f64,
    /// Weight of the blended windows' disagreement (default 0.5).
    pub window_spread: f64,
    /// Half-width of the kernel of the local misfit, s (default 3600).
    pub misfit_half_s: f64,
    /// The misfit's bias term subtracts this many squared standard errors of the
    /// kernel's mean residual (default 1: r̄² − se² is unbiased for the squared bias;
    /// 4, a bias counted from 2 standard errors on, left the week's eclipses
    /// under-covered, docs/temperature-model.md §12.6).
    pub misfit_bias_se2: f64,
    /// A jump counts whole inside its time span (default true) ...
    pub jump_span: bool,
    /// ... where that span is at least this long, s (default 600: a jump placed to a
    /// spin is off by a spin or two, a handful of samples).
    pub jump_span_min_s: f64,
    /// A jump found at an orbit boundary lies within this of the perigee, s (default
    /// 3600: MMS offsets jump near perigee, inside the high range, where the final
    /// table's low-range rows do not reach).
    pub perigee_jump_s: f64,
    /// An orbit with fewer than `unverified_min_intervals` usable intervals (default
    /// 3) cannot show a jump at its perigees: its level is unverified and σ there is
    /// at least `unverified_nt` (default 0.1 nT, the mission's perigee jumps being
    /// 0.1–0.2 nT).
    pub unverified_min_intervals: usize,
    pub unverified_nt: f64,
}

impl Default for SigmaConfig {
    fn default() -> Self {
        SigmaConfig {
            stat_scale: 1.0,
            coupling_scale: 1.0,
            window_spread: 0.5,
            misfit_half_s: 3600.0,
            misfit_bias_se2: 1.0,
            jump_span: true,
            jump_span_min_s: 600.0,
            perigee_jump_s: 3600.0,
            unverified_min_intervals: 3,
            unverified_nt: 0.1,
        }
    }
}

impl SigmaConfig {
    pub fn validate(&self) -> Result<(), String> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if ![
            self.stat_scale,
            self.coupling_scale,
            self.window_spread,
            self.misfit_half_s,
            self.misfit_bias_se2,
            self.jump_span_min_s,
            self.perigee_jump_s,
            self.unverified_nt,
        ]
        .into_iter()
        .all(ok)
        {
            return Err("sigma: stat_scale, coupling_scale, window_spread, misfit_half_s, misfit_bias_se2, jump_span_min_s, perigee_jump_s, unverified_nt must be finite and ≥ 0".into());
        }
        Ok(())
    }
}

/// A final window's parameter covariance per axis, with the column of each global
/// segment's level (the nearest level the window fitted, as its values take it).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct WindowCov {
    pub p: ParamCov,
    pub seg_col: Vec<Option<usize>>,
}

impl WindowFit {
    /// This window's variance of o_axis at t (see [`WindowFit::value`] for the
    /// arguments), nT²; NaN where the window has no covariance.
    pub fn variance(&self, axis: usize, t: i64, temp: f64, seg: usize, x: &[f64], s: f64) -> f64 {
        let Some(c) = &self.cov[axis] else {
            return f64::NAN;
        };
        let p = &c.p;
        let mut g: Vec<(usize, f64)> = Vec::with_capacity(12);
        let knots = &self.a[axis].knots;
        if p.ma == 1 {
            g.push((0, 1.0));
        } else if p.ma > 1 {
            let (j, w) = super::PwLinear::basis(knots, temp);
            g.push((j, 1.0 - w));
            g.push((j + 1, w));
        }
        for (k, col) in p.resp.iter().enumerate() {
            if let (Some(col), Some(&v)) = (col, x.get(k)) {
                g.push((*col, v));
            }
        }
        if let Some(col) = p.step {
            g.push((col, s));
        }
        let seg = seg.min(c.seg_col.len().saturating_sub(1));
        if let Some(Some(col)) = c.seg_col.get(seg) {
            g.push((*col, 1.0));
        }
        if let Some(col) = p.drift {
            g.push((col, (t - self.t_centre) as f64 / DAY_NS));
        }
        // An eclipse's own amplitude: its column, or its prior where the window saw
        // none of it.
        let mut prior = 0.0;
        if let (Some(e), Some(&x0)) = (
            super::EclipseEffect::at(&self.eclipse_u[axis], t),
            x.first(),
        ) {
            match e.col {
                Some(col) => g.push((col, x0)),
                None => prior = (p.eclipse_prior_nt * x0).powi(2),
            }
        }
        p.quad(&g) + prior
    }

    /// How far o^A is held constant beyond its knots at `temp`: |end slope|·ΔT, nT.
    pub fn beyond_knots(&self, axis: usize, temp: f64) -> f64 {
        let a = &self.a[axis];
        let (k, c) = (&a.knots, &a.coef);
        let n = k.len();
        if n < 2 || !temp.is_finite() {
            return 0.0;
        }
        if temp < k[0] {
            (c[1] - c[0]).abs() / (k[1] - k[0]) * (k[0] - temp)
        } else if temp > k[n - 1] {
            (c[n - 1] - c[n - 2]).abs() / (k[n - 1] - k[n - 2]) * (temp - k[n - 1])
        } else {
            0.0
        }
    }
}

/// One usable dynamic offset of an axis, as the model compares it: its interval,
/// its value less the coupling, its σ.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ObsPoint {
    pub t: i64,
    pub a: i64,
    pub b: i64,
    pub y: f64,
    pub sigma: f64,
    /// Mean spin-axis field over the interval, nT (0 where unknown).
    pub bz: f64,
}

/// The residual of an interval against o(t): its mean over the interval's
/// sub-points, as the fit compares them.
fn residual(m: &TempModel, axis: usize, o: &ObsPoint) -> f64 {
    let n = if o.b > o.a { NSUB } else { 1 };
    let mut acc = 0.0;
    for i in 0..n {
        let t = super::sub_time(o.a, o.b, o.t, i, n);
        acc += m.eval_at(Tt2000(t))[axis];
    }
    o.y - acc / n as f64
}

/// The terms of σ at one time and axis (module text), nT.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SigmaTerms {
    /// The fit's covariance (scaled by `stat_scale`), with o^A held beyond its knots.
    pub stat: f64,
    /// The blended windows' disagreement (weighted by `window_spread`).
    pub spread: f64,
    /// The local misfit of the good intervals.
    pub misfit: f64,
    /// A jump whose time the data leave open.
    pub jump: f64,
    /// The coupling's σ times the local mean B_z (o(t) is the offset less κ·B_z).
    pub coupling: f64,
    /// An orbit whose level no jump test could check (too few usable intervals).
    pub unverified: f64,
}

impl SigmaTerms {
    pub fn total(&self) -> f64 {
        (self.stat * self.stat
            + self.spread * self.spread
            + self.misfit * self.misfit
            + self.jump * self.jump
            + self.coupling * self.coupling
            + self.unverified * self.unverified)
            .sqrt()
    }
}

/// The orbits (as [start, end)) with fewer than `min_n` usable intervals on an axis,
/// `obs` being each axis's sorted interval times. Only where the model has a
/// neighbouring orbit: a lone orbit has no perigee jump to miss.
pub(crate) fn unverified_orbits(
    orbits: &[(i64, i64)],
    obs: [&[i64]; 2],
    min_n: usize,
) -> Vec<(i64, i64)> {
    if orbits.len() < 2 {
        return Vec::new();
    }
    orbits
        .iter()
        .copied()
        .filter(|&(a, b)| {
            obs.iter()
                .any(|t| t.partition_point(|&x| x < b) - t.partition_point(|&x| x < a) < min_n)
        })
        .collect()
}

/// One usable interval as the local misfit takes it: its time, residual and σ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MisfitPoint {
    pub t: i64,
    pub r: f64,
    pub sigma: f64,
    /// The interval's mean spin-axis field, nT (0: unknown).
    pub bz: f64,
}

/// Per axis, each usable interval's residual against o(t) (|r| capped at 5σ).
pub(crate) fn misfit_points(m: &TempModel, obs: &[Vec<ObsPoint>; 2]) -> [Vec<MisfitPoint>; 2] {
    [0, 1].map(|axis| {
        obs[axis]
            .iter()
            .map(|o| {
                let r = residual(m, axis, o);
                MisfitPoint {
                    t: o.t,
                    r: r.clamp(-5.0 * o.sigma, 5.0 * o.sigma),
                    sigma: o.sigma,
                    bz: o.bz,
                }
            })
            .filter(|x| x.r.is_finite() && x.sigma > 0.0)
            .collect()
    })
}

/// The local misfit from the intervals around a time, each with its kernel weight
/// k: a bias (the weighted mean residual squared, less `bias_se2` times its squared
/// standard error) or an excess scatter (the weighted mean of z² − 1, less twice its
/// own noise, √2 per interval), whichever is larger and positive, nT². Both vary
/// continuously with the kernel, so σ has no steps where an interval enters it.
fn local_misfit(pts: &[(f64, MisfitPoint)], bias_se2: f64) -> f64 {
    let (mut sw, mut swr, mut sk, mut sk2, mut ske, mut s2) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (k, p) in pts {
        let w = k / (p.sigma * p.sigma);
        sw += w;
        swr += w * p.r;
        sk += k;
        sk2 += k * k;
        ske += k * (p.r * p.r / (p.sigma * p.sigma) - 1.0);
        s2 += k * p.sigma * p.sigma;
    }
    if sw <= 0.0 || sk <= 0.0 {
        return 0.0;
    }
    // Kish's effective number of intervals.
    let n_eff = sk * sk / sk2;
    let mean = swr / sw;
    let se2 = (sk / sw) / n_eff;
    let bias = mean * mean - bias_se2 * se2;
    let scatter = (ske / sk - 2.0 * (2.0 / n_eff).sqrt()) * s2 / sk;
    bias.max(scatter).max(0.0)
}

impl TempModel {
    /// The largest covariance term of σ at the grid's nodes, either axis, nT.
    pub fn max_stat_sigma(&self) -> f64 {
        self.sigma_terms(&self.grid.t)
            .iter()
            .flatten()
            .flat_map(|v| [v[0].stat, v[1].stat])
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max)
    }

    /// σ of o1, o2 at the grid's nodes (module text).
    pub(crate) fn node_sigma(&self) -> [Vec<f64>; 2] {
        let terms = self.sigma_terms(&self.grid.t);
        [0, 1].map(|a| {
            terms
                .iter()
                .map(|x| x.map_or(f64::NAN, |v| v[a].total()))
                .collect()
        })
    }

    /// The terms of σ at sorted times (None where T_S is not covered).
    pub fn sigma_terms(&self, t: &[i64]) -> Vec<Option<[SigmaTerms; 2]>> {
        let cfg = &self.config.sigma;
        let half = (cfg.misfit_half_s * 1e9) as i64;
        let min_span = (cfg.jump_span_min_s * 1e9) as i64;
        let jt: Vec<i64> = self.jumps.iter().map(|j| j.t).collect();
        let centres: Vec<i64> = self.windows.iter().map(|w| w.t_centre).collect();
        let mut temp_c = super::thermal::Cursor::default();
        let (mut seg_k, mut win_k) = (0usize, 0usize);
        let mut lo = [0usize; 2];
        let mut near: Vec<(f64, MisfitPoint)> = Vec::new();
        let mut out = Vec::with_capacity(t.len());
        for &x in t {
            let temp = self.smoothed.eval_with(&mut temp_c, x);
            let seg = super::count_le(&jt, x, &mut seg_k);
            let nc = super::count_le(&centres, x, &mut win_k);
            if temp.is_nan() || self.windows.is_empty() {
                out.push(None);
                continue;
            }
            let mut v = [SigmaTerms::default(); 2];
            for (axis, term) in v.iter_mut().enumerate() {
                let (dx, s) = self.drive_at(axis, Tt2000(x));
                let var = |w: &WindowFit| {
                    let v = w.variance(axis, x, temp, seg, &dx, s);
                    let b = w.beyond_knots(axis, temp);
                    (v.max(0.0) * cfg.stat_scale * cfg.stat_scale + b * b).sqrt()
                };
                term.stat = self.blend(nc, x, var);
                term.spread = cfg.window_spread
                    * self.window_spread(nc, |w| w.value(axis, x, temp, seg, &dx, s));
                // The misfit around x: a triangular kernel over the intervals.
                let ex = &self.misfit[axis];
                while lo[axis] < ex.len() && ex[lo[axis]].t < x - half {
                    lo[axis] += 1;
                }
                near.clear();
                near.extend(
                    ex[lo[axis]..]
                        .iter()
                        .take_while(|e| e.t <= x + half)
                        .map(|p| (1.0 - (p.t - x).abs() as f64 / half.max(1) as f64, *p)),
                );
                term.misfit = local_misfit(&near, cfg.misfit_bias_se2).sqrt();
                let (sk, skb) = near
                    .iter()
                    .fold((0.0, 0.0), |(a, b), (k, p)| (a + k, b + k * p.bz));
                // B_z around x: the kernel's mean, or the nearest interval's.
                let bz = if sk > 0.0 {
                    skb / sk
                } else {
                    let j = ex.partition_point(|p| p.t < x);
                    let nearest = [j.checked_sub(1), (j < ex.len()).then_some(j)]
                        .into_iter()
                        .flatten()
                        .min_by_key(|&i| (ex[i].t - x).abs());
                    nearest.map_or(0.0, |i| ex[i].bz)
                };
                term.coupling = cfg.coupling_scale * self.coupling_sigma[axis] * bz.abs();
                if cfg.jump_span {
                    term.jump = self
                        .jumps
                        .iter()
                        .filter(|j| j.t_hi - j.t_lo >= min_span && x >= j.t_lo && x < j.t_hi)
                        .map(|j| j.d[axis].abs())
                        .filter(|d| d.is_finite())
                        .fold(0.0, f64::max);
                }
            }
            if self.unverified.iter().any(|&(a, b)| x >= a && x < b) {
                for term in &mut v {
                    term.unverified = cfg.unverified_nt;
                }
            }
            out.push(Some(v));
        }
        out
    }

    /// |F_c − F_{c+1}| of the two windows blended at a time (0 outside the centres).
    fn window_spread(&self, nc: usize, f: impl Fn(&WindowFit) -> f64) -> f64 {
        let m = self.windows.len();
        if nc == 0 || nc >= m {
            return 0.0;
        }
        (f(&self.windows[nc - 1]) - f(&self.windows[nc])).abs()
    }

    /// σ of o1, o2 at the given times, nT: the node values, linear between nodes
    /// (NaN where o(t) is). O(len) for sorted times.
    pub fn eval_sigma(&self, t: &[i64]) -> [Vec<f64>; 2] {
        self.grid.eval_sigma(t)
    }
}
