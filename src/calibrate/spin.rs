//! Spin phase from sun pulses, and the despin OMB ⇄ DMPA (L1 contract §3).
//!
//! φ(t) = 2π·(t − t_k)/(t_{k+1} − t_k) for t_k ≤ t < t_{k+1}: linear from 0 to 2π
//! between consecutive pulses, right-handed about +z. The sensor x axis lies at
//! azimuth ψ = φ + α in DMPA, so
//! B_OMB = Rz(−ψ)·B_DMPA and B_DMPA = Rz(ψ)·B_OMB.
//!
//! A pulse interval is *usable* when its length Δ_k lies within
//! [P/g, g·P], where g is `max_gap_spins` (1.5 by default) and P the local spin
//! period: the median of the (up to) seven intervals k−3 … k+3. A missing pulse makes
//! Δ_k ≈ 2P and a long pulse gap far more; both are refused, as is a spurious extra
//! pulse that splits a spin. Outside [t_0, t_last) there is no phase either.

use super::CalibrateError;
use crate::sensor::Vec3;
use std::f64::consts::TAU;

/// Default tolerance on a pulse interval, in local spin periods.
pub const DEFAULT_MAX_GAP_SPINS: f64 = 1.5;

/// The spin phase of one sun-pulse series.
#[derive(Clone, Copy, Debug)]
pub struct SpinPhase<'a> {
    sun: &'a [i64],
    max_gap_spins: f64,
}

impl<'a> SpinPhase<'a> {
    /// `sun_epoch` must be strictly increasing; `max_gap_spins` > 1.
    pub fn new(sun_epoch: &'a [i64], max_gap_spins: f64) -> Result<Self, CalibrateError> {
        super::check_increasing("sun_epoch", sun_epoch)?;
        if !(max_gap_spins > 1.0 && max_gap_spins.is_finite()) {
            return Err(CalibrateError::Config(format!(
                "max_pulse_gap_spins must be a finite number > 1, got {max_gap_spins}"
            )));
        }
        Ok(SpinPhase {
            sun: sun_epoch,
            max_gap_spins,
        })
    }

    /// φ(t) in [0, 2π), or None outside the pulses or in an unusable interval.
    pub fn phase(&self, t: i64) -> Option<f64> {
        let k = self.sun.partition_point(|&p| p <= t).checked_sub(1)?;
        if k + 1 >= self.sun.len() {
            return None;
        }
        self.interval_ok(k).then(|| self.phase_in(k, t))
    }

    /// A cursor for increasing times (amortised O(1) per call).
    pub fn cursor(&self) -> SpinCursor<'a> {
        SpinCursor {
            model: *self,
            k: usize::MAX,
            ok: false,
        }
    }

    fn phase_in(&self, k: usize, t: i64) -> f64 {
        let (a, b) = (self.sun[k], self.sun[k + 1]);
        TAU * ((t - a) as f64 / (b - a) as f64)
    }

    /// Whether pulse interval k (from pulse k to pulse k + 1) is one whole spin.
    pub fn interval_ok(&self, k: usize) -> bool {
        let n_int = self.sun.len().saturating_sub(1);
        if k >= n_int {
            return false;
        }
        let lo = k.saturating_sub(3);
        let hi = (k + 4).min(n_int);
        let mut buf = [0i64; 7];
        let m = hi - lo;
        for (j, v) in buf[..m].iter_mut().enumerate() {
            *v = self.sun[lo + j + 1] - self.sun[lo + j];
        }
        let w = &mut buf[..m];
        w.sort_unstable();
        let p = if m % 2 == 1 {
            w[m / 2] as f64
        } else {
            0.5 * (w[m / 2 - 1] as f64 + w[m / 2] as f64)
        };
        let d = (self.sun[k + 1] - self.sun[k]) as f64;
        d > 0.0 && p > 0.0 && d <= self.max_gap_spins * p && d * self.max_gap_spins >= p
    }
}

/// Spin phase for increasing times: keeps the current pulse interval.
#[derive(Clone, Debug)]
pub struct SpinCursor<'a> {
    model: SpinPhase<'a>,
    k: usize,
    ok: bool,
}

impl SpinCursor<'_> {
    /// As [`SpinPhase::phase`]; fastest when successive calls have increasing `t`.
    pub fn phase(&mut self, t: i64) -> Option<f64> {
        let sun = self.model.sun;
        let inside =
            |k: usize| k != usize::MAX && k + 1 < sun.len() && sun[k] <= t && t < sun[k + 1];
        if !inside(self.k) {
            let next = self.k.wrapping_add(1);
            let k = if self.k != usize::MAX && inside(next) {
                next
            } else {
                let k = sun.partition_point(|&p| p <= t).checked_sub(1)?;
                if k + 1 >= sun.len() {
                    return None;
                }
                k
            };
            self.k = k;
            self.ok = self.model.interval_ok(k);
        }
        self.ok.then(|| self.model.phase_in(self.k, t))
    }
}

/// φ(t) for a single lookup with the default tolerance; None outside the pulses or
/// where the pulse spacing around t shows missing (or spurious) pulses.
pub fn spin_phase(t: i64, sun_epoch: &[i64]) -> Option<f64> {
    SpinPhase {
        sun: sun_epoch,
        max_gap_spins: DEFAULT_MAX_GAP_SPINS,
    }
    .phase(t)
}

/// Despin: B_DMPA = Rz(ψ)·B_OMB, with ψ = φ + α in radians.
#[inline]
pub fn omb_to_dmpa(b_omb: Vec3, psi: f64) -> Vec3 {
    let (s, c) = psi.sin_cos();
    [
        c * b_omb[0] - s * b_omb[1],
        s * b_omb[0] + c * b_omb[1],
        b_omb[2],
    ]
}

/// Spin up: B_OMB = Rz(−ψ)·B_DMPA (the contract's defining equations).
#[inline]
pub fn dmpa_to_omb(b_dmpa: Vec3, psi: f64) -> Vec3 {
    let (s, c) = psi.sin_cos();
    [
        c * b_dmpa[0] + s * b_dmpa[1],
        -s * b_dmpa[0] + c * b_dmpa[1],
        b_dmpa[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn missing_pulse_and_edges() {
        // Pulses every 20 s, one missing between 100 s and 140 s.
        let sun: Vec<i64> = [0, 20, 40, 60, 80, 100, 140, 160, 180, 200]
            .iter()
            .map(|s| s * S)
            .collect();
        let m = SpinPhase::new(&sun, 1.5).unwrap();
        assert!(m.phase(-1).is_none());
        assert!(m.phase(200 * S).is_none());
        assert!((m.phase(10 * S).unwrap() - std::f64::consts::PI).abs() < 1e-15);
        assert!(m.phase(120 * S).is_none());
        assert!(m.phase(150 * S).is_some());
        let mut c = m.cursor();
        for t in (-5..205).map(|s| s * S) {
            assert_eq!(c.phase(t), m.phase(t), "t={t}");
        }
        // Going back in time still works.
        assert_eq!(c.phase(15 * S), m.phase(15 * S));
        assert_eq!(spin_phase(150 * S, &sun), m.phase(150 * S));
        assert!(SpinPhase::new(&[0, 5, 5], 1.5).is_err());
        assert!(SpinPhase::new(&sun, 0.9).is_err());
    }

    #[test]
    fn spurious_pulse_is_refused() {
        // An extra pulse at 150 s splits the spin 140–160 s into 10 s + 10 s.
        let sun: Vec<i64> = [0, 20, 40, 60, 80, 100, 120, 140, 150, 160, 180, 200, 220]
            .iter()
            .map(|s| s * S)
            .collect();
        let m = SpinPhase::new(&sun, 1.5).unwrap();
        assert!(m.phase(145 * S).is_none());
        assert!(m.phase(155 * S).is_none());
        assert!(m.phase(135 * S).is_some());
        assert!(m.phase(165 * S).is_some());
    }

    #[test]
    fn despin_inverts_spin_up() {
        let b = [3.0, -4.0, 5.0];
        for k in 0..50 {
            let psi = k as f64 * 0.37 - 3.0;
            let r = omb_to_dmpa(dmpa_to_omb(b, psi), psi);
            for i in 0..3 {
                assert!((r[i] - b[i]).abs() < 1e-14);
            }
        }
        // At ψ = 90° the sensor x axis points along DMPA y.
        let o = dmpa_to_omb([0.0, 1.0, 0.0], std::f64::consts::FRAC_PI_2);
        assert!((o[0] - 1.0).abs() < 1e-15 && o[1].abs() < 1e-15);
    }
}
