//! Hard realism `param_drift`: the true sensor's in-flight-observable non-offset
//! parameters move with the sensor temperature and slowly with time, so that a prior
//! taken at the reference differs from the sensor by more than a constant error.
//!
//! Each of six combinations x moves by k·(T_S − T_ref) + a·(sin(2πw/P + φ) − sin φ),
//! w weeks since the reference: ln(G1/G2) (G1·e^(x/2), G2·e^(−x/2), so √(G1·G2) stays),
//! dPhi1 − dPhi2 (±x/2, so the phase dPhi1 + dPhi2 stays), dTheta1, dTheta2, U3a, U3b.
//! G3, O3 and the offsets do not drift. At (t_ref, T_ref) the parameters are the
//! instrument model's `cal_low`/`cal_high`, from which the prior is derived.

use super::rng::{self, tag};
use super::DAY_NS;
use crate::sensor::CalParams;
use crate::types::{Instrument, Spacecraft};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Nominal sizes (each drawn ×U(0.5, 1.5) with a random sign): the change per °C of
/// sensor temperature and the fastest secular change per week.
pub const GAIN_RATIO_PER_DEGC: f64 = 1e-5;
pub const GAIN_RATIO_PER_WEEK: f64 = 5e-5;
pub const ANGLE_DEG_PER_DEGC: f64 = 5e-4;
pub const ANGLE_DEG_PER_WEEK: f64 = 3e-3;
/// Period range of the secular sinusoid, weeks.
pub const PERIOD_WEEKS: (f64, f64) = (4.0, 12.0);

/// The drift of one combination: `per_degc`·(T − T_ref) plus a sinusoid of amplitude
/// `secular_amp`, zero at the reference (fastest change 2π·amp/period per week).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DriftTerm {
    pub per_degc: f64,
    pub secular_amp: f64,
    pub period_weeks: f64,
    pub phase_rad: f64,
}

impl DriftTerm {
    /// The change at `dtemp` °C from T_ref and `weeks` after the reference.
    pub fn at(&self, dtemp: f64, weeks: f64) -> f64 {
        let arg = 2.0 * PI * weeks / self.period_weeks + self.phase_rad;
        self.per_degc * dtemp + self.secular_amp * (arg.sin() - self.phase_rad.sin())
    }

    fn draw(r: &mut rand_chacha::ChaCha8Rng, per_degc: f64, per_week: f64) -> Self {
        let mut size = |x: f64| rng::sign(r) * x * rng::uniform(r, 0.5, 1.5);
        let per_degc = size(per_degc);
        let rate = size(per_week);
        let period_weeks = rng::uniform(r, PERIOD_WEEKS.0, PERIOD_WEEKS.1);
        DriftTerm {
            per_degc,
            secular_amp: rate * period_weeks / (2.0 * PI),
            period_weeks,
            phase_rad: rng::uniform(r, 0.0, 2.0 * PI),
        }
    }
}

/// The drifts of one range. Angles in degrees, U3 as its sine, the gain ratio as
/// ln(G1/G2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RangeDrift {
    pub gain_ratio: DriftTerm,
    pub orthogonality_deg: DriftTerm,
    pub dtheta_deg: [DriftTerm; 2],
    pub u3: [DriftTerm; 2],
}

impl RangeDrift {
    fn draw(r: &mut rand_chacha::ChaCha8Rng) -> Self {
        let u3_degc = ANGLE_DEG_PER_DEGC.to_radians().sin();
        let u3_week = ANGLE_DEG_PER_WEEK.to_radians().sin();
        RangeDrift {
            gain_ratio: DriftTerm::draw(r, GAIN_RATIO_PER_DEGC, GAIN_RATIO_PER_WEEK),
            orthogonality_deg: DriftTerm::draw(r, ANGLE_DEG_PER_DEGC, ANGLE_DEG_PER_WEEK),
            dtheta_deg: [
                DriftTerm::draw(r, ANGLE_DEG_PER_DEGC, ANGLE_DEG_PER_WEEK),
                DriftTerm::draw(r, ANGLE_DEG_PER_DEGC, ANGLE_DEG_PER_WEEK),
            ],
            u3: [
                DriftTerm::draw(r, u3_degc, u3_week),
                DriftTerm::draw(r, u3_degc, u3_week),
            ],
        }
    }
}

/// The parameter drift of one instrument (both ranges).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamDrift {
    /// TT2000 origin of the secular terms (the run start).
    pub reference_tt2000: i64,
    /// T_ref of the temperature terms: the sensor's sunlit mean temperature, °C.
    pub t_ref_degc: f64,
    pub low: RangeDrift,
    pub high: RangeDrift,
}

impl ParamDrift {
    /// Draws both ranges, each from its own stream.
    pub fn draw(seed: u64, sc: Spacecraft, inst: Instrument, t_ref: i64, t_ref_degc: f64) -> Self {
        let ii = match inst {
            Instrument::Afg => 0u64,
            Instrument::Dfg => 1,
        };
        let range = |k: u64| {
            let mut r = rng::stream(seed, &[tag::PARAM_DRIFT, sc.number() as u64, ii, k]);
            RangeDrift::draw(&mut r)
        };
        ParamDrift {
            reference_tt2000: t_ref,
            t_ref_degc,
            low: range(0),
            high: range(1),
        }
    }

    /// `base` (the parameters at the reference) moved to sensor temperature `temp`
    /// at time `t`; the offsets are left as they are.
    pub fn apply(&self, base: &CalParams, high: bool, temp: f64, t: i64) -> CalParams {
        let d = if high { &self.high } else { &self.low };
        let dt = temp - self.t_ref_degc;
        let w = (t - self.reference_tt2000) as f64 / (7 * DAY_NS) as f64;
        let mut p = *base;
        let x = 0.5 * d.gain_ratio.at(dt, w);
        p.g[0] = base.g[0] * x.exp();
        p.g[1] = base.g[1] * (-x).exp();
        let x = 0.5 * d.orthogonality_deg.at(dt, w);
        p.dphi[0] = base.dphi[0] + x;
        p.dphi[1] = base.dphi[1] - x;
        for i in 0..2 {
            p.dtheta[i] = base.dtheta[i] + d.dtheta_deg[i].at(dt, w);
            p.u3[i] = base.u3[i] + d.u3[i].at(dt, w);
        }
        p
    }
}

/// The nine non-offset parameters in the prior CSV's column order (G1 G2 G3 dTheta1
/// dTheta2 dPhi1 dPhi2 U3a U3b): a row of the truth's `cal_low`/`cal_high`.
pub fn nine(p: &CalParams) -> [f64; 9] {
    let c = p.columns();
    [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> CalParams {
        CalParams {
            g: [1.01, 0.99, 1.005],
            dtheta: [0.2, -0.1],
            dphi: [0.3, -0.25],
            u3: [0.004, -0.002],
            o: [1.0, 2.0, 3.0],
        }
    }

    #[test]
    fn unobservable_combinations_stay_and_reference_is_exact() {
        let sc = Spacecraft::new(2).unwrap();
        let d = ParamDrift::draw(5, sc, Instrument::Dfg, 1_000, 18.0);
        let b = base();
        assert_eq!(d.apply(&b, false, 18.0, 1_000), b);
        let week = 7 * DAY_NS;
        for (temp, t) in [(-5.0, 1_000 + 3 * week), (30.0, 1_000 + week / 2)] {
            for high in [false, true] {
                let p = d.apply(&b, high, temp, t);
                assert!(((p.g[0] * p.g[1]).sqrt() / (b.g[0] * b.g[1]).sqrt() - 1.0).abs() < 1e-14);
                assert!((p.dphi[0] + p.dphi[1] - (b.dphi[0] + b.dphi[1])).abs() < 1e-14);
                assert_eq!((p.g[2], p.o), (b.g[2], b.o));
                assert!(p.g[0] != b.g[0] && p.dtheta[1] != b.dtheta[1] && p.u3[0] != b.u3[0]);
            }
        }
        assert_ne!(d.low, d.high, "each range draws its own drift");
    }

    #[test]
    fn sizes_are_the_documented_ones() {
        for seed in 0..50 {
            let sc = Spacecraft::new(1 + (seed % 4) as u8).unwrap();
            let d = ParamDrift::draw(seed, sc, Instrument::Afg, 0, 20.0);
            for r in [d.low, d.high] {
                let k = r.gain_ratio.per_degc.abs() / GAIN_RATIO_PER_DEGC;
                assert!((0.5..1.5).contains(&k), "{k}");
                for t in [r.orthogonality_deg, r.dtheta_deg[0], r.dtheta_deg[1]] {
                    let k = t.per_degc.abs() / ANGLE_DEG_PER_DEGC;
                    assert!((0.5..1.5).contains(&k), "{k}");
                    let rate = 2.0 * PI * t.secular_amp.abs() / t.period_weeks;
                    let k = rate / ANGLE_DEG_PER_WEEK;
                    assert!((0.5 - 1e-12..1.5 + 1e-12).contains(&k), "{k}");
                    assert!((PERIOD_WEEKS.0..PERIOD_WEEKS.1).contains(&t.period_weeks));
                }
            }
        }
    }
}
