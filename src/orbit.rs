//! Orbit bookkeeping from the spacecraft ephemeris: perigees, orbit numbers, radial
//! distance and the region-of-interest (ROI) mask.
//!
//! Times are TT2000 nanoseconds (`i64`), treated as a linear time scale (TT2000 has
//! no leap-second discontinuities). Positions are GSE, km; only `r = |x|` is used,
//! so any Earth-centred frame works.
//!
//! * [`find_perigees`]: local minima of `r(t)` refined by an iteratively re-centred
//!   least-squares parabola.
//! * [`number_orbits`]: orbits `[perigee_k, perigee_{k+1})` numbered by counting
//!   perigees from an [`OrbitAnchor`].
//! * [`orbit_info`]: orbit number, `r` (linear interpolation between state vectors)
//!   and ROI flag for arbitrary sample times.

// Negated comparisons are used on purpose: they are true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use serde::{Deserialize, Serialize};

/// Earth radius used to express distances in Earth radii, km (the IGRF reference
/// radius 6371.2 km).
pub const EARTH_RADIUS_KM: f64 = 6371.2;

const NS: f64 = 1e9;

/// Default anchor: orbit 479 begins at the perigee of 2016-07-01 ≈18:07 UTC.
///
/// 2016-07-01T18:07:00 UTC is TT2000 520 668 488.184 s (J2000 = 2000-01-01T11:58:55.816
/// UTC, plus the 4 leap seconds inserted between 2000 and 2016-07-01). Note that the
/// value 520 596 488 184 000 000 ns quoted in the design brief is 72 000 s (20 h)
/// earlier, i.e. 2016-06-30T22:07 UTC; the UTC statement is used here. Because the
/// anchor is matched to the nearest perigee within half an orbit, the two candidates
/// would number orbits differently by one; verify against the official orbit list.
pub const DEFAULT_ANCHOR: OrbitAnchor = OrbitAnchor {
    tt2000_ns: 520_668_488_184_000_000,
    number: 479,
};

/// Errors of the orbit module.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OrbitError {
    /// Array lengths differ.
    #[error("length mismatch: {what} has {got} elements, expected {expected}")]
    LengthMismatch {
        /// Which argument.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The expected length.
        expected: usize,
    },
    /// Fewer usable (finite, distinct-epoch) state vectors than needed.
    #[error("only {0} usable state vectors")]
    TooFewStates(usize),
    /// No detected perigee lies within half an orbit of the anchor.
    #[error("anchor at TT2000 {anchor_ns} ns is not within half an orbit of a detected perigee (nearest {nearest_ns:?})")]
    AnchorNotCovered {
        /// The anchor time.
        anchor_ns: i64,
        /// The nearest detected perigee, if any.
        nearest_ns: Option<i64>,
    },
    /// A configuration value is out of its domain.
    #[error("invalid configuration: {0}")]
    Config(String),
}

/// Orbit configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OrbitConfig {
    /// A perigee candidate is a state sample whose `r` is the minimum within
    /// ± this, s (default 21 600 = 6 h, a quarter of the ~24 h orbit).
    pub candidate_half_window_s: f64,
    /// Half width of the parabola fit around the minimum, s (default 300). The fit is
    /// re-centred on the vertex until it moves by less than 1 ms.
    pub refine_half_width_s: f64,
    /// Minimum number of state samples inside the fit window (default 5).
    pub min_fit_samples: usize,
    /// ROI threshold: `r ≥ this`, Earth radii (default 9).
    pub roi_min_re: f64,
    /// Do not interpolate `r` across state gaps longer than this, s (default 1800).
    pub max_interp_gap_s: f64,
}

impl Default for OrbitConfig {
    fn default() -> Self {
        OrbitConfig {
            candidate_half_window_s: 21_600.0,
            refine_half_width_s: 300.0,
            min_fit_samples: 5,
            roi_min_re: 9.0,
            max_interp_gap_s: 1800.0,
        }
    }
}

impl OrbitConfig {
    fn validate(&self) -> Result<(), OrbitError> {
        let bad = |m: &str| Err(OrbitError::Config(m.to_string()));
        if !(self.candidate_half_window_s > 0.0) {
            return bad("candidate_half_window_s must be > 0");
        }
        if !(self.refine_half_width_s > 0.0) {
            return bad("refine_half_width_s must be > 0");
        }
        if self.min_fit_samples < 3 {
            return bad("min_fit_samples must be ≥ 3");
        }
        if !self.roi_min_re.is_finite() {
            return bad("roi_min_re must be finite");
        }
        if !(self.max_interp_gap_s > 0.0) {
            return bad("max_interp_gap_s must be > 0");
        }
        Ok(())
    }
}

/// Anchor of the orbit numbering: the orbit starting at the perigee nearest to
/// `tt2000_ns` (within half an orbit) has number `number`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct OrbitAnchor {
    /// Approximate perigee time, TT2000 ns.
    pub tt2000_ns: i64,
    /// Number of the orbit starting at that perigee.
    pub number: i64,
}

impl Default for OrbitAnchor {
    fn default() -> Self {
        DEFAULT_ANCHOR
    }
}

/// A perigee.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Perigee {
    /// Refined perigee time, TT2000 ns.
    pub tt2000_ns: i64,
    /// Perigee distance, km.
    pub r_km: f64,
}

pub use crate::types::Orbit;

/// Orbit information for one sample time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleOrbitInfo {
    /// Orbit number, if the time falls inside a numbered orbit.
    pub orbit: Option<i64>,
    /// Radial distance, Earth radii, if covered by the ephemeris.
    pub r_re: Option<f64>,
    /// `r ≥ roi_min_re` (false where `r` is unknown).
    pub in_roi: bool,
}

/// `b − a` in ns as `f64`, without integer overflow.
fn span_ns(a: i64, b: i64) -> f64 {
    (b as i128 - a as i128) as f64
}

/// `|x|` in Earth radii for each position (km).
pub fn radius_re(pos_km: &[[f64; 3]]) -> Vec<f64> {
    pos_km
        .iter()
        .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() / EARTH_RADIUS_KM)
        .collect()
}

/// ROI mask `r ≥ roi_min_re` (false for NaN).
pub fn roi_mask(r_re: &[f64], roi_min_re: f64) -> Vec<bool> {
    r_re.iter().map(|&r| r >= roi_min_re).collect()
}

/// Sorted, de-duplicated, finite state samples: (epochs, r km).
fn clean_states(epochs: &[i64], pos_km: &[[f64; 3]]) -> Result<(Vec<i64>, Vec<f64>), OrbitError> {
    if pos_km.len() != epochs.len() {
        return Err(OrbitError::LengthMismatch {
            what: "pos_km",
            got: pos_km.len(),
            expected: epochs.len(),
        });
    }
    let mut idx: Vec<usize> = (0..epochs.len())
        .filter(|&i| pos_km[i].iter().all(|x| x.is_finite()))
        .collect();
    idx.sort_by_key(|&i| (epochs[i], i));
    // duplicate epochs: keep the first occurrence
    idx.dedup_by_key(|i| epochs[*i]);
    let t: Vec<i64> = idx.iter().map(|&i| epochs[i]).collect();
    let r: Vec<f64> = idx
        .iter()
        .map(|&i| {
            let p = pos_km[i];
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
        })
        .collect();
    Ok((t, r))
}

/// Least-squares parabola through `(τ_i, r_i)`; returns (vertex τ, vertex r).
fn parabola_vertex(tau: &[f64], r: &[f64], scale: f64) -> Option<(f64, f64)> {
    // normal equations in x = τ / scale
    let mut s = [0.0; 5];
    let mut b = [0.0; 3];
    let r0 = r.iter().sum::<f64>() / r.len() as f64;
    for (&t, &y) in tau.iter().zip(r) {
        let x = t / scale;
        let y = y - r0;
        let mut p = 1.0;
        for k in 0..5 {
            s[k] += p;
            if k < 3 {
                b[k] += p * y;
            }
            p *= x;
        }
    }
    let a = [[s[0], s[1], s[2]], [s[1], s[2], s[3]], [s[2], s[3], s[4]]];
    let c = crate::linalg::solve(&a, b)?;
    if !(c[2] > 0.0) {
        return None;
    }
    let xv = -c[1] / (2.0 * c[2]);
    let rv = r0 + c[0] - c[1] * c[1] / (4.0 * c[2]);
    Some((xv * scale, rv))
}

/// Find perigees: state samples whose `r` is the minimum within
/// ± `candidate_half_window_s`, with data on both sides, refined by a re-centred
/// least-squares parabola over ± `refine_half_width_s`.
///
/// Input may be unsorted, contain duplicate epochs (first kept) and non-finite
/// positions (dropped). Candidates whose window reaches the data edges or whose
/// refined vertex leaves the fit window are dropped.
pub fn find_perigees(
    epochs: &[i64],
    pos_km: &[[f64; 3]],
    cfg: &OrbitConfig,
) -> Result<Vec<Perigee>, OrbitError> {
    cfg.validate()?;
    let (t, r) = clean_states(epochs, pos_km)?;
    if t.len() < cfg.min_fit_samples {
        return Err(OrbitError::TooFewStates(t.len()));
    }
    let hw = (cfg.candidate_half_window_s * NS) as i64;
    let fw = cfg.refine_half_width_s;
    let n = t.len();
    let mut out: Vec<Perigee> = Vec::new();
    let mut lo = 0usize;
    let mut hi = 0usize;
    for i in 0..n {
        // window [t_i − hw, t_i + hw] as [lo, hi)
        while t[lo] < t[i].saturating_sub(hw) {
            lo += 1;
        }
        while hi < n && t[hi] <= t[i].saturating_add(hw) {
            hi += 1;
        }
        if i == lo || i + 1 == hi {
            continue; // minimum at an edge of the available window
        }
        if r[i] > r[i - 1] || r[i] > r[i + 1] {
            continue; // cheap pre-check: not even a local minimum
        }
        let is_min = (lo..hi).all(|k| r[k] > r[i] || (r[k] == r[i] && k >= i));
        if !is_min {
            continue;
        }
        // the window must not be truncated by the data edges
        if t[0] > t[i].saturating_sub(hw / 4) || t[n - 1] < t[i].saturating_add(hw / 4) {
            continue;
        }
        if let Some(p) = refine(&t, &r, i, fw, cfg.min_fit_samples) {
            if out.last().is_none_or(|q| {
                span_ns(q.tt2000_ns, p.tt2000_ns) > cfg.candidate_half_window_s * NS
            }) {
                out.push(p);
            }
        }
    }
    Ok(out)
}

fn refine(
    t: &[i64],
    r: &[f64],
    i: usize,
    half_width_s: f64,
    min_samples: usize,
) -> Option<Perigee> {
    let t_ref = t[i];
    let mut centre = 0.0_f64; // s relative to t_ref
    let mut rv = r[i];
    for _ in 0..8 {
        let lo_t = t_ref.saturating_add(((centre - half_width_s) * NS) as i64);
        let hi_t = t_ref.saturating_add(((centre + half_width_s) * NS) as i64);
        let a = t.partition_point(|&x| x < lo_t);
        let b = t.partition_point(|&x| x <= hi_t);
        if b - a < min_samples {
            return None;
        }
        // need samples on both sides of the centre
        let c_t = t_ref.saturating_add((centre * NS) as i64);
        if t[a] >= c_t || t[b - 1] <= c_t {
            return None;
        }
        let tau: Vec<f64> = t[a..b].iter().map(|&x| span_ns(c_t, x) / NS).collect();
        let (v, rr) = parabola_vertex(&tau, &r[a..b], half_width_s)?;
        if v.abs() > half_width_s {
            return None;
        }
        centre += v;
        rv = rr;
        if v.abs() < 1e-3 {
            break;
        }
    }
    Some(Perigee {
        tt2000_ns: t_ref.saturating_add((centre * NS).round() as i64),
        r_km: rv,
    })
}

/// Number the orbits between consecutive perigees by counting perigees from the
/// anchor. A spacing more than 1.5 times the local spacing (median of up to three
/// spacings on each side) is taken as missed perigees: the count advances by the
/// rounded ratio and no orbit is emitted for the uncovered span.
pub fn number_orbits(perigees: &[Perigee], anchor: &OrbitAnchor) -> Result<Vec<Orbit>, OrbitError> {
    let mut p: Vec<i64> = perigees.iter().map(|p| p.tt2000_ns).collect();
    p.sort_unstable();
    p.dedup();
    if p.len() < 2 {
        return Err(OrbitError::AnchorNotCovered {
            anchor_ns: anchor.tt2000_ns,
            nearest_ns: p.first().copied(),
        });
    }
    let sp: Vec<f64> = p.windows(2).map(|w| span_ns(w[0], w[1])).collect();
    let local = |k: usize| -> f64 {
        let mut v: Vec<f64> = (k.saturating_sub(3)..(k + 4).min(sp.len()))
            .filter(|&j| j != k)
            .map(|j| sp[j])
            .collect();
        if v.is_empty() {
            return sp[k];
        }
        v.sort_by(|a, b| a.total_cmp(b));
        // the shortest neighbours are the least likely to contain a missed perigee
        v[(v.len() - 1) / 2].min(sp[k])
    };
    let mut count = vec![0i64; p.len()];
    let mut steps = vec![1i64; sp.len()];
    for k in 0..sp.len() {
        let l = local(k);
        let s = if sp[k] > 1.5 * l {
            (sp[k] / l).round().max(1.0) as i64
        } else {
            1
        };
        steps[k] = s;
        count[k + 1] = count[k].saturating_add(s);
    }
    // anchor: nearest perigee, within half an orbit
    let (ka, dist) = p
        .iter()
        .enumerate()
        .map(|(k, &t)| (k, (t as i128 - anchor.tt2000_ns as i128).abs()))
        .min_by_key(|&(_, d)| d)
        .expect("non-empty");
    let half = 0.5
        * if ka < sp.len() {
            local(ka)
        } else {
            local(ka - 1)
        };
    if dist as f64 > half {
        return Err(OrbitError::AnchorNotCovered {
            anchor_ns: anchor.tt2000_ns,
            nearest_ns: Some(p[ka]),
        });
    }
    let base = anchor.number.saturating_sub(count[ka]);
    Ok((0..sp.len())
        .filter(|&k| steps[k] == 1)
        .map(|k| Orbit {
            number: base.saturating_add(count[k]),
            start_tt2000_ns: p[k],
            end_tt2000_ns: p[k + 1],
        })
        .collect())
}

/// Orbit number, radial distance (linear interpolation of `r` between state
/// vectors, not across gaps longer than `max_interp_gap_s`) and ROI flag for each
/// sample time. `orbits` must come from [`number_orbits`] (sorted, non-overlapping).
pub fn orbit_info(
    sample_tt2000_ns: &[i64],
    epochs: &[i64],
    pos_km: &[[f64; 3]],
    orbits: &[Orbit],
    cfg: &OrbitConfig,
) -> Result<Vec<SampleOrbitInfo>, OrbitError> {
    cfg.validate()?;
    let (t, r) = clean_states(epochs, pos_km)?;
    let max_gap = (cfg.max_interp_gap_s * NS) as i64;
    let mut orb: Vec<Orbit> = orbits.to_vec();
    orb.sort_by_key(|o| o.start_tt2000_ns);
    Ok(sample_tt2000_ns
        .iter()
        .map(|&ts| {
            let k = t.partition_point(|&x| x <= ts); // t[k-1] ≤ ts < t[k]
            let r_re = if k == 0 {
                None
            } else if t[k - 1] == ts {
                Some(r[k - 1] / EARTH_RADIUS_KM)
            } else if k < t.len() && span_ns(t[k - 1], t[k]) <= max_gap as f64 {
                let w = span_ns(t[k - 1], ts) / span_ns(t[k - 1], t[k]);
                Some((r[k - 1] * (1.0 - w) + r[k] * w) / EARTH_RADIUS_KM)
            } else {
                None
            };
            let j = orb.partition_point(|o| o.start_tt2000_ns <= ts);
            let orbit = (j > 0 && ts < orb[j - 1].end_tt2000_ns).then(|| orb[j - 1].number);
            SampleOrbitInfo {
                orbit,
                r_re,
                in_roi: r_re.is_some_and(|x| x >= cfg.roi_min_re),
            }
        })
        .collect())
}

/// Orbit numbers as a table header states them: `479-486` when consecutive, else
/// `479,481`.
pub fn orbit_list(o: &[i64]) -> String {
    match (o.first(), o.last()) {
        (Some(a), Some(b)) if o.len() as i64 == b - a + 1 => format!("{a}-{b}"),
        _ => o
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(","),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_anchor_is_2016_07_01_1807_utc() {
        // seconds from J2000 (2000-01-01T11:58:55.816 UTC) to 2016-07-01T18:07 UTC:
        // 6026 days + 6 h 7 min from 2000-01-01T12:00 UTC, + 64.184 s, + 4 leap seconds
        let s: i64 = 6026 * 86400 + 6 * 3600 + 7 * 60 + 64 + 4;
        assert_eq!(DEFAULT_ANCHOR.tt2000_ns, s * 1_000_000_000 + 184_000_000);
    }

    #[test]
    fn parabola_exact() {
        let tau: Vec<f64> = (-5..=5).map(|k| k as f64 * 30.0).collect();
        let r: Vec<f64> = tau
            .iter()
            .map(|&x| 7000.0 + 0.003 * (x - 12.3) * (x - 12.3))
            .collect();
        let (v, rv) = parabola_vertex(&tau, &r, 150.0).unwrap();
        assert!((v - 12.3).abs() < 1e-9 && (rv - 7000.0).abs() < 1e-6);
    }
}
