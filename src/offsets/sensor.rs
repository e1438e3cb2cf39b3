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

fn invert3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c = |r: usize, k: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        m[r1][k1] * m[r2][k2] - m[r1][k2] * m[r2][k1]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    let scale = m.iter().flatten().map(|x| x.abs()).fold(0.0_f64, f64::max);
    if !det.is_finite() || !(det.abs() > 1e-12 * scale * scale * scale) {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (r, row) in inv.iter_mut().enumerate() {
        for (k, v) in row.iter_mut().enumerate() {
            // inverse = adjugate / det, adjugate = transpose of cofactors
            *v = c(k, r) / det;
        }
    }
    Some(inv)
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
    let ninv = invert3(m_matrix).ok_or_else(|| OffsetError::SingularMatrix("M".into()))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_is_inverse() {
        let m = [
            [1.01, 0.02, -0.01],
            [0.005, 0.99, 0.03],
            [0.01, -0.02, 1.02],
        ];
        let inv = invert3(&m).unwrap();
        for r in 0..3 {
            for k in 0..3 {
                let v: f64 = (0..3).map(|j| m[r][j] * inv[j][k]).sum();
                let e = if r == k { 1.0 } else { 0.0 };
                assert!((v - e).abs() < 1e-14);
            }
        }
    }
}
