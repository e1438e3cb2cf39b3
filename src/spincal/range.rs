//! One range's in-flight estimate over a set of intervals (an orbit): the weighted
//! mean of their harmonics, the update from the base parameters, and which of the
//! four observable values differ from the base by more than their uncertainty.

use super::{
    combine, combine_in_t, combine_with_slope, gain_ratio, orthogonality_deg, update, Combined,
};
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
    /// The final table's values follow the sensor temperature: a line in T_S per
    /// orbit window (default true; false: one value per orbit).
    pub thermal: bool,
    /// Orbits whose harmonics make one orbit's slopes along T_S (default 7, the
    /// temperature model's window; odd): a sensor's temperature coefficient holds
    /// longer than its values, and the slope needs the spread in T_S.
    pub slope_window_orbits: usize,
    /// A slope along T_S is used where it differs from 0 by more than this many of
    /// its σ (default 3, as `nsigma`: an exact prior keeps its values).
    pub slope_nsigma: f64,
    /// Least rms spread of the intervals' T_S for a slope, °C (default 1).
    pub min_spread_degc: f64,
    /// A final-table row holds a value while the field error its step leaves at the
    /// interval's spin-plane field stays within this, nT (default 0.001: 1 pT), and
    /// always while the value moves by less than its own σ.
    pub row_tolerance_nt: f64,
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
            thermal: true,
            slope_window_orbits: 7,
            slope_nsigma: 3.0,
            min_spread_degc: 1.0,
            row_tolerance_nt: 0.001,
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
    /// The values in force at `t_ref`: the estimate where applied, the base
    /// elsewhere.
    pub used: Observed,
    pub combined: Combined,
    /// °C: the temperature the estimate refers to (NaN: a constant estimate).
    pub t_ref: f64,
    /// Per value: d(value)/dT_S per °C and its 1σ (0 and NaN: none).
    pub slope: [f64; 4],
    pub slope_sigma: [f64; 4],
    /// Per value: the slope is used (it differs from 0 by > nsigma·σ).
    pub thermal: [bool; 4],
}

impl RangeEstimate {
    /// The values in force at `t` °C: `used` plus the slopes that are used (at
    /// `t_ref` where `t` is not finite).
    pub fn used_at(&self, t: f64) -> [f64; 4] {
        let d = if t.is_finite() && self.t_ref.is_finite() {
            t - self.t_ref
        } else {
            0.0
        };
        let (mut v, s) = (self.used.values(), self.used_slope());
        for (x, s) in v.iter_mut().zip(s) {
            *x += s * d;
        }
        v
    }

    /// The used slopes per °C (0 where none).
    pub fn used_slope(&self) -> [f64; 4] {
        [0, 1, 2, 3].map(|k| if self.thermal[k] { self.slope[k] } else { 0.0 })
    }
}

/// Values from an update; σ as the update gives them.
fn observed_of(v: [f64; 4]) -> Observed {
    Observed {
        gain_ratio: v[0],
        orthogonality_deg: v[1],
        u3: [v[2], v[3]],
    }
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
    finish(base, combined, cfg)
}

/// The estimate and which values replace the base's, from combined harmonics.
fn finish(base: &CalParams, combined: Combined, cfg: &SpinCalConfig) -> Option<RangeEstimate> {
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
        used: observed_of(used),
        combined,
        t_ref: f64::NAN,
        slope: [0.0; 4],
        slope_sigma: [f64::NAN; 4],
        thermal: [false; 4],
    })
}

/// Interval harmonics and each one's sensor temperature (°C).
#[derive(Clone, Copy, Debug)]
pub struct InT<'a> {
    pub harmonics: &'a [SpinHarmonics],
    pub temps: &'a [f64],
}

/// As [`estimate_range`] on `short`, the values as a line in T_S where
/// `cfg.thermal` is set: the slope from `long` (a window holding `short`) where its
/// temperatures spread enough ([`combine_in_t`]), the value at `short`'s mean
/// temperature from `short` ([`combine_with_slope`]). A slope is used where it
/// differs from 0 by more than `cfg.slope_nsigma` σ, and its value then replaces the
/// base's too.
pub fn estimate_range_in_t(
    base: &CalParams,
    short: InT,
    long: InT,
    cfg: &SpinCalConfig,
) -> Option<RangeEstimate> {
    let hs = short.harmonics;
    if !cfg.enabled || hs.len() < cfg.min_intervals.max(1) {
        return None;
    }
    let line = if cfg.thermal {
        combine_in_t(long.harmonics, long.temps, cfg.min_spread_degc)
            .and_then(|l| combine_with_slope(hs, short.temps, &l))
    } else {
        None
    };
    let Some(line) = line else {
        return estimate_range(base, hs, cfg);
    };
    let mut e = finish(base, line.at_ref, cfg)?;
    // d(value)/dT from the update at t_ref ± 5 °C; its σ from the slopes' σ
    // propagated as the values' are (the update is linear at this size).
    let dt = 5.0;
    let hi = Observed::of(&update(base, &line.at(line.t_ref + dt)).ok()?.params).values();
    let lo = Observed::of(&update(base, &line.at(line.t_ref - dt)).ok()?.params).values();
    let mut per_deg = line.at_ref;
    per_deg.s_sigma = [line.slope_sigma[0], line.slope_sigma[1]];
    per_deg.ez_sigma = [line.slope_sigma[2], line.slope_sigma[3]];
    let ss = update(base, &per_deg).ok()?.sigma;
    let (ev, bv) = (e.estimate.values(), e.base.values());
    let mut used = e.used.values();
    for k in 0..4 {
        e.slope[k] = (hi[k] - lo[k]) / (2.0 * dt);
        e.slope_sigma[k] = ss[k];
        e.thermal[k] = ss[k].is_finite() && e.slope[k].abs() > cfg.slope_nsigma * ss[k];
        if e.thermal[k] && !e.applied[k] {
            e.applied[k] = true;
            used[k] = ev[k];
        }
        debug_assert!(e.applied[k] || used[k] == bv[k]);
    }
    e.used = observed_of(used);
    e.t_ref = line.t_ref;
    Some(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spincal::{error_matrix, moved, observables};

    fn base() -> CalParams {
        CalParams {
            g: [1.0078, 1.0087, 0.9908],
            dtheta: [0.168, -0.006],
            dphi: [-0.042, -0.324],
            u3: [0.0029, 0.0074],
            o: [0.0; 3],
        }
    }

    /// Harmonics of a sensor whose values move along T (θ per °C about 20 °C),
    /// measured with `base`, with a ±σ pattern that sums to zero.
    fn drifting(
        th0: [f64; 4],
        th1: [f64; 4],
        sigma: f64,
    ) -> (Vec<SpinHarmonics>, Vec<f64>, Vec<CalParams>) {
        let b = base();
        let (mut hs, mut ts, mut truth) = (vec![], vec![], vec![]);
        for k in 0..60 {
            let t = 5.0 + 0.5 * k as f64;
            let th = [0, 1, 2, 3].map(|i| th0[i] + th1[i] * (t - 20.0));
            let tr = moved(&b, th);
            let o = observables(&error_matrix(&b, &tr).unwrap());
            let n = if k % 2 == 0 { sigma } else { -sigma };
            hs.push(SpinHarmonics {
                s: [o[0] + n, o[1] - n],
                s_sigma: [sigma; 2],
                ez: [o[2] - n, o[3] + n],
                ez_sigma: [sigma; 2],
                bperp_nt: 40.0,
                n_spins: 40,
            });
            ts.push(t);
            truth.push(tr);
        }
        (hs, ts, truth)
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // k indexes the four values of several arrays
    fn a_line_in_temperature_recovers_value_and_slope() {
        let th0 = [2e-4, 1e-3, 5e-5, -4e-5];
        let th1 = [6e-6, 4e-5, -5e-6, 4.5e-6];
        let (hs, ts, truth) = drifting(th0, th1, 0.0);
        let mut noisy = hs.clone();
        for h in &mut noisy {
            h.s_sigma = [1e-6; 2];
            h.ez_sigma = [1e-6; 2];
        }
        let cfg = SpinCalConfig::default();
        let both = InT {
            harmonics: &noisy,
            temps: &ts,
        };
        let e = estimate_range_in_t(&base(), both, both, &cfg).unwrap();
        assert!((e.t_ref - 19.75).abs() < 1e-12, "{}", e.t_ref);
        // The truth's values along T: a line to first order in θ.
        let tv: Vec<[f64; 4]> = truth.iter().map(|p| Observed::of(p).values()).collect();
        let n = tv.len();
        for k in 0..4 {
            let want = (tv[n - 1][k] - tv[0][k]) / (ts[n - 1] - ts[0]);
            let rel = (e.slope[k] - want).abs() / want.abs();
            assert!(rel < 2e-3, "value {k}: slope {} against {want}", e.slope[k]);
            assert!(e.thermal[k] && e.applied[k], "{k}: {:?}", e.slope_sigma);
            for (j, t) in ts.iter().enumerate() {
                let d = (e.used_at(*t)[k] - tv[j][k]).abs();
                let scale = if k == 1 { 1e-5 } else { 1e-7 };
                assert!(d < scale, "value {k} at {t} °C: {d:e}");
            }
        }
        // The value from a short window in T (15–25 °C), the slope from the long one:
        // the line holds over the long window's whole range.
        let mid: Vec<usize> = (0..ts.len())
            .filter(|&j| (15.0..=25.0).contains(&ts[j]))
            .collect();
        let (hs_mid, ts_mid): (Vec<_>, Vec<f64>) = mid.iter().map(|&j| (noisy[j], ts[j])).unzip();
        let short = InT {
            harmonics: &hs_mid,
            temps: &ts_mid,
        };
        let e = estimate_range_in_t(&base(), short, both, &cfg).unwrap();
        assert!((e.t_ref - 20.0).abs() < 1e-12, "{}", e.t_ref);
        for k in 0..4 {
            let worst = (0..n)
                .map(|j| (e.used_at(ts[j])[k] - tv[j][k]).abs())
                .fold(0.0, f64::max);
            let scale = if k == 1 { 1e-5 } else { 1e-7 };
            assert!(worst < scale, "value {k}: {worst:e}");
        }
        // A constant sensor with noise: no slope is used, and with T held fixed
        // the line gives way to the weighted mean.
        let (flat, ts2, _) = drifting(th0, [0.0; 4], 2e-6);
        let flat_in_t = InT {
            harmonics: &flat,
            temps: &ts2,
        };
        let e = estimate_range_in_t(&base(), flat_in_t, flat_in_t, &cfg).unwrap();
        assert_eq!(e.thermal, [false; 4], "{:?} {:?}", e.slope, e.slope_sigma);
        assert_eq!(e.used_slope(), [0.0; 4]);
        let fixed = vec![20.0; ts2.len()];
        let fixed_in_t = InT {
            harmonics: &flat,
            temps: &fixed,
        };
        let e = estimate_range_in_t(&base(), fixed_in_t, fixed_in_t, &cfg).unwrap();
        assert!(e.t_ref.is_nan());
        // (Debug text: NaN fields compare unequal.)
        let c = estimate_range(&base(), &flat, &cfg).unwrap();
        assert_eq!(format!("{e:?}"), format!("{c:?}"));
    }
}
