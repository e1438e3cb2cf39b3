//! The ambient field model: a tilted IGRF dipole, a hinged Harris-type tail current
//! sheet with lobes on the nightside (divergence-free), and on the dayside a draped,
//! compressed IMF outside a Shue et al. (1998) magnetopause.

use super::geo::{self, Frames, V3};
use super::rng::{self, tag};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FieldModel {
    /// Lobe field at x = −10 RE, nT, and its fall-off exponent with distance.
    pub lobe_nt: f64,
    pub lobe_exponent: f64,
    /// Current-sheet half thickness D, hinge distance R_H, tail onset x_h and its
    /// width, tail half-width scale (RE).
    pub sheet_half_thickness_re: f64,
    pub hinge_re: f64,
    pub tail_onset_re: f64,
    pub tail_onset_width_re: f64,
    pub tail_width_re: f64,
    /// Shue et al. (1998): r = r0 (2 / (1 + cos θ))^α; r0(t) = r0_mean + Σ a_k sin(2πt/P_k + φ_k).
    pub r0_mean_re: f64,
    pub r0_var: Vec<[f64; 3]>,
    pub shue_alpha: f64,
    /// Magnetopause transition width, RE.
    pub mp_width_re: f64,
    /// IMF magnitude (nT), sheath compression factor, and the IMF clock/cone angle
    /// variations [amplitude rad, period s, phase].
    pub imf_nt: f64,
    pub sheath_compression: f64,
    pub imf_clock: Vec<[f64; 3]>,
    /// Origin of the time variations (TT2000).
    pub t0_tt2000: i64,
}

impl FieldModel {
    pub fn generate(seed: u64, t0: i64) -> Self {
        let mut r = rng::stream(seed, &[tag::FIELD]);
        let mut var = |n: usize, amp: (f64, f64), per_days: (f64, f64)| -> Vec<[f64; 3]> {
            (0..n)
                .map(|_| {
                    [
                        rng::uniform(&mut r, amp.0, amp.1),
                        rng::uniform(&mut r, per_days.0, per_days.1) * geo::DAY_S,
                        rng::uniform(&mut r, 0.0, 2.0 * PI),
                    ]
                })
                .collect()
        };
        let r0_var = var(3, (0.3, 0.6), (0.3, 3.0));
        let imf_clock = var(3, (0.5, 1.2), (0.05, 1.0));
        FieldModel {
            lobe_nt: 18.0,
            lobe_exponent: 0.4,
            sheet_half_thickness_re: 1.0,
            hinge_re: 8.0,
            tail_onset_re: 6.0,
            tail_onset_width_re: 2.0,
            tail_width_re: 18.0,
            r0_mean_re: 10.0,
            r0_var,
            shue_alpha: 0.58,
            mp_width_re: 0.05,
            imf_nt: 6.0,
            sheath_compression: 4.0,
            imf_clock,
            t0_tt2000: t0,
        }
    }

    fn series(v: &[[f64; 3]], x: f64) -> f64 {
        v.iter()
            .map(|[a, p, ph]| a * (2.0 * PI * x / p + ph).sin())
            .sum()
    }

    /// Subsolar magnetopause distance r0 at `t`, RE.
    pub fn r0(&self, t: i64) -> f64 {
        let x = (t - self.t0_tt2000) as f64 * 1e-9;
        self.r0_mean_re + Self::series(&self.r0_var, x)
    }

    /// Dipole field at `r` (GSE, RE), nT: B = −B0/r³ (3 (d·r̂) r̂ − d), d the north pole.
    pub fn dipole(f: &Frames, r: V3) -> V3 {
        let rr = geo::norm(r);
        let rh = geo::scale(r, 1.0 / rr);
        let k = -f.b0 / (rr * rr * rr);
        let dr = geo::dot(f.dip, rh);
        [
            k * (3.0 * dr * rh[0] - f.dip[0]),
            k * (3.0 * dr * rh[1] - f.dip[1]),
            k * (3.0 * dr * rh[2] - f.dip[2]),
        ]
    }

    /// Tail field in GSM (x, y, z RE), nT: B_x = g(x) u(y) tanh ζ,
    /// B_z = u(y)[−g'(x) D ln cosh ζ + g(x) z_cs'(x) tanh ζ], ζ = (z − z_cs(x))/D,
    /// z_cs = R_H sin ψ tanh(−x/R_H), g(x) = B_L (10/√(x²+16))^κ · ½(1 − tanh((x + x_h)/w)).
    /// ∂B_x/∂x + ∂B_z/∂z = 0 exactly.
    pub fn tail_gsm(&self, p: V3, tilt: f64) -> V3 {
        let (x, y, z) = (p[0], p[1], p[2]);
        let g = |x: f64| {
            let bl = self.lobe_nt * (10.0 / (x * x + 16.0).sqrt()).powf(self.lobe_exponent);
            bl * 0.5 * (1.0 - ((x + self.tail_onset_re) / self.tail_onset_width_re).tanh())
        };
        let gx = g(x);
        if gx.abs() < 1e-9 {
            return [0.0; 3];
        }
        let hstep = 1e-4;
        let dg = (g(x + hstep) - g(x - hstep)) / (2.0 * hstep);
        let rh = self.hinge_re;
        let st = tilt.sin();
        let zcs = rh * st * (-x / rh).tanh();
        let zcs_d = -st / (x / rh).cosh().powi(2);
        let d = self.sheet_half_thickness_re;
        let zeta = (z - zcs) / d;
        let u = (-(y / self.tail_width_re).powi(2)).exp();
        let th = zeta.tanh();
        let lncosh = zeta.abs() + (-2.0 * zeta.abs()).exp().ln_1p() - std::f64::consts::LN_2;
        [u * gx * th, 0.0, u * (-dg * d * lncosh + gx * zcs_d * th)]
    }

    /// IMF direction (unit, GSE) at `t`: a Parker-spiral-like base direction with a
    /// varying clock angle.
    fn imf_dir(&self, t: i64) -> V3 {
        let x = (t - self.t0_tt2000) as f64 * 1e-9;
        let clock = Self::series(&self.imf_clock, x);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let spiral = [-h, h, 0.0];
        let perp = [0.0, clock.sin(), -clock.cos()];
        geo::unit(geo::add(geo::scale(spiral, 0.8), geo::scale(perp, 0.6)))
    }

    /// The background field (nT, GSE) at position `r` (GSE, RE) and the sheath weight
    /// s ∈ [0, 1] (1 outside the magnetopause).
    pub fn background(&self, t: i64, f: &Frames, r: V3) -> (V3, f64) {
        let dip = Self::dipole(f, r);
        let gsm = [r[0], geo::dot(r, f.y_gsm), geo::dot(r, f.z_gsm)];
        let tg = self.tail_gsm(gsm, f.tilt);
        let tail = geo::add(
            [tg[0], 0.0, 0.0],
            geo::add(geo::scale(f.y_gsm, tg[1]), geo::scale(f.z_gsm, tg[2])),
        );
        let inner = geo::add(dip, tail);
        let rr = geo::norm(r);
        let cos_t = r[0] / rr;
        if cos_t <= -0.5 {
            return (inner, 0.0);
        }
        let rmp = self.r0(t) * (2.0 / (1.0 + cos_t)).powf(self.shue_alpha);
        let s = 0.5 * (1.0 + ((rr - rmp) / self.mp_width_re).tanh());
        if s < 1e-12 {
            return (inner, 0.0);
        }
        // Draped sheath field: the compressed IMF tangential to the (radial) normal.
        let b = self.imf_dir(t);
        let n = geo::scale(r, 1.0 / rr);
        let tang = geo::sub(b, geo::scale(n, geo::dot(b, n)));
        let sheath = geo::scale(geo::unit(tang), self.imf_nt * self.sheath_compression);
        (
            geo::add(geo::scale(inner, 1.0 - s), geo::scale(sheath, s)),
            s,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tail_is_divergence_free() {
        let m = FieldModel::generate(3, 0);
        let h = 1e-4;
        for p in [[-11.0, 1.0, 0.7], [-7.0, -3.0, -0.2], [-5.5, 0.5, 2.0]] {
            for tilt in [0.0, 0.3, -0.4] {
                let dx = (m.tail_gsm([p[0] + h, p[1], p[2]], tilt)[0]
                    - m.tail_gsm([p[0] - h, p[1], p[2]], tilt)[0])
                    / (2.0 * h);
                let dz = (m.tail_gsm([p[0], p[1], p[2] + h], tilt)[2]
                    - m.tail_gsm([p[0], p[1], p[2] - h], tilt)[2])
                    / (2.0 * h);
                assert!((dx + dz).abs() < 1e-3, "{p:?} {tilt}: {dx} {dz}");
            }
        }
    }
}
