//! Many intervals' harmonics into one estimate: the weighted mean, its σ inflated
//! by the scatter where the intervals disagree beyond their own σ.

use crate::offsets::SpinHarmonics;

/// The weighted mean of interval harmonics.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Combined {
    pub s: [f64; 2],
    pub s_sigma: [f64; 2],
    pub ez: [f64; 2],
    pub ez_sigma: [f64; 2],
    /// Intervals combined.
    pub n: usize,
    /// χ²/dof of the spin-plane pair and of the spin-axis pair (1 for one interval).
    pub chi2_dof: [f64; 2],
}

/// Weighted mean of `hs` (None for none). σ is multiplied by √(χ²/dof) where that
/// exceeds 1: the intervals' errors are not all in their spectra (waves that are
/// not stationary, field gradients).
pub fn combine(hs: &[SpinHarmonics]) -> Option<Combined> {
    if hs.is_empty() {
        return None;
    }
    let mean = |val: &dyn Fn(&SpinHarmonics) -> f64, sig: &dyn Fn(&SpinHarmonics) -> f64| {
        let (mut sw, mut swx) = (0.0, 0.0);
        for h in hs {
            let w = 1.0 / sig(h).powi(2);
            sw += w;
            swx += w * val(h);
        }
        let m = swx / sw;
        let chi2: f64 = hs.iter().map(|h| ((val(h) - m) / sig(h)).powi(2)).sum();
        (m, (1.0 / sw).sqrt(), chi2)
    };
    let s0 = mean(&|h| h.s[0], &|h| h.s_sigma[0]);
    let s1 = mean(&|h| h.s[1], &|h| h.s_sigma[1]);
    let z0 = mean(&|h| h.ez[0], &|h| h.ez_sigma[0]);
    let z1 = mean(&|h| h.ez[1], &|h| h.ez_sigma[1]);
    let dof = 2.0 * (hs.len() as f64 - 1.0);
    let ratio = |a: f64, b: f64| if dof > 0.0 { (a + b) / dof } else { 1.0 };
    let (cs, cz) = (ratio(s0.2, s1.2), ratio(z0.2, z1.2));
    let (fs, fz) = (cs.max(1.0).sqrt(), cz.max(1.0).sqrt());
    Some(Combined {
        s: [s0.0, s1.0],
        s_sigma: [s0.1 * fs, s1.1 * fs],
        ez: [z0.0, z1.0],
        ez_sigma: [z0.1 * fz, z1.1 * fz],
        n: hs.len(),
        chi2_dof: [cs, cz],
    })
}

/// Interval harmonics as a line in the sensor temperature: the value at `t_ref`
/// and the slope per °C of each observable, both with their 1σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CombinedInT {
    /// The observables at `t_ref` (σ inflated as [`combine`]'s).
    pub at_ref: Combined,
    /// °C: the weighted mean temperature of the intervals.
    pub t_ref: f64,
    /// d(observable)/dT per °C and its 1σ, (s₀, s₁, ez₀, ez₁).
    pub slope: [f64; 4],
    pub slope_sigma: [f64; 4],
}

impl CombinedInT {
    /// The observables at `t` °C, with the σ of the value at `t_ref`.
    pub fn at(&self, t: f64) -> Combined {
        let d = t - self.t_ref;
        let mut c = self.at_ref;
        for k in 0..2 {
            c.s[k] += self.slope[k] * d;
            c.ez[k] += self.slope[2 + k] * d;
        }
        c
    }
}

/// Weighted straight-line fit of `hs` against their temperatures `temps` (°C).
/// None with fewer than 3 intervals, or where the temperatures spread by less than
/// `min_spread` °C (rms): there the slope is not determined.
pub fn combine_in_t(hs: &[SpinHarmonics], temps: &[f64], min_spread: f64) -> Option<CombinedInT> {
    let pts: Vec<(&SpinHarmonics, f64)> = hs
        .iter()
        .zip(temps)
        .filter(|(_, t)| t.is_finite())
        .map(|(h, &t)| (h, t))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let w_ref = |h: &SpinHarmonics| h.s_sigma[0].powi(-2);
    let sw: f64 = pts.iter().map(|(h, _)| w_ref(h)).sum();
    let t_ref = pts.iter().map(|(h, t)| w_ref(h) * t).sum::<f64>() / sw;
    let spread = (pts
        .iter()
        .map(|(h, t)| w_ref(h) * (t - t_ref).powi(2))
        .sum::<f64>()
        / sw)
        .sqrt();
    // NaN spread (no weight) fails too.
    if spread.is_nan() || spread < min_spread {
        return None;
    }
    // One component: (value at t_ref, slope, their σ, χ²).
    let line = |val: &dyn Fn(&SpinHarmonics) -> f64, sig: &dyn Fn(&SpinHarmonics) -> f64| {
        let (mut s0, mut s1, mut s2, mut y0, mut y1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (h, t) in &pts {
            let (w, x, y) = (sig(h).powi(-2), t - t_ref, val(h));
            s0 += w;
            s1 += w * x;
            s2 += w * x * x;
            y0 += w * y;
            y1 += w * x * y;
        }
        let det = s0 * s2 - s1 * s1;
        let a = (s2 * y0 - s1 * y1) / det;
        let b = (s0 * y1 - s1 * y0) / det;
        let chi2: f64 = pts
            .iter()
            .map(|(h, t)| ((val(h) - a - b * (t - t_ref)) / sig(h)).powi(2))
            .sum();
        (a, (s2 / det).sqrt(), b, (s0 / det).sqrt(), chi2)
    };
    let c = [
        line(&|h| h.s[0], &|h| h.s_sigma[0]),
        line(&|h| h.s[1], &|h| h.s_sigma[1]),
        line(&|h| h.ez[0], &|h| h.ez_sigma[0]),
        line(&|h| h.ez[1], &|h| h.ez_sigma[1]),
    ];
    let dof = 2.0 * (pts.len() as f64 - 2.0);
    let (cs, cz) = ((c[0].4 + c[1].4) / dof, (c[2].4 + c[3].4) / dof);
    let f = [cs, cs, cz, cz].map(|x: f64| x.max(1.0).sqrt());
    Some(CombinedInT {
        at_ref: Combined {
            s: [c[0].0, c[1].0],
            s_sigma: [c[0].1 * f[0], c[1].1 * f[1]],
            ez: [c[2].0, c[3].0],
            ez_sigma: [c[2].1 * f[2], c[3].1 * f[3]],
            n: pts.len(),
            chi2_dof: [cs, cz],
        },
        t_ref,
        slope: [0, 1, 2, 3].map(|k| c[k].2),
        slope_sigma: [0, 1, 2, 3].map(|k| c[k].3 * f[k]),
    })
}

/// The observables of `hs` at their weighted mean temperature, with the slope
/// `line.slope` of a longer window ([`combine_in_t`]) taken out of each interval
/// first: the value follows the short window, the slope the long one. None
/// without intervals at a finite temperature.
pub fn combine_with_slope(
    hs: &[SpinHarmonics],
    temps: &[f64],
    line: &CombinedInT,
) -> Option<CombinedInT> {
    let pts: Vec<(SpinHarmonics, f64)> = hs
        .iter()
        .zip(temps)
        .filter(|(_, t)| t.is_finite())
        .map(|(h, &t)| (*h, t))
        .collect();
    if pts.is_empty() {
        return None;
    }
    let w = |h: &SpinHarmonics| h.s_sigma[0].powi(-2);
    let sw: f64 = pts.iter().map(|(h, _)| w(h)).sum();
    let t_ref = pts.iter().map(|(h, t)| w(h) * t).sum::<f64>() / sw;
    let level: Vec<SpinHarmonics> = pts
        .iter()
        .map(|(h, t)| {
            let (mut q, d) = (*h, t - t_ref);
            for k in 0..2 {
                q.s[k] -= line.slope[k] * d;
                q.ez[k] -= line.slope[2 + k] * d;
            }
            q
        })
        .collect();
    Some(CombinedInT {
        at_ref: combine(&level)?,
        t_ref,
        ..*line
    })
}
