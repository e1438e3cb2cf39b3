//! The in-flight spin-harmonic calibration (docs/spin-harmonics.md): from the
//! harmonics of data calibrated with the current parameters to the sensor-model
//! parameters the spin can see, with their uncertainties.
//!
//! The spin determines four combinations beside the offsets: the gain ratio G2/G1,
//! the orthogonality 90° + dPhi2 − dPhi1, and the spin-axis sensor's orientation
//! (U3a, U3b). The update keeps what the spin cannot see as the prior has it:
//! √(G1·G2), dPhi1 + dPhi2 (the spin phase), G3, O3, and dTheta1, dTheta2 (which the
//! temperature model's spin-axis coupling carries).
//!
//! Pure science core: parameters and harmonic estimates in, parameters out.

mod combine;
mod range;

pub use combine::{combine, combine_in_t, combine_with_slope, Combined, CombinedInT};
pub use range::{estimate_range, estimate_range_in_t, InT, Observed, RangeEstimate, SpinCalConfig};

use crate::linalg::{invert, mat_mul, Mat3};
use crate::offsets::SpinHarmonics;
use crate::sensor::CalParams;

/// Errors of the parameter update.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpinCalError {
    /// A sensor matrix cannot be inverted.
    #[error("singular sensor matrix for {0}")]
    Singular(&'static str),
    /// The Newton iteration of the parameter map did not converge.
    #[error("the parameter update did not converge (residual {0:.3e})")]
    NotConverged(f64),
}

/// The four observables of an error matrix E: ((E11 − E22)/2, (E12 + E21)/2, E31,
/// E32), as [`SpinHarmonics`] measures them.
pub fn observables(e: &Mat3) -> [f64; 4] {
    [
        0.5 * (e[0][0] - e[1][1]),
        0.5 * (e[0][1] + e[1][0]),
        e[2][0],
        e[2][1],
    ]
}

/// E = M_cal⁻¹·M_true − I: the error that calibrating a sensor `truth` with `cal`
/// leaves (C = (I + E)·B + δ).
pub fn error_matrix(cal: &CalParams, truth: &CalParams) -> Result<Mat3, SpinCalError> {
    let inv = invert(&cal.matrix()).ok_or(SpinCalError::Singular("the calibration"))?;
    let mut e = mat_mul(&inv, &truth.matrix());
    for (k, row) in e.iter_mut().enumerate() {
        row[k] -= 1.0;
    }
    Ok(e)
}

/// The spin-plane gain ratio G2/G1.
pub fn gain_ratio(p: &CalParams) -> f64 {
    p.g[1] / p.g[0]
}

/// The angle between the spin-plane sensors' projections, 90° + dPhi2 − dPhi1, °.
pub fn orthogonality_deg(p: &CalParams) -> f64 {
    90.0 + p.dphi[1] - p.dphi[0]
}

/// `p` moved along the four observable directions θ = (ρ, κ, Δa, Δb): G1·e^{−ρ},
/// G2·e^{ρ}, dPhi1 − κ, dPhi2 + κ (κ in °), U3a + Δa, U3b + Δb.
pub fn moved(p: &CalParams, th: [f64; 4]) -> CalParams {
    let mut q = *p;
    q.g[0] = p.g[0] * (-th[0]).exp();
    q.g[1] = p.g[1] * th[0].exp();
    q.dphi[0] = p.dphi[0] - th[1];
    q.dphi[1] = p.dphi[1] + th[1];
    q.u3[0] = p.u3[0] + th[2];
    q.u3[1] = p.u3[1] + th[3];
    q
}

/// The measured observables as an error matrix (its unobservable part zero).
fn measured_matrix(obs: [f64; 4]) -> Mat3 {
    [
        [obs[0], obs[1], 0.0],
        [obs[1], -obs[0], 0.0],
        [obs[2], obs[3], 0.0],
    ]
}

/// The step θ and ∂obs/∂θ at the solution: the parameters that leave no harmonic,
/// given the observables `obs` measured with `cur`. The map is solved by Newton's
/// method on the 3×3 matrices (exact for the measured E, not linearised).
pub fn solve_step(cur: &CalParams, obs: [f64; 4]) -> Result<([f64; 4], Jac), SpinCalError> {
    // M_true = M·(I + E_o).
    let m = cur.matrix();
    let mut m_true = mat_mul(&m, &measured_matrix(obs));
    for (row, mrow) in m_true.iter_mut().zip(&m) {
        for (v, x) in row.iter_mut().zip(mrow) {
            *v += x;
        }
    }
    let residual = |th: [f64; 4]| -> Result<[f64; 4], SpinCalError> {
        let inv = invert(&moved(cur, th).matrix()).ok_or(SpinCalError::Singular("the update"))?;
        let mut e = mat_mul(&inv, &m_true);
        for (k, row) in e.iter_mut().enumerate() {
            row[k] -= 1.0;
        }
        Ok(observables(&e))
    };
    let mut th = [0.0; 4];
    let mut last = f64::INFINITY;
    for _ in 0..20 {
        let r = residual(th)?;
        let j = jacobian(&residual, th)?;
        let d = solve4(&j, r).ok_or(SpinCalError::Singular("the Jacobian"))?;
        for k in 0..4 {
            th[k] -= d[k];
        }
        last = r.iter().map(|x| x.abs()).fold(0.0, f64::max);
        if last < 1e-15 {
            return Ok((th, j));
        }
    }
    let r = residual(th)?;
    let worst = r.iter().map(|x| x.abs()).fold(0.0, f64::max);
    if worst < 1e-13 {
        return Ok((th, jacobian(&residual, th)?));
    }
    Err(SpinCalError::NotConverged(worst.max(last)))
}

/// ∂obs/∂θ, row per observable.
pub type Jac = [[f64; 4]; 4];

fn jacobian(
    f: &dyn Fn([f64; 4]) -> Result<[f64; 4], SpinCalError>,
    th: [f64; 4],
) -> Result<Jac, SpinCalError> {
    // ρ and U3 are dimensionless, κ in degrees: steps of the same relative size.
    let h = [1e-6, 1e-6_f64.to_degrees(), 1e-6, 1e-6];
    let mut j = [[0.0; 4]; 4];
    for k in 0..4 {
        let (mut a, mut b) = (th, th);
        a[k] += h[k];
        b[k] -= h[k];
        let (fa, fb) = (f(a)?, f(b)?);
        for r in 0..4 {
            j[r][k] = (fa[r] - fb[r]) / (2.0 * h[k]);
        }
    }
    Ok(j)
}

/// Gaussian elimination with partial pivoting for a 4×4 system.
pub(crate) fn solve4(a: &Jac, b: [f64; 4]) -> Option<[f64; 4]> {
    let mut m = [[0.0; 5]; 4];
    for r in 0..4 {
        m[r][..4].copy_from_slice(&a[r]);
        m[r][4] = b[r];
    }
    for c in 0..4 {
        let p = (c..4).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))?;
        if m[p][c].abs() <= 1e-300 || m[p][c].is_nan() {
            return None;
        }
        m.swap(c, p);
        let pivot = m[c];
        for row in m.iter_mut().skip(c + 1) {
            let f = row[c] / pivot[c];
            for (v, p) in row.iter_mut().zip(&pivot).skip(c) {
                *v -= f * p;
            }
        }
    }
    let mut x = [0.0; 4];
    for r in (0..4).rev() {
        let s: f64 = (r + 1..4).map(|k| m[r][k] * x[k]).sum();
        x[r] = (m[r][4] - s) / m[r][r];
    }
    Some(x)
}

/// The in-flight parameters of one range with their 1σ.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InFlight {
    /// The parameters: the prior's with G1, G2, dPhi1, dPhi2, U3a, U3b updated.
    pub params: CalParams,
    /// 1σ of G2/G1, of the orthogonality (°), of U3a and of U3b.
    pub sigma: [f64; 4],
}

/// One update: `cur` and the harmonics measured with it → the parameters that
/// remove them, with σ propagated from the harmonics' (θ = J⁻¹·obs).
pub fn update(cur: &CalParams, h: &Combined) -> Result<InFlight, SpinCalError> {
    let obs = [h.s[0], h.s[1], h.ez[0], h.ez[1]];
    let (th, j) = solve_step(cur, obs)?;
    let params = moved(cur, th);
    // σ(θ_k)² = Σ_r (J⁻¹)_{kr}² σ_r² (the four observables are independent).
    let sig_obs = [h.s_sigma[0], h.s_sigma[1], h.ez_sigma[0], h.ez_sigma[1]];
    let mut var = [0.0; 4];
    for (r, s) in sig_obs.iter().enumerate() {
        let mut unit = [0.0; 4];
        unit[r] = 1.0;
        let col = solve4(&j, unit).ok_or(SpinCalError::Singular("the Jacobian"))?;
        for k in 0..4 {
            var[k] += (col[k] * s).powi(2);
        }
    }
    let ratio = gain_ratio(&params);
    Ok(InFlight {
        params,
        sigma: [
            2.0 * ratio * var[0].sqrt(),
            2.0 * var[1].sqrt(),
            var[2].sqrt(),
            var[3].sqrt(),
        ],
    })
}

/// The observables of a set of harmonic estimates as [`Combined`] (for one).
pub fn single(h: &SpinHarmonics) -> Combined {
    Combined {
        s: h.s,
        s_sigma: h.s_sigma,
        ez: h.ez,
        ez_sigma: h.ez_sigma,
        n: 1,
        chi2_dof: [1.0; 2],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prior() -> CalParams {
        CalParams {
            g: [1.0123, 0.9871, 1.0042],
            dtheta: [0.31, -0.22],
            dphi: [0.45, -0.38],
            u3: [0.011, -0.007],
            o: [3.2, -1.7, 0.9],
        }
    }

    #[test]
    fn repeated_steps_recover_the_observable_parameters_quadratically() {
        let cur0 = prior();
        let truth = moved(&cur0, [4e-4, 0.03, 3e-4, -5e-4]);
        // Each step sees only E's observable part: one step is first order, the
        // next ones converge quadratically, as the pipeline's re-measurement does.
        let mut cur = cur0;
        let mut worst = Vec::new();
        for _ in 0..3 {
            let e = error_matrix(&cur, &truth).unwrap();
            let (th, _) = solve_step(&cur, observables(&e)).unwrap();
            cur = moved(&cur, th);
            let after = observables(&error_matrix(&cur, &truth).unwrap());
            worst.push(after.iter().map(|x| x.abs()).fold(0.0, f64::max));
        }
        assert!(
            worst[0] < 1e-6 && worst[1] < 1e-10 && worst[2] < 1e-13,
            "{worst:?}"
        );
        assert!((gain_ratio(&cur) - gain_ratio(&truth)).abs() < 1e-12);
        assert!((orthogonality_deg(&cur) - orthogonality_deg(&truth)).abs() < 1e-10);
        assert!((cur.u3[0] - truth.u3[0]).abs() < 1e-12);
        assert!((cur.u3[1] - truth.u3[1]).abs() < 1e-12);
        // What the spin cannot see stays the prior's.
        assert!((cur.g[0] * cur.g[1] - cur0.g[0] * cur0.g[1]).abs() < 1e-15);
        assert!((cur.dphi[0] + cur.dphi[1] - cur0.dphi[0] - cur0.dphi[1]).abs() < 1e-14);
    }

    #[test]
    fn unobservable_changes_leave_no_observable() {
        let cur = prior();
        // A common spin-plane gain and O3: the spin-plane pair sees nothing; the
        // spin-axis line sees G3·U3 relative to the spin-plane gain, so E31 =
        // −(ΔG/G)·U3a and, for G3 alone, +(ΔG3/G3)·U3a, to first order (docs §3).
        let mut t = cur;
        t.g[0] *= 1.001;
        t.g[1] *= 1.001;
        t.o[2] += 0.5;
        let o = observables(&error_matrix(&cur, &t).unwrap());
        assert!(o[0].abs() < 1e-7 && o[1].abs() < 1e-7, "{o:?}");
        assert!((o[2] + 0.001 * cur.u3[0]).abs() < 1e-7, "{o:?}");
        let mut t = cur;
        t.g[2] *= 0.998;
        let o = observables(&error_matrix(&cur, &t).unwrap());
        assert!((o[2] + 0.002 * cur.u3[0]).abs() < 1e-7, "{o:?}");
        assert!(o[0].abs() < 1e-7 && o[1].abs() < 1e-7, "{o:?}");
        // A common rotation ε of both spin-plane sensors (the spin phase): the
        // spin-plane pair sees nothing; U3 is measured in the sensors' azimuth, so
        // the spin-axis line turns by ε: (E31, E32) = ε·(U3b, −U3a).
        let mut r = cur;
        r.dphi[0] += 0.02;
        r.dphi[1] += 0.02;
        let o = observables(&error_matrix(&cur, &r).unwrap());
        let eps = 0.02_f64.to_radians();
        assert!(o[0].abs() < 1e-7 && o[1].abs() < 1e-7, "{o:?}");
        assert!((o[2] - eps * cur.u3[1]).abs() < 1e-8, "{o:?}");
        assert!((o[3] + eps * cur.u3[0]).abs() < 1e-8, "{o:?}");
    }
}
