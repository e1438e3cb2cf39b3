//! Deterministic synthetic spinning-magnetometer data for tests and benchmarks.
//!
//! Despun field (DMPA) = constant + slow sinusoidal trend + red noise (AR(1) per
//! component, specified by its amplitude spectral density at the spin frequency);
//! rotated into the spinning OMB frame with `ψ = φ + α`; plus a constant residual
//! offset `d` in OMB x/y and white sensor noise.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Parameters of one synthetic stretch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SynthConfig {
    /// Sample rate, Hz (default 16).
    pub sample_rate_hz: f64,
    /// Duration of the sample stretch, s (default 900).
    pub duration_s: f64,
    /// Time of the first sample, s (default 0).
    pub start_s: f64,
    /// Spin period at the start, s (default 20).
    pub spin_period_s: f64,
    /// Relative change of the spin period over the duration (default 2e-4).
    pub spin_drift: f64,
    /// Sensor-1 azimuth α in DMPA, degrees (default 0).
    pub sensor1_azimuth_deg: f64,
    /// |B| of the constant field, nT (default 50).
    pub b_magnitude_nt: f64,
    /// Elevation of the constant field above the spin plane, degrees (default 30).
    pub b_elevation_deg: f64,
    /// Azimuth of the constant field in DMPA, degrees (default 0).
    pub b_azimuth_deg: f64,
    /// Red-noise ASD at the spin frequency, per component, nT/√Hz (default 0.03).
    pub red_asd_nt: f64,
    /// Corner frequency of the AR(1) red noise, Hz (default 0.002).
    pub red_corner_hz: f64,
    /// White sensor noise ASD per OMB axis, nT/√Hz (default 0.005).
    pub white_asd_nt: f64,
    /// Amplitude of the slow sinusoidal trend per DMPA component, nT (default 2).
    pub trend_amplitude_nt: f64,
    /// Period of the slow trend, s (default 3600).
    pub trend_period_s: f64,
    /// True residual offset `d` in OMB x/y, nT (default (1.0, −0.5)).
    pub offset_nt: [f64; 2],
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            sample_rate_hz: 16.0,
            duration_s: 900.0,
            start_s: 0.0,
            spin_period_s: 20.0,
            spin_drift: 2e-4,
            sensor1_azimuth_deg: 0.0,
            b_magnitude_nt: 50.0,
            b_elevation_deg: 30.0,
            b_azimuth_deg: 0.0,
            red_asd_nt: 0.03,
            red_corner_hz: 0.002,
            white_asd_nt: 0.005,
            trend_amplitude_nt: 2.0,
            trend_period_s: 3600.0,
            offset_nt: [1.0, -0.5],
        }
    }
}

/// A generated stretch.
#[derive(Debug, Clone)]
pub struct SynthData {
    /// Sample times, s.
    pub times: Vec<f64>,
    /// Field in OMB as the prior calibration would give it, nT.
    pub b_omb: Vec<[f64; 3]>,
    /// True despun field, nT.
    pub b_dmpa: Vec<[f64; 3]>,
    /// All sun-pulse times generated (some before the first / after the last sample).
    pub sun_pulses: Vec<f64>,
    /// Sun pulses inside the sample stretch: the whole spins of the stretch.
    pub spin_boundaries: Vec<f64>,
    /// The true `d`, nT.
    pub offset_nt: [f64; 2],
}

/// Generate a stretch with the given random number generator.
pub fn generate<R: Rng + ?Sized>(cfg: &SynthConfig, rng: &mut R) -> SynthData {
    let fs = cfg.sample_rate_hz;
    let n = (cfg.duration_s * fs).round().max(0.0) as usize;
    let t0 = cfg.start_s;
    let t_end = t0 + n as f64 / fs;
    // sun pulses: spin period constant within a spin, drifting linearly between spins
    let mut sun = Vec::new();
    let mut p = t0 - rng.gen::<f64>() * cfg.spin_period_s;
    while p < t_end + 2.0 * cfg.spin_period_s {
        sun.push(p);
        p += cfg.spin_period_s * (1.0 + cfg.spin_drift * (p - t0) / cfg.duration_s.max(1.0));
    }
    let spin_boundaries: Vec<f64> = sun
        .iter()
        .copied()
        .filter(|&s| s >= t0 && s <= t_end - 1.0 / fs)
        .collect();

    let (el, az) = (
        cfg.b_elevation_deg.to_radians(),
        cfg.b_azimuth_deg.to_radians(),
    );
    let b0 = [
        cfg.b_magnitude_nt * el.cos() * az.cos(),
        cfg.b_magnitude_nt * el.cos() * az.sin(),
        cfg.b_magnitude_nt * el.sin(),
    ];
    let trend_phase: [f64; 3] = [
        2.0 * PI * rng.gen::<f64>(),
        2.0 * PI * rng.gen::<f64>(),
        2.0 * PI * rng.gen::<f64>(),
    ];
    // AR(1) red noise scaled to the requested ASD at the spin frequency
    let rho = (-2.0 * PI * cfg.red_corner_hz / fs).exp();
    let w_s = 2.0 * PI / (cfg.spin_period_s * fs);
    let resp = ((1.0 - rho * w_s.cos()).powi(2) + (rho * w_s.sin()).powi(2)).sqrt();
    let sig_e = cfg.red_asd_nt * (fs / 2.0).sqrt() * resp;
    let sig_w = cfg.white_asd_nt * (fs / 2.0).sqrt();
    let mut red = [0.0; 3];
    let stat = sig_e / (1.0 - rho * rho).sqrt();
    for r in red.iter_mut() {
        let z: f64 = StandardNormal.sample(rng);
        *r = stat * z;
    }
    let alpha = cfg.sensor1_azimuth_deg.to_radians();
    let mut times = Vec::with_capacity(n);
    let mut b_omb = Vec::with_capacity(n);
    let mut b_dmpa = Vec::with_capacity(n);
    let mut k = 0usize;
    for i in 0..n {
        let t = t0 + i as f64 / fs;
        while k + 2 < sun.len() && t >= sun[k + 1] {
            k += 1;
        }
        let phi = 2.0 * PI * (t - sun[k]) / (sun[k + 1] - sun[k]);
        let mut b = [0.0; 3];
        for c in 0..3 {
            let trend = cfg.trend_amplitude_nt
                * (2.0 * PI * (t - t0) / cfg.trend_period_s + trend_phase[c]).sin();
            b[c] = b0[c] + trend + red[c];
            let z: f64 = StandardNormal.sample(rng);
            red[c] = rho * red[c] + sig_e * z;
        }
        let psi = phi + alpha;
        let (s, c) = psi.sin_cos();
        let nx: f64 = StandardNormal.sample(rng);
        let ny: f64 = StandardNormal.sample(rng);
        let nz: f64 = StandardNormal.sample(rng);
        b_omb.push([
            c * b[0] + s * b[1] + cfg.offset_nt[0] + sig_w * nx,
            -s * b[0] + c * b[1] + cfg.offset_nt[1] + sig_w * ny,
            b[2] + sig_w * nz,
        ]);
        b_dmpa.push(b);
        times.push(t);
    }
    SynthData {
        times,
        b_omb,
        b_dmpa,
        sun_pulses: sun,
        spin_boundaries,
        offset_nt: cfg.offset_nt,
    }
}
