//! Sensor and electronics temperatures (first-order thermal model with an
//! illumination-dependent equilibrium) and the eclipse-branch offset term h(t),
//! integrated together on a 2-s grid (RK4, steps split at the eclipse edges).
//!
//! dT/dt = (T_eq(t) − T)/τ, T_eq = T_sun + A1 cos(M − φ1) + A2 cos(2M − φ2) − ΔE·[umbra],
//! M the mean anomaly. The same for the electronics with its own parameters.
//! dh_i/dt = (k_i(T)·g(−dT/dt) − h_i)/τ_h,i with g(r) = max(0, (r − r0)/(r1 − r0)), so
//! h = 0 exactly while the cooling rate stays below r0 (the whole adiabatic pattern).

use super::orbit::Orbit;
use serde::{Deserialize, Serialize};

/// Grid step of the thermal integration, s.
pub const GRID_S: f64 = 2.0;

#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct ThermalParams {
    /// Sunlit mean equilibrium, orbital harmonics (°C, rad), eclipse drop ΔE (°C), τ (s).
    pub t_sun: f64,
    pub a1: f64,
    pub ph1: f64,
    pub a2: f64,
    pub ph2: f64,
    pub delta_eclipse: f64,
    pub tau_s: f64,
}

impl ThermalParams {
    pub fn t_eq(&self, m: f64, lit: bool) -> f64 {
        let mut t =
            self.t_sun + self.a1 * (m - self.ph1).cos() + self.a2 * (2.0 * m - self.ph2).cos();
        if !lit {
            t -= self.delta_eclipse;
        }
        t
    }
}

/// The eclipse-branch (hysteresis) parameters of one spin-plane sensor.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct HystParams {
    /// Drive amplitude k = k0 + k1 (T − t_center)/10 °C, nT.
    pub k0_nt: f64,
    pub k1_nt: f64,
    pub t_center_degc: f64,
    /// Relaxation time, s.
    pub tau_s: f64,
    /// Cooling rates (°C/s, positive numbers) where the drive starts and where it is 1.
    pub rate0: f64,
    pub rate1: f64,
}

impl HystParams {
    pub fn drive(&self, temp: f64, dtdt: f64) -> f64 {
        let g = ((-dtdt - self.rate0) / (self.rate1 - self.rate0)).max(0.0);
        (self.k0_nt + self.k1_nt * (temp - self.t_center_degc) / 10.0) * g
    }
}

/// The integrated state on the grid.
pub struct ThermalGrid {
    pub t0: i64,
    pub sensor: ThermalParams,
    pub electronics: ThermalParams,
    temp: Vec<f64>,
    temp_e: Vec<f64>,
    h: Vec<[f64; 2]>,
    orbit: Orbit,
    eclipses: Vec<(i64, i64)>,
}

/// The state at one instant.
#[derive(Clone, Copy, Debug)]
pub struct ThermalAt {
    pub temp: f64,
    pub dtemp_dt: f64,
    pub temp_e: f64,
    pub h: [f64; 2],
    pub eclipse: bool,
}

/// Is `t` inside one of the sorted intervals?
pub fn in_intervals(iv: &[(i64, i64)], t: i64) -> bool {
    let i = iv.partition_point(|&(a, _)| a <= t);
    i > 0 && t < iv[i - 1].1
}

impl ThermalGrid {
    /// Integrate from `from` (T at its equilibrium, h = 0) to `to`.
    pub fn build(
        sensor: ThermalParams,
        electronics: ThermalParams,
        hyst: [HystParams; 2],
        orbit: &Orbit,
        eclipses: &[(i64, i64)],
        from: i64,
        to: i64,
    ) -> Self {
        let step = (GRID_S * 1e9) as i64;
        let n = ((to - from) / step + 2) as usize;
        let m_at = |t: i64| orbit.mean_anomaly(t);
        let deriv = |t: i64, y: &[f64; 4], lit: bool| -> [f64; 4] {
            let m = m_at(t);
            let dt = (sensor.t_eq(m, lit) - y[0]) / sensor.tau_s;
            let dte = (electronics.t_eq(m, lit) - y[1]) / electronics.tau_s;
            [
                dt,
                dte,
                (hyst[0].drive(y[0], dt) - y[2]) / hyst[0].tau_s,
                (hyst[1].drive(y[0], dt) - y[3]) / hyst[1].tau_s,
            ]
        };
        let rk4 = |t: i64, y: [f64; 4], h_ns: i64, lit: bool| -> [f64; 4] {
            let h = h_ns as f64 * 1e-9;
            let mid = t + h_ns / 2;
            let k1 = deriv(t, &y, lit);
            let y2: [f64; 4] = std::array::from_fn(|i| y[i] + 0.5 * h * k1[i]);
            let k2 = deriv(mid, &y2, lit);
            let y3: [f64; 4] = std::array::from_fn(|i| y[i] + 0.5 * h * k2[i]);
            let k3 = deriv(mid, &y3, lit);
            let y4: [f64; 4] = std::array::from_fn(|i| y[i] + h * k3[i]);
            let k4 = deriv(t + h_ns, &y4, lit);
            std::array::from_fn(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
        };
        let lit0 = !in_intervals(eclipses, from);
        let m0 = m_at(from);
        let mut y = [sensor.t_eq(m0, lit0), electronics.t_eq(m0, lit0), 0.0, 0.0];
        let mut temp = Vec::with_capacity(n);
        let mut temp_e = Vec::with_capacity(n);
        let mut h = Vec::with_capacity(n);
        for k in 0..n {
            temp.push(y[0]);
            temp_e.push(y[1]);
            h.push([y[2], y[3]]);
            let a = from + k as i64 * step;
            let b = a + step;
            // Split the step at eclipse edges inside (a, b).
            let mut edges: Vec<i64> = Vec::new();
            let i0 = eclipses.partition_point(|&(_, e)| e <= a);
            for &(s, e) in &eclipses[i0..] {
                if s >= b {
                    break;
                }
                for x in [s, e] {
                    if x > a && x < b {
                        edges.push(x);
                    }
                }
            }
            let mut t = a;
            edges.push(b);
            for &x in &edges {
                let lit = !in_intervals(eclipses, t + (x - t) / 2);
                y = rk4(t, y, x - t, lit);
                t = x;
            }
        }
        ThermalGrid {
            t0: from,
            sensor,
            electronics,
            temp,
            temp_e,
            h,
            orbit: *orbit,
            eclipses: eclipses.to_vec(),
        }
    }

    /// The state at `t` (linear interpolation of the grid; dT/dt from the model
    /// equation at the interpolated temperature).
    pub fn at(&self, t: i64) -> ThermalAt {
        let x = (t - self.t0) as f64 * 1e-9 / GRID_S;
        let k = (x.floor().max(0.0) as usize).min(self.temp.len() - 2);
        let f = (x - k as f64).clamp(0.0, 1.0);
        let lerp = |a: f64, b: f64| a + f * (b - a);
        let temp = lerp(self.temp[k], self.temp[k + 1]);
        let temp_e = lerp(self.temp_e[k], self.temp_e[k + 1]);
        let h = [
            lerp(self.h[k][0], self.h[k + 1][0]),
            lerp(self.h[k][1], self.h[k + 1][1]),
        ];
        let eclipse = in_intervals(&self.eclipses, t);
        let m = self.orbit.mean_anomaly(t);
        let dtemp_dt = (self.sensor.t_eq(m, !eclipse) - temp) / self.sensor.tau_s;
        ThermalAt {
            temp,
            dtemp_dt,
            temp_e,
            h,
            eclipse,
        }
    }
}
