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
