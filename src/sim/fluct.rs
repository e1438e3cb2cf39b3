//! Field fluctuations: sums of Ornstein–Uhlenbeck (continuous AR(1)) processes,
//! advanced exactly over each sample spacing, so the series is continuous in time
//! across rate changes, gaps and day boundaries. The one-sided PSD of one process is
//! S(f) = 4σ²τ / (1 + (2πfτ)²).
//!
//! * quiet: isotropic, τ = 3600, 600, 100, 10 s with σ = 1.5, 0.5, 0.12, 0.02 nT;
//! * active periods: compressional (along the background field), τ = 8 s, σ = 2.5 nT,
//!   and transverse, τ = 40 s, σ = 1.5 nT, times the period's envelope;
//! * magnetosheath: isotropic, τ = 20 s σ = 6 nT and τ = 3 s σ = 2 nT, times the
//!   sheath weight.

use super::geo::{self, V3};
use super::rng::{self, tag};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

pub const QUIET: [(f64, f64); 4] = [(3600.0, 1.5), (600.0, 0.5), (100.0, 0.12), (10.0, 0.02)];
pub const ACTIVE_COMPRESSIONAL: (f64, f64) = (8.0, 2.5);
pub const ACTIVE_TRANSVERSE: (f64, f64) = (40.0, 1.5);
pub const SHEATH: [(f64, f64); 2] = [(20.0, 6.0), (3.0, 2.0)];
/// Ramp of an active period's envelope at each end, s.
pub const ACTIVE_RAMP_S: f64 = 300.0;

/// One-sided PSD (nT²/Hz) of an OU process at frequency f.
pub fn ou_psd(tau: f64, sigma: f64, f: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * f * tau;
    4.0 * sigma * sigma * tau / (1.0 + w * w)
}

/// Quiet-time PSD per component at f (nT²/Hz).
pub fn quiet_psd(f: f64) -> f64 {
    QUIET.iter().map(|&(t, s)| ou_psd(t, s, f)).sum()
}

#[derive(Clone, Debug)]
struct Ou {
    tau: f64,
    sigma: f64,
    x: f64,
}

#[derive(Clone, Debug)]
pub struct FluctState {
    rng: ChaCha8Rng,
    procs: Vec<Ou>,
    last_t: Option<i64>,
    /// Cache of (dt, a_k, b_k) per process for the last spacing.
    coef_dt: i64,
    coef: Vec<(f64, f64)>,
}

/// Number of processes: quiet 4×3, active 1 + 3, sheath 2×3.
const N_PROC: usize = 12 + 4 + 6;

impl FluctState {
    pub fn new(seed: u64, sc: u8) -> Self {
        let mut procs = Vec::with_capacity(N_PROC);
        for &(tau, sigma) in &QUIET {
            for _ in 0..3 {
                procs.push(Ou { tau, sigma, x: 0.0 });
            }
        }
        procs.push(Ou {
            tau: ACTIVE_COMPRESSIONAL.0,
            sigma: ACTIVE_COMPRESSIONAL.1,
            x: 0.0,
        });
        for _ in 0..3 {
            procs.push(Ou {
                tau: ACTIVE_TRANSVERSE.0,
                sigma: ACTIVE_TRANSVERSE.1,
                x: 0.0,
            });
        }
        for &(tau, sigma) in &SHEATH {
            for _ in 0..3 {
                procs.push(Ou { tau, sigma, x: 0.0 });
            }
        }
        let mut rng = rng::stream(seed, &[tag::FLUCT, sc as u64]);
        for p in &mut procs {
            let n: f64 = rng.sample(StandardNormal);
            p.x = p.sigma * n;
        }
        FluctState {
            rng,
            procs,
            last_t: None,
            coef_dt: -1,
            coef: Vec::new(),
        }
    }

    /// Advance to sample time `t` (strictly after the previous one) and return the
    /// fluctuation (GSE, nT) for the background field `b`, sheath weight `sheath` and
    /// active envelope `active`.
    pub fn next(&mut self, t: i64, b: V3, sheath: f64, active: f64) -> V3 {
        if let Some(t0) = self.last_t {
            let dt = t - t0;
            if dt != self.coef_dt {
                let dts = dt as f64 * 1e-9;
                self.coef = self
                    .procs
                    .iter()
                    .map(|p| {
                        let a = (-dts / p.tau).exp();
                        (a, p.sigma * (1.0 - a * a).max(0.0).sqrt())
                    })
                    .collect();
                self.coef_dt = dt;
            }
            for (p, &(a, s)) in self.procs.iter_mut().zip(&self.coef) {
                let n: f64 = self.rng.sample(StandardNormal);
                p.x = a * p.x + s * n;
            }
        }
        self.last_t = Some(t);
        let x = |i: usize| self.procs[i].x;
        let mut d = [0.0; 3];
        for (k, dk) in d.iter_mut().enumerate() {
            *dk = x(k) + x(3 + k) + x(6 + k) + x(9 + k);
        }
        if active > 0.0 {
            let bh = geo::unit(b);
            let c = x(12) * active;
            for (k, dk) in d.iter_mut().enumerate() {
                *dk += c * bh[k] + active * x(13 + k);
            }
        }
        if sheath > 0.0 {
            for (k, dk) in d.iter_mut().enumerate() {
                *dk += sheath * (x(16 + k) + x(19 + k));
            }
        }
        d
    }
}

/// An interval of enhanced activity (substorm/ULF activity) with a smooth envelope.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct ActivePeriod {
    pub start_tt2000: i64,
    pub end_tt2000: i64,
    /// Envelope scale (multiplies the active-time σ).
    pub intensity: f64,
}

impl ActivePeriod {
    /// Envelope at t: raised-cosine ramps of `ACTIVE_RAMP_S` inside [start, end].
    pub fn envelope(&self, t: i64) -> f64 {
        if t < self.start_tt2000 || t > self.end_tt2000 {
            return 0.0;
        }
        let ramp = ACTIVE_RAMP_S
            .min(0.5 * (self.end_tt2000 - self.start_tt2000) as f64 * 1e-9)
            .max(1.0);
        let a = (t - self.start_tt2000) as f64 * 1e-9 / ramp;
        let b = (self.end_tt2000 - t) as f64 * 1e-9 / ramp;
        let w = a.min(b).min(1.0);
        self.intensity * 0.5 * (1.0 - (std::f64::consts::PI * w).cos())
    }
}

/// Active periods starting in the days `first_day..last_day` (day index relative to the
/// start date, day 0 at `t_day0`), each day its own stream: 0, 1 or 2 periods a day
/// (probabilities 0.3, 0.45, 0.25), start uniform in the day, duration log-uniform in
/// [20 min, 4 h], intensity in [0.7, 1.5].
pub fn active_periods(seed: u64, t_day0: i64, first_day: i64, last_day: i64) -> Vec<ActivePeriod> {
    let mut out = Vec::new();
    for d in first_day..last_day {
        let mut r = rng::stream(seed, &[tag::ACTIVE, d as u64]);
        let u: f64 = r.gen();
        let n = if u < 0.3 {
            0
        } else if u < 0.75 {
            1
        } else {
            2
        };
        for _ in 0..n {
            let start = t_day0 + ((d as f64 + r.gen::<f64>()) * geo::DAY_S * 1e9) as i64;
            let dur = rng::log_uniform(&mut r, 1200.0, 14_400.0);
            out.push(ActivePeriod {
                start_tt2000: start,
                end_tt2000: start + (dur * 1e9) as i64,
                intensity: rng::uniform(&mut r, 0.7, 1.5),
            });
        }
    }
    out.sort_by_key(|p| p.start_tt2000);
    out
}

/// A narrow-band compressional wave packet (Pc3–Pc4): δB = A·w(t)·cos(2πf(t − t_c) + φ)
/// along the background field, w a Hann window over [t_c − D/2, t_c + D/2].
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct WavePacket {
    pub centre_tt2000: i64,
    pub duration_s: f64,
    pub freq_hz: f64,
    pub amp_nt: f64,
    pub phase: f64,
}

impl WavePacket {
    pub fn start(&self) -> i64 {
        self.centre_tt2000 - (self.duration_s * 0.5e9) as i64
    }
    pub fn end(&self) -> i64 {
        self.centre_tt2000 + (self.duration_s * 0.5e9) as i64
    }
    /// The compressional amplitude at t, nT.
    pub fn at(&self, t: i64) -> f64 {
        let s = (t - self.centre_tt2000) as f64 * 1e-9;
        let x = s / self.duration_s;
        if x.abs() >= 0.5 {
            return 0.0;
        }
        let w = 0.5 * (1.0 + (2.0 * std::f64::consts::PI * x).cos());
        self.amp_nt * w * (2.0 * std::f64::consts::PI * self.freq_hz * s + self.phase).cos()
    }
}

/// Probability that a packet's frequency lies within ±5 mHz of the 50 mHz spin line.
pub const WAVE_NEAR_SPIN_PROB: f64 = 0.4;

/// Wave packets around the active periods (Pc3–Pc4 occur during and after activity):
/// 1–3 per period, centred from 1 h before its start to 2 h after its end, lasting
/// 15–90 min (log-uniform), amplitude 0.05–0.6 nT (log-uniform), frequency within
/// 45–55 mHz with probability `WAVE_NEAR_SPIN_PROB`, else log-uniform in 10–80 mHz.
/// Each period draws from its own stream (keyed by its start), so the packets are
/// shared by the four spacecraft and do not depend on the run length.
pub fn wave_packets(seed: u64, actives: &[ActivePeriod]) -> Vec<WavePacket> {
    let mut out = Vec::new();
    for a in actives {
        let mut r = rng::stream(seed, &[tag::WAVES, a.start_tt2000 as u64]);
        let n = r.gen_range(1..4);
        for _ in 0..n {
            let span = (a.end_tt2000 - a.start_tt2000) as f64 * 1e-9 + 3.0 * 3600.0;
            let c = a.start_tt2000 - 3_600_000_000_000 + (r.gen::<f64>() * span * 1e9) as i64;
            let freq = if r.gen::<f64>() < WAVE_NEAR_SPIN_PROB {
                rng::uniform(&mut r, 0.045, 0.055)
            } else {
                rng::log_uniform(&mut r, 0.010, 0.080)
            };
            out.push(WavePacket {
                centre_tt2000: c,
                duration_s: rng::log_uniform(&mut r, 900.0, 5400.0),
                freq_hz: freq,
                amp_nt: rng::log_uniform(&mut r, 0.05, 0.6),
                phase: rng::uniform(&mut r, 0.0, 2.0 * std::f64::consts::PI),
            });
        }
    }
    out.sort_by_key(|w| w.centre_tt2000);
    out
}
