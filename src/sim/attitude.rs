//! Attitude: spin period with a slow drift and steps at manoeuvres, sun pulses at
//! spin phase 0, and a spin axis near the ecliptic north pole, fixed in inertial
//! space apart from a slow wobble and small re-orientations at manoeuvres.

use super::geo::{self, V3};
use super::rng::{self, tag};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Manoeuvre {
    pub start_tt2000: i64,
    pub end_tt2000: i64,
    /// Spin-period step applied at the end of the manoeuvre, s.
    pub spin_period_step_s: f64,
    /// Re-orientation of the spin axis (rotation vector in the ecliptic-inertial
    /// frame, rad), applied linearly over the manoeuvre.
    pub axis_rotation_rad: V3,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Attitude {
    /// Mean spin period, s.
    pub spin_period_s: f64,
    /// Relative amplitude and period (s) of the slow spin-period drift.
    pub drift_amp: f64,
    pub drift_period_s: f64,
    pub drift_phase: f64,
    /// Spin axis in the ecliptic-inertial frame: colatitude θ0 (deg) with a wobble of
    /// amplitude `wobble_deg` and period `wobble_period_s`, azimuth λ0 (deg).
    pub axis_colat_deg: f64,
    pub axis_lon_deg: f64,
    pub wobble_deg: f64,
    pub wobble_period_s: f64,
    pub wobble_phase: f64,
    /// TT2000 origin of the drifts (the run start).
    pub t0_tt2000: i64,
    pub manoeuvres: Vec<Manoeuvre>,
}

impl Attitude {
    pub fn generate(seed: u64, sc: u8, t0: i64, manoeuvres: Vec<Manoeuvre>) -> Self {
        let mut r = rng::stream(seed, &[tag::ATTITUDE, sc as u64]);
        Attitude {
            spin_period_s: rng::uniform(&mut r, 19.8, 20.2),
            drift_amp: rng::uniform(&mut r, 0.0006, 0.0012),
            drift_period_s: rng::uniform(&mut r, 4.0, 8.0) * geo::DAY_S,
            drift_phase: rng::uniform(&mut r, 0.0, 2.0 * PI),
            axis_colat_deg: rng::uniform(&mut r, 1.5, 3.0),
            axis_lon_deg: rng::uniform(&mut r, 0.0, 360.0),
            wobble_deg: rng::uniform(&mut r, 0.1, 0.3),
            wobble_period_s: rng::uniform(&mut r, 6.0, 12.0) * geo::DAY_S,
            wobble_phase: rng::uniform(&mut r, 0.0, 2.0 * PI),
            t0_tt2000: t0,
            manoeuvres,
        }
    }

    fn since_t0(&self, t: i64) -> f64 {
        (t - self.t0_tt2000) as f64 * 1e-9
    }

    /// The spin period in force at `t`, s.
    pub fn spin_period(&self, t: i64) -> f64 {
        let x = self.since_t0(t);
        let mut p = self.spin_period_s
            * (1.0
                + self.drift_amp * (2.0 * PI * x / self.drift_period_s + self.drift_phase).sin());
        for m in &self.manoeuvres {
            if t >= m.end_tt2000 {
                p += m.spin_period_step_s;
            }
        }
        p
    }

    /// Sun pulses (spin phase 0) covering [from, to]: the first at or before `from`,
    /// the last at or after `to`. Each spacing is the period at the spin's midpoint.
    pub fn sun_pulses(&self, from: i64, to: i64) -> Vec<i64> {
        // Phase origin: a pulse at t0 + a fixed fraction of the period.
        let p0 = self.spin_period_s;
        let origin = self.t0_tt2000 + (0.3137 * p0 * 1e9) as i64;
        let mut t = origin;
        // Walk back to before `from` with the local period, then forward.
        while t > from {
            let p = self.spin_period(t - (p0 * 0.5e9) as i64);
            t -= (p * 1e9).round() as i64;
        }
        let mut out = vec![t];
        while t < to {
            let p = self.spin_period(t + (p0 * 0.5e9) as i64);
            t += (p * 1e9).round() as i64;
            out.push(t);
        }
        out
    }

    /// Unit spin axis in the ecliptic-inertial frame.
    pub fn axis_ecliptic(&self, t: i64) -> V3 {
        let x = self.since_t0(t);
        let th = (self.axis_colat_deg
            + self.wobble_deg * (2.0 * PI * x / self.wobble_period_s + self.wobble_phase).sin())
        .to_radians();
        let la = self.axis_lon_deg.to_radians();
        let mut v = [th.sin() * la.cos(), th.sin() * la.sin(), th.cos()];
        for m in &self.manoeuvres {
            let f = if t <= m.start_tt2000 {
                0.0
            } else if t >= m.end_tt2000 {
                1.0
            } else {
                (t - m.start_tt2000) as f64 / (m.end_tt2000 - m.start_tt2000) as f64
            };
            if f > 0.0 {
                v = geo::rotate_vec(v, geo::scale(m.axis_rotation_rad, f));
            }
        }
        geo::unit(v)
    }

    /// Unit spin axis in GSE (the GSE frame turns with the Sun's longitude).
    pub fn axis_gse(&self, t: i64, gse: &geo::GseAxes) -> V3 {
        let a = geo::ecl_to_gei(self.axis_ecliptic(t), gse.eps);
        geo::unit(gse.to_gse(a))
    }
}

/// The DMPA axes in GSE for a spin axis z: x is the unit projection of GSE +X onto the
/// plane normal to z, y = z × x (L1 contract §3).
pub fn dmpa_axes(z: V3) -> (V3, V3, V3) {
    let x = geo::unit([1.0 - z[0] * z[0], -z[0] * z[1], -z[0] * z[2]]);
    let y = geo::cross(z, x);
    (x, y, z)
}

/// Spin phase φ ∈ [0, 2π) at `t` from the pulses around it (`k` with p_k ≤ t < p_k+1).
pub fn spin_phase(pulses: &[i64], k: usize, t: i64) -> f64 {
    let (a, b) = (pulses[k], pulses[k + 1]);
    2.0 * PI * (t - a) as f64 / (b - a) as f64
}
