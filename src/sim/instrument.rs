//! The per-instrument truth: sensor-model parameters of both ranges, the offset model
//! (adiabatic branch, eclipse branch, ageing, jumps), thermal parameters, noise,
//! quantisation and ranging, and the prior calibration derived from them.

use super::drift::ParamDrift;
use super::rng::{self, tag};
use super::thermal::{HystParams, ThermalParams};
use crate::sensor::CalParams;
use crate::types::{Instrument, Spacecraft};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Sensor noise, nT/√Hz (white; σ per sample = ASD·√(fs/2)).
pub const NOISE_ASD_AFG: f64 = 0.006;
pub const NOISE_ASD_DFG: f64 = 0.004;
/// ADC quantisation step per range, nT (powers of two, exact in float32).
pub const LSB_LOW: f64 = 1.0 / 256.0;
pub const LSB_HIGH: f64 = 1.0 / 8.0;
/// Housekeeping quantisation (°C) and noise σ (°C).
pub const HK_STEP_DEGC: f64 = 0.1;
pub const HK_NOISE_DEGC: f64 = 0.04;
/// Eclipse-branch drive: cooling rates (°C/s) where it starts and where it is 1.
pub const HYST_RATE0: f64 = 3.5e-4;
pub const HYST_RATE1: f64 = 2.0e-3;
/// The nominal 1x temperature span over which an adiabatic curve varies by its
/// `variation_nt`, °C (centred `T_CENTER_BELOW_SUN` below the sunlit mean).
pub const T_SPAN_DEGC: f64 = 26.0;
pub const T_CENTER_BELOW_SUN: f64 = 9.0;
pub const WEEK_S: f64 = 7.0 * 86_400.0;

pub fn noise_asd(inst: Instrument) -> f64 {
    match inst {
        Instrument::Afg => NOISE_ASD_AFG,
        Instrument::Dfg => NOISE_ASD_DFG,
    }
}

/// Per-sample noise σ (nT) at a sample rate fs (S/s): white noise of one-sided PSD
/// ASD² has variance ASD²·fs/2.
pub fn noise_sigma(inst: Instrument, fs: f64) -> f64 {
    noise_asd(inst) * (0.5 * fs).sqrt()
}

/// α (sensor1_azimuth_deg), fixed per spacecraft and instrument.
pub fn sensor1_azimuth_deg(sc: Spacecraft, inst: Instrument) -> f64 {
    let k = (sc.number() - 1) as usize;
    match inst {
        Instrument::Afg => [-29.25, -31.5, -30.75, -28.5][k],
        Instrument::Dfg => [150.5, 148.25, 151.75, 149.0][k],
    }
}

/// Adiabatic offset curve of one spin-plane sensor, x = (T − t_center)/t_span:
/// o^A(T, t) = base + shape(T)·(1 + age_scale·w) + age_drift·w, w = weeks since the
/// reference, shape = amp·(c1 x + c2 x² + c3 tanh((x − x0)/width)).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct SensorOffsetModel {
    pub axis: u8,
    pub base_nt: f64,
    pub amp_nt: f64,
    pub c1: f64,
    pub c2: f64,
    pub c3: f64,
    pub x0: f64,
    pub width: f64,
    pub t_center_degc: f64,
    pub t_span_degc: f64,
    /// Variation (max − min) of the shape over t_center ± t_span/2, nT.
    pub variation_nt: f64,
    pub age_scale_per_week: f64,
    pub age_drift_nt_per_week: f64,
    pub hysteresis: HystParams,
}

impl SensorOffsetModel {
    pub fn shape(&self, temp: f64) -> f64 {
        let x = (temp - self.t_center_degc) / self.t_span_degc;
        self.amp_nt
            * (self.c1 * x + self.c2 * x * x + self.c3 * ((x - self.x0) / self.width).tanh())
    }
    /// The adiabatic branch at temperature `temp`, `weeks` after the reference.
    pub fn adiabatic(&self, temp: f64, weeks: f64) -> f64 {
        self.base_nt
            + self.shape(temp) * (1.0 + self.age_scale_per_week * weeks)
            + self.age_drift_nt_per_week * weeks
    }
}

/// The offset model of one instrument. Low range: O1, O2 = adiabatic + h(t) + the sum
/// of the jumps up to t; O3 constant. High range: base + drift·days, O3 constant.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OffsetModel {
    /// TT2000 origin of the ageing and drifts (the run start).
    pub reference_tt2000: i64,
    pub low: [SensorOffsetModel; 2],
    pub o3_low_nt: f64,
    pub high_base_nt: [f64; 3],
    pub high_drift_nt_per_day: [f64; 2],
}

impl OffsetModel {
    pub fn weeks(&self, t: i64) -> f64 {
        (t - self.reference_tt2000) as f64 * 1e-9 / WEEK_S
    }
    pub fn high(&self, t: i64) -> [f64; 3] {
        let d = (t - self.reference_tt2000) as f64 * 1e-9 / 86_400.0;
        [
            self.high_base_nt[0] + self.high_drift_nt_per_day[0] * d,
            self.high_base_nt[1] + self.high_drift_nt_per_day[1] * d,
            self.high_base_nt[2],
        ]
    }
    /// The adiabatic low-range O1, O2 at (T, t), without h and jumps.
    pub fn low_adiabatic(&self, temp: f64, t: i64) -> [f64; 2] {
        let w = self.weeks(t);
        [
            self.low[0].adiabatic(temp, w),
            self.low[1].adiabatic(temp, w),
        ]
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JumpCause {
    Perigee,
    Manoeuvre,
}

/// A discrete low-range offset jump.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Jump {
    pub tt2000: i64,
    pub d_o: [f64; 2],
    pub cause: JumpCause,
    pub orbit: i64,
}

/// A jump of magnitude U(0.1, 0.2) nT in a uniformly random spin-plane direction.
pub fn draw_jump(r: &mut rand_chacha::ChaCha8Rng) -> [f64; 2] {
    let m = rng::uniform(r, 0.1, 0.2);
    let a = rng::uniform(r, 0.0, 2.0 * PI);
    [m * a.cos(), m * a.sin()]
}

/// Cumulative jumps for fast lookup.
pub struct JumpTable {
    times: Vec<i64>,
    cum: Vec<[f64; 2]>,
}

impl JumpTable {
    pub fn new(jumps: &[Jump]) -> Self {
        let mut j: Vec<Jump> = jumps.to_vec();
        j.sort_by_key(|x| x.tt2000);
        let mut cum = Vec::with_capacity(j.len());
        let mut s = [0.0, 0.0];
        for x in &j {
            s[0] += x.d_o[0];
            s[1] += x.d_o[1];
            cum.push(s);
        }
        JumpTable {
            times: j.iter().map(|x| x.tt2000).collect(),
            cum,
        }
    }
    /// Sum of the jumps at or before t.
    pub fn at(&self, t: i64) -> [f64; 2] {
        let i = self.times.partition_point(|&x| x <= t);
        if i == 0 {
            [0.0, 0.0]
        } else {
            self.cum[i - 1]
        }
    }
}

/// Everything fixed about one instrument.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct InstModel {
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    pub sensor1_azimuth_deg: f64,
    /// True sensor-model parameters per range; `o` holds the offsets at the reference
    /// time and temperature (the time-varying truth is in `offsets`).
    pub cal_low: CalParams,
    pub cal_high: CalParams,
    pub offsets: OffsetModel,
    pub thermal_sensor: ThermalParams,
    pub thermal_electronics: ThermalParams,
    pub noise_asd_nt: f64,
    pub lsb_low_nt: f64,
    pub lsb_high_nt: f64,
    /// Range switching on |B|: to high above `range_up_nt`, back to low below `range_down_nt`.
    pub range_up_nt: f64,
    pub range_down_nt: f64,
    /// HK sampling: cadence and the fixed sub-cadence offset, s.
    pub hk_cadence_s: f64,
    pub hk_offset_s: f64,
    /// Prior O1, O2 per range (true value at the reference plus an error of 0.1–0.5 nT).
    pub prior_o_low: [f64; 2],
    pub prior_o_high: [f64; 2],
    /// The prior's non-offset parameters per range where they differ from the truth
    /// (hard realism `prior_errors`); None: the prior carries the true ones.
    #[serde(default)]
    pub prior_cal_low: Option<CalParams>,
    #[serde(default)]
    pub prior_cal_high: Option<CalParams>,
    /// How `cal_low`/`cal_high` move with temperature and time (hard realism
    /// `param_drift`); None: they are constant. Not written when None, so older runs'
    /// events files keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub param_drift: Option<ParamDrift>,
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

fn cal_params(r: &mut rand_chacha::ChaCha8Rng) -> CalParams {
    let mut u = |a: f64| round6(rng::uniform(r, -a, a));
    CalParams {
        g: [1.0 + u(0.018), 1.0 + u(0.018), 1.0 + u(0.018)],
        dtheta: [u(0.45), u(0.45)],
        dphi: [u(0.45), u(0.45)],
        u3: [u(0.009), u(0.009)],
        o: [0.0; 3],
    }
}

impl InstModel {
    pub fn generate(seed: u64, sc: Spacecraft, inst: Instrument, t_ref: i64) -> Self {
        let ii = match inst {
            Instrument::Afg => 0u64,
            Instrument::Dfg => 1,
        };
        let mut r = rng::stream(seed, &[tag::INSTRUMENT, sc.number() as u64, ii]);
        let mut cal_low = cal_params(&mut r);
        let mut cal_high = cal_params(&mut r);
        // Thermal parameters.
        let t_sun = match inst {
            Instrument::Afg => 21.0,
            Instrument::Dfg => 17.0,
        } + rng::uniform(&mut r, -3.0, 3.0);
        let thermal_sensor = ThermalParams {
            t_sun,
            a1: rng::uniform(&mut r, 4.0, 4.8),
            ph1: rng::uniform(&mut r, 0.0, 2.0 * PI),
            a2: rng::uniform(&mut r, 0.7, 1.1),
            ph2: rng::uniform(&mut r, 0.0, 2.0 * PI),
            delta_eclipse: rng::uniform(&mut r, 48.0, 52.0),
            tau_s: rng::uniform(&mut r, 19_000.0, 23_000.0),
            albedo_degc: 0.0,
        };
        let thermal_electronics = ThermalParams {
            t_sun: 26.0 + rng::uniform(&mut r, -3.0, 3.0),
            a1: rng::uniform(&mut r, 0.8, 1.4),
            ph1: rng::uniform(&mut r, 0.0, 2.0 * PI),
            a2: rng::uniform(&mut r, 0.1, 0.3),
            ph2: rng::uniform(&mut r, 0.0, 2.0 * PI),
            delta_eclipse: rng::uniform(&mut r, 6.0, 9.0),
            tau_s: rng::uniform(&mut r, 6_000.0, 9_000.0),
            albedo_degc: 0.0,
        };
        let tc = t_sun - T_CENTER_BELOW_SUN;
        let sensor = |axis: u8, r: &mut rand_chacha::ChaCha8Rng| {
            let mut m = SensorOffsetModel {
                axis,
                base_nt: rng::uniform(r, -4.0, 4.0),
                amp_nt: 1.0,
                c1: rng::uniform(r, -1.0, 1.0),
                c2: rng::uniform(r, -1.0, 1.0),
                c3: rng::sign(r) * rng::uniform(r, 0.3, 1.0),
                x0: rng::uniform(r, -0.3, 0.3),
                width: rng::uniform(r, 0.12, 0.4),
                t_center_degc: tc,
                t_span_degc: T_SPAN_DEGC,
                variation_nt: rng::uniform(r, 0.2, 0.8),
                age_scale_per_week: rng::uniform(r, -0.03, 0.03),
                age_drift_nt_per_week: rng::uniform(r, -0.04, 0.04),
                hysteresis: HystParams {
                    k0_nt: rng::sign(r) * rng::uniform(r, 0.45, 1.1),
                    k1_nt: rng::uniform(r, -0.15, 0.15),
                    t_center_degc: tc,
                    tau_s: rng::uniform(r, 1_800.0, 4_800.0),
                    rate0: HYST_RATE0,
                    rate1: HYST_RATE1,
                },
            };
            // Normalise the shape so that its variation over the span is `variation_nt`.
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in 0..=200 {
                let temp = tc + T_SPAN_DEGC * (i as f64 / 200.0 - 0.5);
                let v = m.shape(temp);
                lo = lo.min(v);
                hi = hi.max(v);
            }
            m.amp_nt = m.variation_nt / (hi - lo).max(1e-9);
            m
        };
        let low = [sensor(1, &mut r), sensor(2, &mut r)];
        let o3_low = round6(rng::uniform(&mut r, -4.0, 4.0));
        let high_base = [
            round6(rng::uniform(&mut r, -12.0, 12.0)),
            round6(rng::uniform(&mut r, -12.0, 12.0)),
            round6(rng::uniform(&mut r, -12.0, 12.0)),
        ];
        let high_drift = [
            rng::uniform(&mut r, -0.05, 0.05),
            rng::uniform(&mut r, -0.05, 0.05),
        ];
        let offsets = OffsetModel {
            reference_tt2000: t_ref,
            low,
            o3_low_nt: o3_low,
            high_base_nt: high_base,
            high_drift_nt_per_day: high_drift,
        };
        // Prior: the truth at the reference (sunlit mean temperature) plus an error.
        let err = |r: &mut rand_chacha::ChaCha8Rng| {
            let m = rng::uniform(r, 0.1, 0.5);
            let a = rng::uniform(r, 0.0, 2.0 * PI);
            [m * a.cos(), m * a.sin()]
        };
        let o_ref = offsets.low_adiabatic(t_sun, t_ref);
        let e = err(&mut r);
        let prior_o_low = [round6(o_ref[0] + e[0]), round6(o_ref[1] + e[1])];
        let e = err(&mut r);
        let prior_o_high = [round6(high_base[0] + e[0]), round6(high_base[1] + e[1])];
        cal_low.o = [o_ref[0], o_ref[1], o3_low];
        cal_high.o = high_base;
        let (up, down) = match inst {
            Instrument::Afg => (480.0, 400.0),
            Instrument::Dfg => (470.0, 390.0),
        };
        let hk_offset_s = match inst {
            Instrument::Afg => 0.25,
            Instrument::Dfg => 0.75,
        } + 0.01 * sc.number() as f64;
        let _ = r.gen::<u32>();
        InstModel {
            spacecraft: sc,
            instrument: inst,
            sensor1_azimuth_deg: sensor1_azimuth_deg(sc, inst),
            cal_low,
            cal_high,
            offsets,
            thermal_sensor,
            thermal_electronics,
            noise_asd_nt: noise_asd(inst),
            lsb_low_nt: LSB_LOW,
            lsb_high_nt: LSB_HIGH,
            range_up_nt: up,
            range_down_nt: down,
            hk_cadence_s: 10.0,
            hk_offset_s,
            prior_o_low,
            prior_o_high,
            prior_cal_low: None,
            prior_cal_high: None,
            param_drift: None,
        }
    }

    /// Gives the prior errors in its ten non-offset parameters (hard realism): gains
    /// off by 0.5–1.5·10⁻³, dTheta and dPhi by 0.01–0.05°, U3a and U3b by the sines
    /// of 0.01–0.05°, each with a random sign, from its own stream.
    pub fn perturb_prior(&mut self, seed: u64) {
        let ii = match self.instrument {
            Instrument::Afg => 0u64,
            Instrument::Dfg => 1,
        };
        let mut r = rng::stream(seed, &[tag::PRIOR_ERR, self.spacecraft.number() as u64, ii]);
        let mut draw = |p: &CalParams| {
            let mut q = *p;
            let mut e = |lo: f64, hi: f64| rng::sign(&mut r) * rng::uniform(&mut r, lo, hi);
            for g in q.g.iter_mut() {
                *g = round6(*g * (1.0 + e(0.5e-3, 1.5e-3)));
            }
            for a in q.dtheta.iter_mut().chain(q.dphi.iter_mut()) {
                *a = round6(*a + e(0.01, 0.05));
            }
            for u in q.u3.iter_mut() {
                *u = round6(*u + e(0.01, 0.05).to_radians().sin());
            }
            q
        };
        self.prior_cal_low = Some(draw(&self.cal_low));
        self.prior_cal_high = Some(draw(&self.cal_high));
    }

    /// The true sensor-model parameters of a range with the given offsets (at the
    /// reference: see `params_at` for the drifting ones).
    pub fn params(&self, high: bool, o: [f64; 3]) -> CalParams {
        let mut p = if high { self.cal_high } else { self.cal_low };
        p.o = o;
        p
    }

    /// The true parameters of a range at sensor temperature `temp` and time `t`
    /// (`params` moved by the drift where there is one), with the given offsets.
    pub fn params_at(&self, high: bool, o: [f64; 3], temp: f64, t: i64) -> CalParams {
        let p = self.params(high, o);
        match &self.param_drift {
            Some(d) => d.apply(&p, high, temp, t),
            None => p,
        }
    }

    /// The prior calibration's parameters (ten exact unless `perturb_prior` was
    /// called, O1/O2 first guesses).
    pub fn prior_params(&self, high: bool) -> CalParams {
        let mut p = self.prior_params_exact(high);
        let other = if high {
            self.prior_cal_high
        } else {
            self.prior_cal_low
        };
        if let Some(q) = other {
            p = CalParams { o: p.o, ..q };
        }
        p
    }

    fn prior_params_exact(&self, high: bool) -> CalParams {
        if high {
            self.params(
                true,
                [
                    self.prior_o_high[0],
                    self.prior_o_high[1],
                    self.offsets.high_base_nt[2],
                ],
            )
        } else {
            self.params(
                false,
                [
                    self.prior_o_low[0],
                    self.prior_o_low[1],
                    self.offsets.o3_low_nt,
                ],
            )
        }
    }
}
