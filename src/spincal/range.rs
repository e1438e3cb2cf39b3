//! One range's in-flight estimate over a set of intervals (an orbit): the weighted
//! mean of their harmonics, the update from the base parameters, and which of the
//! four observable values differ from the base by more than their uncertainty.

use super::{combine, gain_ratio, orthogonality_deg, update, Combined};
use crate::offsets::{HarmonicConfig, SpinHarmonics};
use crate::sensor::CalParams;
use serde::{Deserialize, Serialize};

/// Configuration of the in-flight calibration (`spincal.*` keys).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SpinCalConfig {
    /// Estimate and apply the parameters (default true; false: the prior's).
    pub enabled: bool,
    /// A value replaces the base's where it differs by more than this many of its
    /// σ (default 3: a right prior is replaced in about 3 of 1000 estimates).
    pub nsigma: f64,
    /// Fewest intervals with harmonics for an estimate (default 4).
    pub min_intervals: usize,
    /// Orbits whose harmonics make one orbit's values in the final table: the
    /// orbit and its neighbours, centred (default 3; odd).
    pub window_orbits: usize,
    /// One interval's estimate.
    pub harmonics: HarmonicConfig,
}

impl Default for SpinCalConfig {
    fn default() -> Self {
        SpinCalConfig {
            enabled: true,
            nsigma: 3.0,
            min_intervals: 4,
            window_orbits: 3,
            harmonics: HarmonicConfig::default(),
        }
    }
}

/// The four values the spin sees: G2/G1, the orthogonality (°), U3a, U3b.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observed {
    pub gain_ratio: f64,
    pub orthogonality_deg: f64,
    pub u3: [f64; 2],
}

impl Observed {
    pub fn of(p: &CalParams) -> Observed {
        Observed {
            gain_ratio: gain_ratio(p),
            orthogonality_deg: orthogonality_deg(p),
            u3: p.u3,
        }
    }

    pub fn values(&self) -> [f64; 4] {
        [
            self.gain_ratio,
            self.orthogonality_deg,
            self.u3[0],
            self.u3[1],
        ]
    }

    /// `p` with these values, keeping what the spin cannot see: √(G1·G2) and
    /// dPhi1 + dPhi2 (and G3, the tilts, the offsets).
    pub fn apply(&self, p: &CalParams) -> CalParams {
        let mut q = *p;
        let (g, r) = ((p.g[0] * p.g[1]).sqrt(), self.gain_ratio.sqrt());
        q.g = [g / r, g * r, p.g[2]];
        let (sum, diff) = (p.dphi[0] + p.dphi[1], self.orthogonality_deg - 90.0);
        q.dphi = [0.5 * (sum - diff), 0.5 * (sum + diff)];
        q.u3 = self.u3;
        q
    }
}

/// One range's estimate over a set of intervals.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RangeEstimate {
    /// The base's values (the prior row the harmonics were measured with).
    pub base: Observed,
    /// The estimate and its 1σ.
    pub estimate: Observed,
    pub sigma: [f64; 4],
    /// Per value: the estimate is used (it differs from the base by > nsigma·σ).
    pub applied: [bool; 4],
    /// The values in force: the estimate where applied, the base elsewhere.
    pub used: Observed,
    pub combined: Combined,
}

/// The estimate from `hs`, measured on data calibrated with `base`; None with
/// fewer than `cfg.min_intervals` or where the update fails.
pub fn estimate_range(
    base: &CalParams,
    hs: &[SpinHarmonics],
    cfg: &SpinCalConfig,
) -> Option<RangeEstimate> {
    if !cfg.enabled || hs.len() < cfg.min_intervals.max(1) {
        return None;
    }
    let combined = combine(hs)?;
    let up = update(base, &combined).ok()?;
    let (b, e) = (Observed::of(base), Observed::of(&up.params));
    let (bv, ev) = (b.values(), e.values());
    let mut applied = [false; 4];
    let mut used = bv;
    for k in 0..4 {
        if (ev[k] - bv[k]).abs() > cfg.nsigma * up.sigma[k] && up.sigma[k].is_finite() {
            applied[k] = true;
            used[k] = ev[k];
        }
    }
    Some(RangeEstimate {
        base: b,
        estimate: e,
        sigma: up.sigma,
        applied,
        used: Observed {
            gain_ratio: used[0],
            orthogonality_deg: used[1],
            u3: [used[2], used[3]],
        },
        combined,
    })
}
