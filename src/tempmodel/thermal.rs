//! Sensor temperature T_S and its derivative dT_S/dt from the housekeeping series.
//!
//! The housekeeping T_S is quantised (~0.1 °C) and noisy (~0.02 °C). Both the
//! temperature and its derivative are estimated by **local linear regression with a
//! uniform kernel** centred on every housekeeping sample: over the samples within
//! ±W/2 of t_i, fit T ≈ α + β (t − t_i) by ordinary least squares; α is the smoothed
//! temperature, β the smoothed derivative. For a symmetric window this β equals the
//! Savitzky–Golay derivative of order 1 *and* 2; its effective kernel on dT/dt is the
//! parabola ∝ (W²/4 − s²), so a step in dT/dt (eclipse entry/exit) is smeared over ±W/2
//! and crosses a threshold within ~0.1–0.2 W/2 of the true step.
//!
//! Two windows are used: `dtdt_window_s` (default 600 s) for the derivative, where the
//! noise must be well below the −0.0005 °C/s threshold margin, and `temp_window_s`
//! (default 120 s) for the temperature itself, which is kept short so the V at the
//! bottom of an eclipse is not filled in.
//!
//! Between housekeeping samples both are interpolated linearly; across a gap longer
//! than `max_gap_s`, or beyond the ends by more than `max_gap_s`, they are NaN.

use serde::{Deserialize, Serialize};

const NS: f64 = 1e9;

/// Settings of the T_S smoothing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ThermalConfig {
    /// Full width of the local-linear window for dT/dt, seconds (default 600).
    pub dtdt_window_s: f64,
    /// Full width of the local-linear window for T_S, seconds (default 120).
    pub temp_window_s: f64,
    /// Fewest finite samples in a window for an estimate (default 5); else NaN.
    pub min_points: usize,
    /// Longest housekeeping gap bridged by interpolation, seconds (default 900).
    pub max_gap_s: f64,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        ThermalConfig {
            dtdt_window_s: 600.0,
            temp_window_s: 120.0,
            min_points: 5,
            max_gap_s: 900.0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ThermalError {
    #[error("housekeeping: {times} times but {values} temperatures")]
    Length { times: usize, values: usize },
    #[error("housekeeping times are not increasing at index {index}")]
    NotSorted { index: usize },
    #[error("invalid thermal configuration: {0}")]
    Config(String),
}

/// Smoothed T_S and dT_S/dt at the (finite) housekeeping times.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Smoothed {
    /// TT2000 ns of the finite housekeeping samples.
    pub t: Vec<i64>,
    /// Smoothed T_S, °C (NaN where the window held too few samples).
    pub t_s: Vec<f64>,
    /// Smoothed dT_S/dt, °C/s (NaN where the window held too few samples).
    pub dtdt: Vec<f64>,
    max_gap_ns: i64,
}

impl ThermalConfig {
    pub fn validate(&self) -> Result<(), ThermalError> {
        let ok = |w: f64| w.is_finite() && w > 0.0;
        if !ok(self.dtdt_window_s) || !ok(self.temp_window_s) || !ok(self.max_gap_s) {
            return Err(ThermalError::Config(
                "windows and max_gap_s must be finite and > 0".into(),
            ));
        }
        if self.min_points < 2 {
            return Err(ThermalError::Config("min_points must be ≥ 2".into()));
        }
        Ok(())
    }
}

/// Local linear regression at every sample; returns (level, slope) per sample.
fn local_linear(t: &[i64], y: &[f64], half_ns: i64, min_points: usize) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    let mut lev = vec![f64::NAN; n];
    let mut slo = vec![f64::NAN; n];
    let (mut lo, mut hi) = (0usize, 0usize);
    for i in 0..n {
        let ti = t[i];
        while t[lo] < ti - half_ns {
            lo += 1;
        }
        while hi < n && t[hi] <= ti + half_ns {
            hi += 1;
        }
        let m = hi - lo;
        if m < min_points {
            continue;
        }
        // Centred sums (x in s relative to t_i, y relative to y_i) for conditioning.
        let (mut s1, mut s2, mut sy, mut sxy) = (0.0, 0.0, 0.0, 0.0);
        let y0 = y[i];
        for j in lo..hi {
            let x = (t[j] - ti) as f64 / NS;
            let v = y[j] - y0;
            s1 += x;
            s2 += x * x;
            sy += v;
            sxy += x * v;
        }
        let s0 = m as f64;
        let det = s0 * s2 - s1 * s1;
        if det <= 0.0 || !det.is_finite() {
            continue;
        }
        slo[i] = (s0 * sxy - s1 * sy) / det;
        lev[i] = y0 + (s2 * sy - s1 * sxy) / det;
    }
    (lev, slo)
}

/// Smooths the housekeeping T_S series (see the module text for the method).
///
/// Non-finite temperatures are dropped. An empty series gives an empty [`Smoothed`]
/// whose evaluations are NaN.
pub fn smooth(hk_t: &[i64], temp: &[f32], cfg: &ThermalConfig) -> Result<Smoothed, ThermalError> {
    cfg.validate()?;
    if hk_t.len() != temp.len() {
        return Err(ThermalError::Length {
            times: hk_t.len(),
            values: temp.len(),
        });
    }
    if let Some(i) = hk_t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(ThermalError::NotSorted { index: i + 1 });
    }
    let (t, y): (Vec<i64>, Vec<f64>) = hk_t
        .iter()
        .zip(temp)
        .filter(|(_, v)| v.is_finite())
        .map(|(&t, &v)| (t, v as f64))
        .unzip();
    let half = |w: f64| (w * 0.5 * NS) as i64;
    let (_, dtdt) = local_linear(&t, &y, half(cfg.dtdt_window_s), cfg.min_points);
    let (t_s, _) = local_linear(&t, &y, half(cfg.temp_window_s), cfg.min_points.min(3));
    Ok(Smoothed {
        t,
        t_s,
        dtdt,
        max_gap_ns: (cfg.max_gap_s * NS) as i64,
    })
}

/// Finds the interpolation bracket of `t` in a sorted series, remembering its position
/// so that increasing query times cost O(1) each (any order is still correct).
#[derive(Clone, Debug, Default)]
pub(crate) struct Cursor {
    k: usize,
}

impl Cursor {
    /// (i, w): value = (1−w)·v[i] + w·v[i+1] (w = 0 and i = last allowed at the ends);
    /// None outside the series by more than `max_gap` or inside a longer gap.
    pub(crate) fn locate(&mut self, ts: &[i64], t: i64, max_gap: i64) -> Option<(usize, f64)> {
        let n = ts.len();
        if n == 0 {
            return None;
        }
        if t < ts[0] {
            return (ts[0] - t <= max_gap).then_some((0, 0.0));
        }
        if t >= ts[n - 1] {
            return (t - ts[n - 1] <= max_gap).then_some((n - 1, 0.0));
        }
        if self.k >= n - 1 || ts[self.k] > t {
            self.k = ts.partition_point(|&x| x <= t) - 1;
        } else {
            while ts[self.k + 1] <= t {
                self.k += 1;
            }
        }
        let (a, b) = (ts[self.k], ts[self.k + 1]);
        if b - a > max_gap {
            return None;
        }
        Some((self.k, (t - a) as f64 / (b - a) as f64))
    }
}

fn lerp(v: &[f64], i: usize, w: f64) -> f64 {
    if w == 0.0 {
        v[i]
    } else {
        v[i] + w * (v[i + 1] - v[i])
    }
}

impl Smoothed {
    /// Smoothed T_S at any time (NaN where not covered).
    pub fn temp_at(&self, t: i64) -> f64 {
        match Cursor::default().locate(&self.t, t, self.max_gap_ns) {
            Some((i, w)) => lerp(&self.t_s, i, w),
            None => f64::NAN,
        }
    }

    /// Smoothed dT_S/dt at any time (NaN where not covered).
    pub fn dtdt_at(&self, t: i64) -> f64 {
        match Cursor::default().locate(&self.t, t, self.max_gap_ns) {
            Some((i, w)) => lerp(&self.dtdt, i, w),
            None => f64::NAN,
        }
    }

    /// (T_S, dT_S/dt) at many times; O(n) when `t` is sorted.
    pub fn eval(&self, t: &[i64]) -> (Vec<f64>, Vec<f64>) {
        let mut c = Cursor::default();
        t.iter()
            .map(|&x| match c.locate(&self.t, x, self.max_gap_ns) {
                Some((i, w)) => (lerp(&self.t_s, i, w), lerp(&self.dtdt, i, w)),
                None => (f64::NAN, f64::NAN),
            })
            .unzip()
    }

    pub(crate) fn eval_with(&self, c: &mut Cursor, t: i64) -> f64 {
        match c.locate(&self.t, t, self.max_gap_ns) {
            Some((i, w)) => lerp(&self.t_s, i, w),
            None => f64::NAN,
        }
    }

    /// Eclipse-branch stretches `[start, end)`: runs where dT_S/dt < `threshold`.
    ///
    /// Runs are first joined across above-threshold gaps shorter than `min_len_s`, then
    /// runs shorter than `min_len_s` are dropped, so a noisy derivative hovering at the
    /// threshold does not flip the branch. Edges lie midway between the last sample of
    /// one class and the first of the other; a housekeeping gap longer than `max_gap_s`
    /// ends a run.
    pub fn stretches(&self, threshold: f64, min_len_s: f64) -> Vec<(i64, i64)> {
        let n = self.t.len();
        let min_len = (min_len_s.max(0.0) * NS) as i64;
        let below = |i: usize| self.dtdt[i] < threshold;
        let mut runs: Vec<(i64, i64)> = Vec::new();
        let mut i = 0;
        while i < n {
            if !below(i) {
                i += 1;
                continue;
            }
            let s = i;
            while i + 1 < n && below(i + 1) && self.t[i + 1] - self.t[i] <= self.max_gap_ns {
                i += 1;
            }
            let start = if s > 0 && self.t[s] - self.t[s - 1] <= self.max_gap_ns {
                self.t[s - 1] + (self.t[s] - self.t[s - 1]) / 2
            } else {
                self.t[s]
            };
            let end = if i + 1 < n && self.t[i + 1] - self.t[i] <= self.max_gap_ns {
                self.t[i] + (self.t[i + 1] - self.t[i]) / 2
            } else {
                self.t[i] + 1
            };
            runs.push((start, end));
            i += 1;
        }
        let mut joined: Vec<(i64, i64)> = Vec::new();
        for r in runs {
            match joined.last_mut() {
                Some(last) if r.0 - last.1 < min_len => last.1 = r.1,
                _ => joined.push(r),
            }
        }
        joined.retain(|r| r.1 - r.0 >= min_len);
        joined
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ramp_is_exact() {
        let t: Vec<i64> = (0..200).map(|i| i * 10_000_000_000).collect();
        let y: Vec<f32> = (0..200).map(|i| 20.0 - 0.01 * i as f32).collect();
        let s = smooth(&t, &y, &ThermalConfig::default()).unwrap();
        for (&d, &v) in s.dtdt.iter().zip(&s.t_s).skip(40).take(100) {
            assert!((d + 0.001).abs() < 1e-6, "{d}");
            assert!(v.is_finite());
        }
        assert!((s.temp_at(t[50] + 5_000_000_000) - (20.0 - 0.505)).abs() < 1e-4);
        assert!(s.temp_at(t[199] + 10_000 * 1_000_000_000).is_nan());
        let st = s.stretches(-0.0005, 600.0);
        assert_eq!(st.len(), 1);
    }

    #[test]
    fn bad_inputs() {
        let c = ThermalConfig::default();
        assert!(matches!(
            smooth(&[0, 1], &[1.0], &c),
            Err(ThermalError::Length { .. })
        ));
        assert!(matches!(
            smooth(&[1, 1], &[1.0, 2.0], &c),
            Err(ThermalError::NotSorted { index: 1 })
        ));
        let s = smooth(&[], &[], &c).unwrap();
        assert!(s.temp_at(0).is_nan());
        assert!(s.stretches(-0.0005, 600.0).is_empty());
        let s = smooth(&[0, 1, 2], &[f32::NAN, 1.0, f32::NAN], &c).unwrap();
        assert_eq!(s.t, vec![1]);
    }
}
