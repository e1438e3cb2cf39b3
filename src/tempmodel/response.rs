//! The eclipse response: the offsets' lagged reaction to the cooling an eclipse
//! drives (docs/temperature-model.md §2a).
//!
//! Inside eclipse j the shadowed fraction s(t) = 1 − ν(t) (0 in sunlight, 1 in the
//! umbra, in between through the penumbra) drives
//!
//!   u_p(t) = s_eff(t)·((T_S(t) − T_ref)/10 °C)^p,   p = 0 … P−1,
//!
//! s_eff = max(0, s − s*)/(1 − s*): the cooling drives the transient only while it is
//! fast, so in each penumbra the drive starts (entry) or ends (exit) where the dT_S/dt
//! stretch does (the poster's criterion): s* is the shadowed fraction at the stretch
//! edge when that lies inside the penumbra, else 0, and goes linearly from its entry
//! value to its exit value between the two stretch edges. At the exit T_S is cold and
//! its equilibrium half-lit already near it, so the cooling stops well before full
//! light (s* ≈ 0.7 measured on the hard 1x archive), at the entry near s* ≈ 0.1–0.2.
//!
//! Two more inputs carry the cooling rate itself, which is what builds the gradient
//! (`response_rate_terms`):
//!
//!   w_q(t) = s_eff(t)·ṙ(t)·((T_S(t) − T_ref)/10 °C)^q,   q = 0 … Q−1,
//!
//! ṙ = max(0, −dT_S/dt)/10⁻³ °C/s: in eclipse the rate is (T_S − T_eq)/τ_T, nearly a
//! function of T_S, but T_eq moves with orbit phase, which u_p cannot follow.
//!
//! The response is the first-order lag of each input with one time constant τ:
//!
//!   dx_p/dt = (u_p − x_p)/τ,   H(t) = Σ_p c_p x_p(t)  (+ c_s s(t), the step term).
//!
//! x_p is continuous at every edge and its slope jumps there: the model kinks exactly
//! at the ephemeris edges and steps only through the optional direct term c_s s(t).
//!
//! Fast cooling in sunlight (the Earth's IR and albedo heating fading after perigee)
//! drives the same response: outside the eclipses (by `cooling_margin_s`) the cooling
//! rate feeds hinge terms v_j(t) = max(0, −dT_S/dt − r_j)/10⁻⁴ °C/s, lagged with the
//! same τ (the offsets' thermal gradients do not care what cools the sensor). The rate
//! here is the slope of T_S's long quadratic fit (`Smoothed::dtdt_slow`): these spells
//! last hours, and the 600-s derivative's noise would put wiggles into o(t).
//! Between the eclipse's nodes (housekeeping times, penumbra profile points and every
//! minute) the inputs are linear, and the lag is integrated exactly from the last node
//! (also between nodes); after the eclipse each x_p decays as e^{−(t − t_end)/τ}.
//! Eclipses superpose.

use super::thermal::Smoothed;
use crate::shadow::Eclipse;

/// Most drive terms (eclipse polynomial terms + cooling hinges).
pub const MAX_TERMS: usize = 8;
/// Beyond this many τ after its end an eclipse's response is taken as 0
/// (e^{−25} < 1.4·10⁻¹¹ of its value at exit).
const DECAY_CUT: f64 = 25.0;

/// `v` with every non-finite value replaced by the last finite one before it (`start`
/// before the first).
fn carry_forward(v: impl IntoIterator<Item = f64>, start: f64) -> Vec<f64> {
    let mut last = start;
    v.into_iter()
        .map(|x| {
            if x.is_finite() {
                last = x;
            }
            last
        })
        .collect()
}

/// One thermal eclipse on its node grid.
#[derive(Clone, Debug)]
struct Grid {
    start: i64,
    end: i64,
    t: Vec<i64>,
    /// Shadowed fraction s at the nodes.
    s: Vec<f64>,
    /// Inputs u_p at the nodes.
    u: Vec<[f64; MAX_TERMS]>,
}

/// What drives the response.
#[derive(Clone, Debug, PartialEq)]
pub struct DriveSpec {
    /// Eclipse polynomial terms s·((T_S − T_ref)/10)^p, p < this.
    pub eclipse_terms: usize,
    /// Eclipse cooling-rate terms s·(−dT_S/dt / 10⁻³ °C/s)·((T_S − T_ref)/10)^q, q < this.
    pub rate_terms: usize,
    pub t_ref: f64,
    /// Cooling-rate hinges r_j, °C/s (positive: cooling faster than r_j drives).
    pub hinges: Vec<f64>,
    /// The cooling drive is off within this of an eclipse, s.
    pub margin_s: f64,
}

/// The drive of every thermal eclipse and sunlit cooling spell, independent of τ.
#[derive(Clone, Debug, Default)]
pub struct Drive {
    grids: Vec<Grid>,
    /// Eclipse terms first, then the hinges.
    pub terms: usize,
    pub eclipse_terms: usize,
    pub t_ref: f64,
}

impl Drive {
    /// The inputs of `eclipses` (sorted, not overlapping) from the smoothed T_S, with
    /// `terms` polynomial terms about `t_ref` °C, no stretch cuts and no cooling drive.
    pub fn new(eclipses: &[Eclipse], sm: &Smoothed, terms: usize, t_ref: f64) -> Self {
        Self::with(
            eclipses,
            &vec![None; eclipses.len()],
            sm,
            &DriveSpec {
                eclipse_terms: terms,
                rate_terms: 0,
                t_ref,
                hinges: Vec::new(),
                margin_s: 0.0,
            },
        )
    }

    /// The inputs of `eclipses`, each cut at its dT_S/dt stretch (`stretches`, the
    /// same order; None: no cut), and of the sunlit cooling spells.
    pub fn with(
        eclipses: &[Eclipse],
        stretches: &[Option<(i64, i64)>],
        sm: &Smoothed,
        spec: &DriveSpec,
    ) -> Self {
        let ep = spec.eclipse_terms.min(MAX_TERMS);
        let er = spec.rate_terms.min(MAX_TERMS - ep);
        let et = ep + er;
        let nh = spec.hinges.len().min(MAX_TERMS - et);
        let terms = et + nh;
        let t_ref = spec.t_ref;
        let mut grids = Vec::new();
        for (e, st) in eclipses.iter().zip(stretches) {
            let mut t: Vec<i64> = e.profile.iter().map(|p| p.0).collect();
            // The cut: s* at the stretch edges that lie inside the penumbrae.
            // The umbra, or the darkest instant of a penumbral eclipse.
            let (u0, u1) = e.umbra.unwrap_or_else(|| {
                let m = e
                    .profile
                    .iter()
                    .min_by(|p, q| p.1.total_cmp(&q.1))
                    .map_or(e.start, |p| p.0);
                (m, m)
            });
            let shade = |x: i64| 1.0 - e.illumination(x);
            let cut = st.map(|(a, b)| {
                let sa = if a > e.start && a < u0 { shade(a) } else { 0.0 };
                let sb = if b > u1 && b < e.end { shade(b) } else { 0.0 };
                (a, b, sa.min(0.95), sb.min(0.95))
            });
            if let Some((a, b, _, _)) = cut {
                for x in [a, b] {
                    if x > e.start && x < e.end {
                        t.push(x);
                    }
                }
            }
            let i0 = sm.t.partition_point(|&x| x <= e.start);
            let i1 = sm.t.partition_point(|&x| x < e.end);
            t.extend_from_slice(&sm.t[i0..i1]);
            t.push(e.start);
            t.push(e.end);
            // A node every minute besides (housekeeping gaps).
            let mut x = e.start;
            while x < e.end {
                t.push(x);
                x += 60 * 1_000_000_000;
            }
            t.sort_unstable();
            t.dedup();
            // T_S and the cooling rate (10⁻³ °C/s, 0 where warming) at the nodes,
            // carried across housekeeping gaps from the last known value; the
            // temperatures before the first known one take that one.
            let (temps, dtdt) = sm.eval(&t);
            let first = temps
                .iter()
                .copied()
                .find(|v| v.is_finite())
                .unwrap_or(t_ref);
            let temps = carry_forward(temps, first);
            // (f64::max would turn a NaN into 0: keep it for carry_forward.)
            let rate = |d: f64| {
                if d.is_finite() {
                    (-d / 1e-3).max(0.0)
                } else {
                    d
                }
            };
            let rates = carry_forward(dtdt.into_iter().map(rate), 0.0);
            // At the two ends the values just inside the eclipse (a sharp edge is a
            // step of the input there; the lag starts from 0 at `start`).
            let s: Vec<f64> = t
                .iter()
                .map(|&x| {
                    let x = if x == e.start {
                        x + 1
                    } else if x == e.end {
                        x - 1
                    } else {
                        x
                    };
                    1.0 - e.illumination(x)
                })
                .collect();
            let u = s
                .iter()
                .zip(&temps)
                .zip(&t)
                .zip(&rates)
                .map(|(((&s, &tt), &x), &r)| {
                    let s = match cut {
                        Some((a, b, sa, sb)) => {
                            let c = if x <= a {
                                sa
                            } else if x >= b {
                                sb
                            } else {
                                sa + (sb - sa) * (x - a) as f64 / (b - a) as f64
                            };
                            (s - c).max(0.0) / (1.0 - c)
                        }
                        None => s,
                    };
                    let z = (tt - t_ref) / 10.0;
                    let mut v = [0.0; MAX_TERMS];
                    let mut zp = 1.0;
                    for x in v.iter_mut().take(ep) {
                        *x = s * zp;
                        zp *= z;
                    }
                    let mut zq = 1.0;
                    for x in v.iter_mut().skip(ep).take(er) {
                        *x = s * r * zq;
                        zq *= z;
                    }
                    v
                })
                .collect();
            grids.push(Grid {
                start: e.start,
                end: e.end,
                t,
                s,
                u,
            });
        }
        // Sunlit cooling spells: runs of housekeeping samples away from the eclipses
        // where the cooling exceeds the lowest hinge, with one quiet sample each side.
        if nh > 0 {
            let margin = (spec.margin_s * 1e9) as i64;
            let rmin = spec.hinges[..nh]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            let near = |t: i64| {
                eclipses
                    .iter()
                    .any(|e| t >= e.start - margin && t < e.end + margin)
            };
            let rate = |k: usize| sm.dtdt_slow.get(k).copied().unwrap_or(f64::NAN);
            let hot = |k: usize| {
                let d = rate(k);
                d.is_finite() && -d > rmin && !near(sm.t[k])
            };
            let n = sm.t.len();
            let mut k = 0;
            while k < n {
                if !hot(k) {
                    k += 1;
                    continue;
                }
                let a = k.saturating_sub(1);
                let mut b = k;
                // Join runs less than 10 min apart.
                loop {
                    while b + 1 < n && hot(b + 1) {
                        b += 1;
                    }
                    let next = (b + 1..n)
                        .take_while(|&j| sm.t[j] - sm.t[b] < 600_000_000_000)
                        .find(|&j| hot(j));
                    match next {
                        Some(j) => b = j,
                        None => break,
                    }
                }
                let b = (b + 1).min(n - 1);
                let t: Vec<i64> = sm.t[a..=b].to_vec();
                let u: Vec<[f64; MAX_TERMS]> = (a..=b)
                    .map(|j| {
                        let mut v = [0.0; MAX_TERMS];
                        let d = rate(j);
                        if d.is_finite() && !near(sm.t[j]) && j != a && j != b {
                            for (h, x) in spec.hinges[..nh].iter().zip(v[et..].iter_mut()) {
                                *x = (-d - h).max(0.0) / 1e-4;
                            }
                        }
                        v
                    })
                    .collect();
                grids.push(Grid {
                    start: t[0],
                    end: *t.last().unwrap_or(&t[0]),
                    s: vec![0.0; t.len()],
                    t,
                    u,
                });
                k = b + 1;
            }
        }
        grids.sort_by_key(|g| g.start);
        Drive {
            grids,
            terms,
            eclipse_terms: et,
            t_ref,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.grids.is_empty()
    }

    /// The lag of every input with time constant `tau_s`.
    #[allow(clippy::needless_range_loop)] // p indexes three arrays at two nodes
    pub fn lag(&self, tau_s: f64) -> Lagged {
        let mut x = Vec::with_capacity(self.grids.len());
        for g in &self.grids {
            let mut v = vec![[0.0; MAX_TERMS]; g.t.len()];
            for k in 1..g.t.len() {
                let d = (g.t[k] - g.t[k - 1]) as f64 * 1e-9;
                let a = (-d / tau_s).exp();
                for p in 0..self.terms {
                    let (u0, u1) = (g.u[k - 1][p], g.u[k][p]);
                    let sl = (u1 - u0) / d;
                    v[k][p] = a * v[k - 1][p] + (1.0 - a) * (u0 - sl * tau_s) + sl * d;
                }
            }
            x.push(v);
        }
        Lagged { tau_s, x }
    }

    /// (Σ_j x_p(t), s(t)) for the lagged inputs `lg`.
    pub fn at(&self, lg: &Lagged, t: i64) -> ([f64; MAX_TERMS], f64) {
        let mut out = [0.0; MAX_TERMS];
        let mut s_now = 0.0;
        let k = self.grids.partition_point(|g| g.start <= t);
        let cut = (DECAY_CUT * lg.tau_s * 1e9) as i64;
        for j in (0..k).rev() {
            let g = &self.grids[j];
            let xv = &lg.x[j];
            if t < g.end {
                let i = g.t.partition_point(|&x| x <= t);
                let (v, s) = if i >= g.t.len() {
                    (xv[g.t.len() - 1], g.s[g.t.len() - 1])
                } else if i == 0 {
                    ([0.0; MAX_TERMS], 0.0)
                } else {
                    // The exact lag from node i − 1 with the input linear up to t.
                    let (t0, t1) = (g.t[i - 1], g.t[i]);
                    let span = (t1 - t0) as f64 * 1e-9;
                    let d = (t - t0) as f64 * 1e-9;
                    let a = (-d / lg.tau_s).exp();
                    let mut v = [0.0; MAX_TERMS];
                    for p in 0..self.terms {
                        let (u0, u1) = (g.u[i - 1][p], g.u[i][p]);
                        let sl = (u1 - u0) / span;
                        v[p] = a * xv[i - 1][p] + (1.0 - a) * (u0 - sl * lg.tau_s) + sl * d;
                    }
                    (v, g.s[i - 1] + (g.s[i] - g.s[i - 1]) * d / span)
                };
                for p in 0..self.terms {
                    out[p] += v[p];
                }
                s_now += s;
            } else {
                if t - g.end > cut {
                    // Earlier eclipses ended earlier still.
                    break;
                }
                let a = (-((t - g.end) as f64 * 1e-9) / lg.tau_s).exp();
                let xe = xv[g.t.len() - 1];
                for p in 0..self.terms {
                    out[p] += a * xe[p];
                }
            }
        }
        (out, s_now)
    }

    /// Times where the response kinks (the grids' ends and starts) within [a, b].
    pub fn edges(&self) -> Vec<i64> {
        self.grids.iter().flat_map(|g| [g.start, g.end]).collect()
    }

    /// The times at which o(t) must be evaluated exactly so that it is linear between
    /// them but for the lag's curvature (`tempmodel::grid`): every node of every grid
    /// (the inputs are linear between them) and both sides of its start and end (s
    /// steps there at a sharp edge).
    pub fn node_times(&self) -> Vec<i64> {
        let mut v = Vec::new();
        for g in &self.grids {
            v.extend_from_slice(&g.t);
            v.extend([g.start - 1, g.start, g.end - 1, g.end]);
        }
        v
    }

    /// Where the lag is curved: each grid from its start to `decay_taus`·τ after its
    /// end. Its curvature is |u − x|/τ², so a chord of h misses it by at most
    /// |u − x|·h²/(8τ²): 1.4·10⁻⁵ of it at h = 10 s, τ = 600 s.
    pub fn curved_spans(&self, tau_s: f64, decay_taus: f64) -> Vec<(i64, i64)> {
        let reach = if tau_s.is_finite() && tau_s > 0.0 {
            (decay_taus.min(DECAY_CUT) * tau_s * 1e9) as i64
        } else {
            0
        };
        self.grids
            .iter()
            .map(|g| (g.start, g.end.saturating_add(reach)))
            .collect()
    }
}

/// The lagged inputs for one τ, at the nodes of every eclipse.
#[derive(Clone, Debug)]
pub struct Lagged {
    pub tau_s: f64,
    x: Vec<Vec<[f64; MAX_TERMS]>>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_of_a_sharp_eclipse_is_exact() {
        let ns = 1_000_000_000i64;
        let e = Eclipse {
            start: 1000 * ns,
            end: 5000 * ns,
            umbra: Some((1000 * ns, 5000 * ns)),
            min_illumination: 0.0,
            profile: vec![
                (1000 * ns, 1.0),
                (1000 * ns, 0.0),
                (5000 * ns, 0.0),
                (5000 * ns, 1.0),
            ],
            truncated: false,
        };
        let sm = Smoothed::default();
        let d = Drive::new(std::slice::from_ref(&e), &sm, 1, 0.0);
        let lg = d.lag(1000.0);
        for s in [500.0f64, 1000.0, 2000.0, 4999.0, 5000.0, 6000.0, 9000.0] {
            let t = (s * 1e9) as i64;
            let want = if s < 1000.0 {
                0.0
            } else if s <= 5000.0 {
                1.0 - (-(s - 1000.0) / 1000.0).exp()
            } else {
                (1.0 - (-4.0f64).exp()) * (-(s - 5000.0) / 1000.0).exp()
            };
            let (x, _) = d.at(&lg, t);
            assert!((x[0] - want).abs() < 1e-9, "{s}: {} vs {want}", x[0]);
        }
    }
}
