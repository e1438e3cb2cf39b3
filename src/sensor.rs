//! The 12-parameter fluxgate sensor model (L1 contract §3):
//! b_123 = M·B_OMB + O, so calibration is B_OMB = M⁻¹·(b_123 − O).
//!
//! Rows of M: G1·(sin θ1 cos φ1, sin θ1 sin φ1, cos θ1) with θ1 = 90° − dTheta1, φ1 = dPhi1;
//! G2·(sin θ2 cos φ2, sin θ2 sin φ2, cos θ2) with θ2 = 90° − dTheta2, φ2 = 90° + dPhi2;
//! G3·(a, b, √(1 − a² − b²)) with (a, b) = (U3a, U3b).

use serde::{Deserialize, Serialize};

pub use crate::linalg::{invert, mat_mul, mat_vec, transpose, Mat3, Vec3};

/// The 12 calibration parameters of one range. Angles in degrees, offsets in nT.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalParams {
    pub g: [f64; 3],
    pub dtheta: [f64; 2],
    pub dphi: [f64; 2],
    pub u3: [f64; 2],
    pub o: [f64; 3],
}

impl CalParams {
    /// An ideal orthogonal sensor with unit gains and no offsets.
    pub const IDENTITY: CalParams = CalParams {
        g: [1.0; 3],
        dtheta: [0.0; 2],
        dphi: [0.0; 2],
        u3: [0.0; 2],
        o: [0.0; 3],
    };

    /// The 12 values in the contract's column order: G1 G2 G3 dTheta1 dTheta2 dPhi1
    /// dPhi2 U3a U3b O1 O2 O3 (the table CSV's columns).
    pub fn columns(&self) -> [f64; 12] {
        let (g, t, f, u, o) = (self.g, self.dtheta, self.dphi, self.u3, self.o);
        [
            g[0], g[1], g[2], t[0], t[1], f[0], f[1], u[0], u[1], o[0], o[1], o[2],
        ]
    }

    /// The sensor matrix M (maps B_OMB to the non-orthogonal 1-2-3 readings).
    pub fn matrix(&self) -> Mat3 {
        let row = |g: f64, theta_deg: f64, phi_deg: f64| {
            let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
            [g * t.sin() * p.cos(), g * t.sin() * p.sin(), g * t.cos()]
        };
        let r1 = row(self.g[0], 90.0 - self.dtheta[0], self.dphi[0]);
        let r2 = row(self.g[1], 90.0 - self.dtheta[1], 90.0 + self.dphi[1]);
        let (a, b) = (self.u3[0], self.u3[1]);
        let c = (1.0 - a * a - b * b).max(0.0).sqrt();
        let r3 = [self.g[2] * a, self.g[2] * b, self.g[2] * c];
        [r1, r2, r3]
    }

    /// M⁻¹, or None if M is singular (the prior validation keeps it far from that).
    pub fn inverse_matrix(&self) -> Option<Mat3> {
        invert(&self.matrix())
    }

    /// The forward model: what the sensor reads for a true field in OMB.
    pub fn forward(&self, b_omb: Vec3) -> Vec3 {
        let m = self.matrix();
        let r = mat_vec(&m, b_omb);
        [r[0] + self.o[0], r[1] + self.o[1], r[2] + self.o[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_recovers_field() {
        let p = CalParams {
            g: [1.0123, 0.9871, 1.0042],
            dtheta: [0.31, -0.22],
            dphi: [0.45, -0.38],
            u3: [0.011, -0.007],
            o: [3.2, -1.7, 0.9],
        };
        let minv = p.inverse_matrix().unwrap();
        let b = [31.5, -12.25, 7.125];
        let raw = p.forward(b);
        let d = [raw[0] - p.o[0], raw[1] - p.o[1], raw[2] - p.o[2]];
        let back = mat_vec(&minv, d);
        for k in 0..3 {
            assert!((back[k] - b[k]).abs() < 1e-12, "{back:?}");
        }
        let id = CalParams::IDENTITY.matrix();
        for (i, row) in id.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-15);
            }
        }
    }
}
