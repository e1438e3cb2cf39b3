//! Synthetic offset histories with known truth, for the tests and examples of the
//! temperature model (not used by the processing chain).
//!
//! Temperature: T(t) = T_eq(t) + x(t), T_eq = 20 + a₁ sin 2πφ + a₂ cos(4πφ + 0.5) °C with
//! φ the orbit phase (default a = 1.2, 0.5 °C; |dT_eq/dt| ≤ 1.6e-4 °C/s); in an eclipse dT/dt = `cooling` exactly,
//! afterwards x relaxes as exp(−Δt/τ). Offsets: o_i(t) = A_i(T) + h_i(t) +
//! level_i(segment) + drift_i·days, h_i the first-order lag (time constant `e_tau_s`)
//! of the eclipse drive Δ_i(T) (0 outside eclipses): continuous, kinked at the edges.
//! Housekeeping: T + N(0, hk_noise) quantised to hk_quantum, every hk_dt_s. Intervals:
//! every interval_s from orbit start + interval_s/2, value = the truth's mean over the
//! interval + N(0, σ), σ ~ U(σ_min, σ_max) per axis; a fraction is flagged bad (and given a
//! gross error); `temp`/`dtdt` filled from [`super::thermal::smooth`] of the
//! housekeeping, as the pipeline does.

use super::thermal::{self, ThermalConfig};
use super::OffsetSample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const NS: i64 = 1_000_000_000;

/// Shape of the eclipse drive Δ(u), u the cooling depth in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EShape {
    /// Δ = amp · (0.8 u + 0.2 u²): grows with depth, gently curved.
    Quadratic,
    /// Δ = amp · sin(0.85 π u): a bump, largest mid-way, back to 0.45 amp at the bottom.
    Bump,
}

#[derive(Clone, Debug)]
pub struct SynthConfig {
    pub seed: u64,
    pub n_orbits: usize,
    pub period_s: f64,
    pub t0: i64,
    pub first_orbit: i64,
    /// (orbit index, duration h); the eclipse starts at a random phase in [0.40, 0.50].
    pub eclipses: Vec<(usize, f64)>,
    pub cooling: f64,
    pub tau_s: f64,
    /// (orbit index p, [dO1, dO2]): a jump at the end of orbit p.
    pub jumps: Vec<(usize, [f64; 2])>,
    pub drift_per_day: [f64; 2],
    /// Largest eclipse drive Δ_i, nT.
    pub e_amp: [f64; 2],
    /// Time constant of the lagged eclipse response, s.
    pub e_tau_s: f64,
    /// Shape of Δ_i in the cooling depth u = (21 °C − T)/16 °C ∈ [0, 1].
    pub e_shape: EShape,
    /// A factor on Δ per eclipse, in time order (missing: 1): eclipses whose
    /// responses differ beyond what T explains.
    pub e_scale: Vec<f64>,
    /// Amplitudes of the first and second orbital harmonics of T_eq, °C.
    pub sunlit_amp: [f64; 2],
    pub interval_s: f64,
    pub hk_dt_s: f64,
    pub hk_noise: f64,
    pub hk_quantum: f64,
    pub sigma: (f64, f64),
    pub bad_fraction: f64,
}

impl Default for SynthConfig {
    /// 14 orbits of 23.9 h, an eclipse season on orbits 3–8 (1–3 h), jumps after
    /// orbits 4 and 10.
    fn default() -> Self {
        SynthConfig {
            seed: 1,
            n_orbits: 14,
            period_s: 23.9 * 3600.0,
            t0: 520_000_000 * NS,
            first_orbit: 100,
            eclipses: vec![(3, 1.0), (4, 2.0), (5, 3.0), (6, 3.0), (7, 2.5), (8, 1.5)],
            cooling: -0.0015,
            tau_s: 4.0 * 3600.0,
            jumps: vec![(4, [0.15, -0.12]), (10, [-0.10, 0.18])],
            drift_per_day: [0.002, -0.001],
            e_amp: [0.5, -0.35],
            e_tau_s: 2400.0,
            e_shape: EShape::Quadratic,
            e_scale: Vec::new(),
            sunlit_amp: [1.2, 0.5],
            interval_s: 900.0,
            hk_dt_s: 10.0,
            hk_noise: 0.02,
            hk_quantum: 0.1,
            sigma: (0.005, 0.020),
            bad_fraction: 0.2,
        }
    }
}

#[derive(Clone, Debug)]
struct Eclipse {
    t0: f64,
    t1: f64,
    x0: f64,
    x1: f64,
}

/// A generated history with its truth.
#[derive(Clone, Debug)]
pub struct SynthHistory {
    pub cfg: SynthConfig,
    pub orbits: Vec<crate::types::Orbit>,
    pub hk_t: Vec<i64>,
    pub hk_temp: Vec<f32>,
    pub samples: Vec<OffsetSample>,
    eclipses: Vec<Eclipse>,
    /// The lagged response h_i on a 10-s grid from t0.
    h: Vec<[f64; 2]>,
}

/// Grid step of the synthetic eclipse response, s.
const H_STEP_S: f64 = 10.0;

impl SynthHistory {
    fn secs(&self, t: i64) -> f64 {
        (t - self.cfg.t0) as f64 / NS as f64
    }

    fn t_eq(&self, s: f64) -> (f64, f64) {
        let w = std::f64::consts::TAU / self.cfg.period_s;
        let ph = w * s;
        let [a1, a2] = self.cfg.sunlit_amp;
        (
            20.0 + a1 * ph.sin() + a2 * (2.0 * ph + 0.5).cos(),
            w * (a1 * ph.cos() - 2.0 * a2 * (2.0 * ph + 0.5).sin()),
        )
    }

    /// Excursion x, its derivative, and whether in eclipse, at s seconds.
    fn excursion(&self, s: f64) -> (f64, f64, bool) {
        let k = self.eclipses.partition_point(|e| e.t0 <= s);
        if k == 0 {
            return (0.0, 0.0, false);
        }
        let e = &self.eclipses[k - 1];
        if s < e.t1 {
            let x = e.x0 + self.cfg.cooling * (s - e.t0) - (self.t_eq(s).0 - self.t_eq(e.t0).0);
            (x, self.cfg.cooling - self.t_eq(s).1, true)
        } else {
            let x = e.x1 * (-(s - e.t1) / self.cfg.tau_s).exp();
            (x, -x / self.cfg.tau_s, false)
        }
    }

    /// True (T, dT/dt, eclipse branch) at t.
    pub fn true_temp(&self, t: i64) -> (f64, f64, bool) {
        let s = self.secs(t);
        let (te, de) = self.t_eq(s);
        let (x, dx, ecl) = self.excursion(s);
        (te + x, de + dx, ecl)
    }

    /// The ambient branch A_i(T) of the truth.
    pub fn true_a(axis: usize, temp: f64) -> f64 {
        if axis == 0 {
            0.25 + 0.5 * ((temp - 4.0) / 20.0).powi(2) + 0.05 * (temp / 3.0).sin()
        } else {
            -0.1 - 0.3 * ((temp - 14.0) / 5.0).tanh()
        }
    }

    /// The eclipse drive Δ_i(T) of the truth (its lag is the response).
    pub fn true_delta(&self, axis: usize, temp: f64) -> f64 {
        let u = ((21.0 - temp) / 16.0).clamp(0.0, 1.0);
        self.cfg.e_amp[axis]
            * match self.cfg.e_shape {
                EShape::Quadratic => 0.8 * u + 0.2 * u * u,
                EShape::Bump => (std::f64::consts::PI * 0.85 * u).sin(),
            }
    }

    /// True level (jumps + drift) at t.
    pub fn true_level(&self, axis: usize, t: i64) -> f64 {
        let mut l = self.cfg.drift_per_day[axis] * self.secs(t) / 86400.0;
        for &(p, d) in &self.cfg.jumps {
            if t >= self.orbits[p].end_tt2000_ns {
                l += d[axis];
            }
        }
        l
    }

    /// The lagged eclipse response h_i at t.
    pub fn true_response(&self, t: i64) -> [f64; 2] {
        let x = self.secs(t) / H_STEP_S;
        if x <= 0.0 || self.h.is_empty() {
            return [0.0; 2];
        }
        let k = (x.floor() as usize).min(self.h.len() - 1);
        let k1 = (k + 1).min(self.h.len() - 1);
        let f = x - k as f64;
        [
            self.h[k][0] + f * (self.h[k1][0] - self.h[k][0]),
            self.h[k][1] + f * (self.h[k1][1] - self.h[k][1]),
        ]
    }

    /// True o1, o2 at t.
    pub fn true_offset(&self, t: i64) -> [f64; 2] {
        let (temp, _, _) = self.true_temp(t);
        let h = self.true_response(t);
        let mut o = [0.0; 2];
        for (a, v) in o.iter_mut().enumerate() {
            *v = Self::true_a(a, temp) + self.true_level(a, t) + h[a];
        }
        o
    }

    /// Times of the truth's discontinuities (the jumps; o is continuous elsewhere).
    pub fn true_breaks(&self) -> Vec<i64> {
        let mut b: Vec<i64> = self
            .cfg
            .jumps
            .iter()
            .map(|&(p, _)| self.orbits[p].end_tt2000_ns)
            .collect();
        b.sort_unstable();
        b
    }

    /// Eclipse intervals [start, end) in TT2000 ns.
    pub fn eclipse_spans(&self) -> Vec<(i64, i64)> {
        self.eclipses
            .iter()
            .map(|e| {
                (
                    self.cfg.t0 + (e.t0 * 1e9) as i64,
                    self.cfg.t0 + (e.t1 * 1e9) as i64,
                )
            })
            .collect()
    }

    pub fn generate(cfg: SynthConfig) -> SynthHistory {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let p_ns = (cfg.period_s * 1e9) as i64;
        let orbits: Vec<crate::types::Orbit> = (0..cfg.n_orbits)
            .map(|k| {
                let s = cfg.t0 + k as i64 * p_ns;
                crate::types::Orbit {
                    number: cfg.first_orbit + k as i64,
                    start_tt2000_ns: s,
                    end_tt2000_ns: s + p_ns,
                }
            })
            .collect();
        let mut h = SynthHistory {
            cfg: cfg.clone(),
            orbits,
            hk_t: vec![],
            hk_temp: vec![],
            samples: vec![],
            eclipses: vec![],
            h: vec![],
        };
        let mut ecl = cfg.eclipses.clone();
        ecl.sort_by_key(|e| e.0);
        for (k, dur) in ecl {
            let t0 = (k as f64 + rng.gen_range(0.40..0.50)) * cfg.period_s;
            let x0 = h.excursion(t0).0;
            let t1 = t0 + dur * 3600.0;
            let x1 = x0 + cfg.cooling * (t1 - t0) - (h.t_eq(t1).0 - h.t_eq(t0).0);
            h.eclipses.push(Eclipse { t0, t1, x0, x1 });
        }
        let total = cfg.n_orbits as f64 * cfg.period_s;
        // The response: dh/dt = (Δ(T)·[eclipse] − h)/τ, exact for a drive linear over
        // each grid step.
        let n_h = (total / H_STEP_S) as usize + 2;
        let drive = |h: &SynthHistory, k: usize| -> [f64; 2] {
            let t = cfg.t0 + (k as f64 * H_STEP_S * 1e9) as i64;
            let (temp, _, ecl) = h.true_temp(t);
            if ecl {
                let s = h.secs(t);
                let k = h.eclipses.partition_point(|e| e.t0 <= s).saturating_sub(1);
                let f = cfg.e_scale.get(k).copied().unwrap_or(1.0);
                [f * h.true_delta(0, temp), f * h.true_delta(1, temp)]
            } else {
                [0.0; 2]
            }
        };
        let a = (-H_STEP_S / cfg.e_tau_s).exp();
        let mut hv = vec![[0.0; 2]; n_h];
        let mut u0 = drive(&h, 0);
        for k in 1..n_h {
            let u1 = drive(&h, k);
            for i in 0..2 {
                let sl = (u1[i] - u0[i]) / H_STEP_S;
                hv[k][i] =
                    a * hv[k - 1][i] + (1.0 - a) * (u0[i] - sl * cfg.e_tau_s) + sl * H_STEP_S;
            }
            u0 = u1;
        }
        h.h = hv;
        let hk_n = (total / cfg.hk_dt_s) as usize + 1;
        let noise = Normal::new(0.0, cfg.hk_noise.max(1e-12)).unwrap();
        for i in 0..hk_n {
            let t = cfg.t0 + (i as f64 * cfg.hk_dt_s * 1e9) as i64;
            let v = h.true_temp(t).0 + noise.sample(&mut rng);
            let q = if cfg.hk_quantum > 0.0 {
                (v / cfg.hk_quantum).round() * cfg.hk_quantum
            } else {
                v
            };
            h.hk_t.push(t);
            h.hk_temp.push(q as f32);
        }
        let sm = thermal::smooth(&h.hk_t, &h.hk_temp, &ThermalConfig::default())
            .expect("synthetic housekeeping is valid");
        let std = Normal::new(0.0, 1.0).unwrap();
        for o in h.orbits.clone() {
            let (orbit, start, end) = (o.number, o.start_tt2000_ns, o.end_tt2000_ns);
            let half = (cfg.interval_s * 0.5e9) as i64;
            let mut t = start + half;
            while t < end {
                // The dynamic offset is a mean over its interval.
                let mut truth = [0.0; 2];
                for i in 0..9 {
                    let x = h.true_offset(t - half + (2 * i + 1) * half / 9);
                    truth[0] += x[0] / 9.0;
                    truth[1] += x[1] / 9.0;
                }
                let mut o = [0.0; 2];
                let mut sigma = [0.0; 2];
                let good = rng.gen::<f64>() >= cfg.bad_fraction;
                for a in 0..2 {
                    sigma[a] = rng.gen_range(cfg.sigma.0..=cfg.sigma.1);
                    o[a] = truth[a] + sigma[a] * std.sample(&mut rng);
                    if !good {
                        o[a] += 0.2 * std.sample(&mut rng);
                    }
                }
                h.samples.push(OffsetSample {
                    t,
                    t_start: t - half,
                    t_end: t + half,
                    orbit,
                    o,
                    sigma,
                    temp: sm.temp_at(crate::time::Tt2000(t)),
                    dtdt: sm.dtdt_at(crate::time::Tt2000(t)),
                    good,
                    roi: false,
                    bz: f64::NAN,
                });
                t += (cfg.interval_s * 1e9) as i64;
            }
        }
        h
    }
}
