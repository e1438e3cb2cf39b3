//! Sensor and electronics temperatures (first-order thermal model with an
//! illumination-dependent equilibrium) and the eclipse-branch offset term h(t),
//! integrated together on a 2-s grid (RK4, steps split at the eclipse edges).
//!
//! dT/dt = (T_eq(t) − T)/τ, T_eq = T_sun + A1 cos(M − φ1) + A2 cos(2M − φ2) − ΔE·(1 − ν) +
//! A_alb·exp(−((r − r_p)/w)²), M the mean anomaly, ν the illuminated fraction (0 or 1
//! with the sharp umbra, continuous through the penumbra with the cone model) and the
//! last term the Earth's IR and albedo heating near perigee (hard realism only). The
//! same for the electronics with its own parameters.
//! dh_i/dt = (k_i(T)·g(−dT/dt) − h_i)/τ_h,i with g(r) = max(0, (r − r0)/(r1 − r0)), so
//! h = 0 exactly while the cooling rate stays below r0 (the whole adiabatic pattern).

use super::geo::RE_KM;
use super::orbit::{self, Orbit, ShadowPass};
use serde::{Deserialize, Serialize};

/// Grid step of the thermal integration, s.
pub const GRID_S: f64 = 2.0;
/// Radial e-folding width of the perigee heating, RE.
pub const ALBEDO_WIDTH_RE: f64 = 0.6;

/// How the spacecraft is shadowed.
#[derive(Clone, Debug)]
pub enum Shade {
    /// Umbra intervals, sharp edges (ν is 0 or 1).
    Sharp(Vec<(i64, i64)>),
    /// The conical shadow with its penumbra (`orbit::shadow`).
    Cone(Vec<ShadowPass>),
}

impl Shade {
    /// Intervals of any shadow (ν < 1), sorted.
    pub fn spans(&self) -> Vec<(i64, i64)> {
        match self {
            Shade::Sharp(v) => v.clone(),
            Shade::Cone(v) => v.iter().map(|p| (p.start, p.end)).collect(),
        }
    }
    /// Times where ν has a kink or a step.
    fn edges(&self) -> Vec<i64> {
        let mut e: Vec<i64> = match self {
            Shade::Sharp(v) => v.iter().flat_map(|x| [x.0, x.1]).collect(),
            Shade::Cone(v) => v
                .iter()
                .flat_map(|p| {
                    let u = p.umbra.map_or([p.start, p.end], |u| [u.0, u.1]);
                    [p.start, u[0], u[1], p.end]
                })
                .collect(),
        };
        e.sort_unstable();
        e.dedup();
        e
    }
    /// Illuminated fraction at t.
    pub fn illumination(&self, orbit: &Orbit, t: i64) -> f64 {
        match self {
            Shade::Sharp(v) => {
                if in_intervals(v, t) {
                    0.0
                } else {
                    1.0
                }
            }
            Shade::Cone(v) => {
                let i = v.partition_point(|p| p.start <= t);
                if i == 0 || t >= v[i - 1].end {
                    return 1.0;
                }
                if v[i - 1].umbra.is_some_and(|(a, b)| t >= a && t < b) {
                    return 0.0;
                }
                orbit::shadow(orbit.pos_gse(t), t).2
            }
        }
    }
}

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
    /// Peak equilibrium rise from the Earth's IR and albedo at perigee, °C (0: none).
    #[serde(default)]
    pub albedo_degc: f64,
}

impl ThermalParams {
    /// The equilibrium at mean anomaly m, illuminated fraction ν and perigee-heating
    /// weight `alb` (exp(−((r − r_p)/w)²)).
    pub fn t_eq(&self, m: f64, nu: f64, alb: f64) -> f64 {
        let t = self.t_sun + self.a1 * (m - self.ph1).cos() + self.a2 * (2.0 * m - self.ph2).cos();
        t - self.delta_eclipse * (1.0 - nu) + self.albedo_degc * alb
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
    shade: Shade,
    spans: Vec<(i64, i64)>,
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

/// The perigee-heating amplitude (°C) for which the fastest cooling in the 6 h after
/// the first perigee at or after `t0` is `peak` °C/s (positive), with the adiabatic
/// pattern and the shade of `sensor`: T is linear in T_eq, so the rate is
/// r_base(t) + A·r_unit(t), and A follows by bisection.
pub fn albedo_for_peak_cooling(
    sensor: &ThermalParams,
    orbit: &Orbit,
    shade: &Shade,
    from: i64,
    t0: i64,
    peak: f64,
) -> f64 {
    let k = orbit.orbit_number(t0);
    let mut tp = orbit.perigee_time(k);
    if tp < t0 {
        tp = orbit.perigee_time(k + 1);
    }
    let end = tp + 6 * 3_600_000_000_000;
    let hyst = HystParams {
        k0_nt: 0.0,
        k1_nt: 0.0,
        t_center_degc: 0.0,
        tau_s: 1000.0,
        rate0: 1.0,
        rate1: 2.0,
    };
    let base = ThermalParams {
        albedo_degc: 0.0,
        ..*sensor
    };
    let unit = ThermalParams {
        t_sun: 0.0,
        a1: 0.0,
        a2: 0.0,
        delta_eclipse: 0.0,
        albedo_degc: 1.0,
        ..*sensor
    };
    let gb = ThermalGrid::build(base, base, [hyst; 2], orbit, shade.clone(), from, end);
    let gu = ThermalGrid::build(
        unit,
        unit,
        [hyst; 2],
        orbit,
        Shade::Sharp(Vec::new()),
        from,
        end,
    );
    let ts: Vec<i64> = (tp..end).step_by(20_000_000_000).collect();
    let rb: Vec<f64> = ts.iter().map(|&t| gb.at(t).dtemp_dt).collect();
    let ru: Vec<f64> = ts.iter().map(|&t| gu.at(t).dtemp_dt).collect();
    let fastest = |a: f64| -> f64 {
        rb.iter()
            .zip(&ru)
            .map(|(b, u)| -(b + a * u))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let (mut lo, mut hi) = (0.0, 1000.0);
    if fastest(lo) >= peak {
        return 0.0;
    }
    for _ in 0..60 {
        let m = 0.5 * (lo + hi);
        if fastest(m) < peak {
            lo = m;
        } else {
            hi = m;
        }
    }
    0.5 * (lo + hi)
}

/// Weight of the perigee heating at t: exp(−((r − r_p)/w)²), w = `ALBEDO_WIDTH_RE`.
pub fn albedo_weight(orbit: &Orbit, t: i64) -> f64 {
    let ea = orbit::ecc_anomaly(orbit.mean_anomaly(t), orbit.e);
    let r = orbit.a_km * (1.0 - orbit.e * ea.cos());
    let rp = orbit.a_km * (1.0 - orbit.e);
    let x = (r - rp) / (ALBEDO_WIDTH_RE * RE_KM);
    (-x * x).exp()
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
        shade: Shade,
        from: i64,
        to: i64,
    ) -> Self {
        let step = (GRID_S * 1e9) as i64;
        let n = ((to - from) / step + 2) as usize;
        let m_at = |t: i64| orbit.mean_anomaly(t);
        let alb_on = sensor.albedo_degc != 0.0 || electronics.albedo_degc != 0.0;
        let alb_at = |t: i64| if alb_on { albedo_weight(orbit, t) } else { 0.0 };
        let spans = shade.spans();
        // ν for a step starting at t: with the sharp umbra the value at the step's
        // middle for the whole step (edges split the steps); with the cone ν at
        // every RK4 stage.
        let cone = matches!(shade, Shade::Cone(_));
        let nu_at = |t: i64| {
            if cone {
                shade.illumination(orbit, t)
            } else {
                f64::NAN
            }
        };
        let deriv = |t: i64, y: &[f64; 4], nu_sharp: f64| -> [f64; 4] {
            let m = m_at(t);
            let nu = if cone { nu_at(t) } else { nu_sharp };
            let alb = alb_at(t);
            let dt = (sensor.t_eq(m, nu, alb) - y[0]) / sensor.tau_s;
            let dte = (electronics.t_eq(m, nu, alb) - y[1]) / electronics.tau_s;
            [
                dt,
                dte,
                (hyst[0].drive(y[0], dt) - y[2]) / hyst[0].tau_s,
                (hyst[1].drive(y[0], dt) - y[3]) / hyst[1].tau_s,
            ]
        };
        let rk4 = |t: i64, y: [f64; 4], h_ns: i64, nu: f64| -> [f64; 4] {
            let h = h_ns as f64 * 1e-9;
            let mid = t + h_ns / 2;
            let k1 = deriv(t, &y, nu);
            let y2: [f64; 4] = std::array::from_fn(|i| y[i] + 0.5 * h * k1[i]);
            let k2 = deriv(mid, &y2, nu);
            let y3: [f64; 4] = std::array::from_fn(|i| y[i] + 0.5 * h * k2[i]);
            let k3 = deriv(mid, &y3, nu);
            let y4: [f64; 4] = std::array::from_fn(|i| y[i] + h * k3[i]);
            let k4 = deriv(t + h_ns, &y4, nu);
            std::array::from_fn(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
        };
        let nu0 = shade.illumination(orbit, from);
        let (m0, a0) = (m_at(from), alb_at(from));
        let mut y = [
            sensor.t_eq(m0, nu0, a0),
            electronics.t_eq(m0, nu0, a0),
            0.0,
            0.0,
        ];
        let all_edges = shade.edges();
        let mut temp = Vec::with_capacity(n);
        let mut temp_e = Vec::with_capacity(n);
        let mut h = Vec::with_capacity(n);
        for k in 0..n {
            temp.push(y[0]);
            temp_e.push(y[1]);
            h.push([y[2], y[3]]);
            let a = from + k as i64 * step;
            let b = a + step;
            // Split the step at shadow edges inside (a, b).
            let i0 = all_edges.partition_point(|&e| e <= a);
            let mut edges: Vec<i64> = all_edges[i0..]
                .iter()
                .copied()
                .take_while(|&e| e < b)
                .collect();
            let mut t = a;
            edges.push(b);
            for &x in &edges {
                let nu = if cone {
                    f64::NAN
                } else if in_intervals(&spans, t + (x - t) / 2) {
                    0.0
                } else {
                    1.0
                };
                y = rk4(t, y, x - t, nu);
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
            shade,
            spans,
        }
    }

    /// Intervals of any shadow (ν < 1).
    pub fn shadow_spans(&self) -> &[(i64, i64)] {
        &self.spans
    }

    /// The sensor temperature at `t`, as `at(t).temp` without the rest.
    pub fn temp(&self, t: i64) -> f64 {
        let x = (t - self.t0) as f64 * 1e-9 / GRID_S;
        let k = (x.floor().max(0.0) as usize).min(self.temp.len() - 2);
        let f = (x - k as f64).clamp(0.0, 1.0);
        self.temp[k] + f * (self.temp[k + 1] - self.temp[k])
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
        let eclipse = in_intervals(&self.spans, t);
        let m = self.orbit.mean_anomaly(t);
        let nu = if eclipse {
            self.shade.illumination(&self.orbit, t)
        } else {
            1.0
        };
        let alb = if self.sensor.albedo_degc != 0.0 {
            albedo_weight(&self.orbit, t)
        } else {
            0.0
        };
        let dtemp_dt = (self.sensor.t_eq(m, nu, alb) - temp) / self.sensor.tau_s;
        ThermalAt {
            temp,
            dtemp_dt,
            temp_e,
            h,
            eclipse,
        }
    }
}
