//! Conversion of the OMB spin-plane offset `d` into sensor-frame offsets.

use super::{OffsetError, SpinFit};
use serde::{Deserialize, Serialize};

/// Sensor-frame spin-plane offsets with their errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorOffsets {
    /// New offset of sensor 1, nT (`O1_prior + ΔO1`).
    pub o1_nt: f64,
    /// New offset of sensor 2, nT (`O2_prior + ΔO2`).
    pub o2_nt: f64,
    /// 1σ error of `o1_nt`, nT.
    pub sigma_o1_nt: f64,
    /// 1σ error of `o2_nt`, nT.
    pub sigma_o2_nt: f64,
    /// Covariance of `(ΔO1, ΔO2)`, nT².
    pub cov_nt2: [[f64; 2]; 2],
}

/// Express the OMB residual offset of `fit` as sensor offsets.
///
/// Model: `b_123 = M B_OMB + O`; with the prior offsets the OMB data carry
/// `M⁻¹ (O_true − O_prior)`, whose spin-plane part is `d`. With `ΔO3 = 0` (the
/// spin-axis offset is not observable from the spin tone), `d = K ΔO₁₂` where
/// `K` is the upper-left 2×2 block of `M⁻¹`; hence `ΔO₁₂ = K⁻¹ d` and
/// `Cov(ΔO) = K⁻¹ Cov(d) K⁻ᵀ`.
pub fn to_sensor_offsets(
    fit: &SpinFit,
    m_matrix: &[[f64; 3]; 3],
    prior_o1_nt: f64,
    prior_o2_nt: f64,
) -> Result<SensorOffsets, OffsetError> {
    if m_matrix.iter().flatten().any(|x| !x.is_finite()) {
        return Err(OffsetError::SingularMatrix("non-finite element".into()));
    }
    let ninv =
        crate::linalg::invert(m_matrix).ok_or_else(|| OffsetError::SingularMatrix("M".into()))?;
    let k = [[ninv[0][0], ninv[0][1]], [ninv[1][0], ninv[1][1]]];
    let det = k[0][0] * k[1][1] - k[0][1] * k[1][0];
    let kscale = k.iter().flatten().map(|x| x.abs()).fold(0.0_f64, f64::max);
    if !(det.abs() > 1e-12 * kscale * kscale) {
        return Err(OffsetError::SingularMatrix(
            "spin-plane block of M⁻¹".into(),
        ));
    }
    let kinv = [
        [k[1][1] / det, -k[0][1] / det],
        [-k[1][0] / det, k[0][0] / det],
    ];
    let d = fit.d_nt;
    let d_o1 = kinv[0][0] * d[0] + kinv[0][1] * d[1];
    let d_o2 = kinv[1][0] * d[0] + kinv[1][1] * d[1];
    // Cov = Kinv C Kinvᵀ
    let c = fit.cov_nt2;
    let mut kc = [[0.0; 2]; 2];
    for r in 0..2 {
        for s in 0..2 {
            kc[r][s] = kinv[r][0] * c[0][s] + kinv[r][1] * c[1][s];
        }
    }
    let mut cov = [[0.0; 2]; 2];
    for r in 0..2 {
        for s in 0..2 {
            cov[r][s] = kc[r][0] * kinv[s][0] + kc[r][1] * kinv[s][1];
        }
    }
    Ok(SensorOffsets {
        o1_nt: prior_o1_nt + d_o1,
        o2_nt: prior_o2_nt + d_o2,
        sigma_o1_nt: cov[0][0].max(0.0).sqrt(),
        sigma_o2_nt: cov[1][1].max(0.0).sqrt(),
        cov_nt2: cov,
    })
}
