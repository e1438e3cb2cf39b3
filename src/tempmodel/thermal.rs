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
//! The derivative uses `dtdt_window_s` (default 600 s), so its noise stays well below
//! the margin to the −0.0005 °C/s threshold. Its runs below the threshold, cleaned of
//! runs and gaps shorter than `min_stretch_s`, are the eclipse-branch stretches. The
//! temperature itself is a local *quadratic* fit over `temp_window_s` (default 3600 s)
//! whose window never crosses a stretch edge: T_S has a kink there (dT/dt jumps from
//! ~0 to −0.0015 °C/s and back to +0.001 °C/s), which a window across it would fill in;
//! inside a stretch T_S is smooth, and the long window averages the quantisation out
//! (which matters: o(t) inherits every wiggle of T_S and the table must follow it).
//!
//! Between housekeeping samples both are interpolated linearly; across a gap longer
//! than `max_gap_s`, or beyond the ends by more than `max_gap_s`, they are NaN.

use crate::time::Tt2000;
use serde::{Deserialize, Serialize};

const NS: f64 = 1e9;

/// Settings of the T_S smoothing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ThermalConfig {
    /// Full width of the local-linear window for dT/dt, seconds (default 600).
    pub dtdt_window_s: f64,
    /// Full width of the local-quadratic window for T_S, seconds (default 3600); the
    /// window never crosses an eclipse-branch stretch edge.
    pub temp_window_s: f64,
    /// dT_S/dt below this is the eclipse branch, °C/s (default −0.0005).
    pub dtdt_threshold: f64,
    /// Shortest eclipse-branch stretch, and shortest gap kept inside one, s (default 600).
    pub min_stretch_s: f64,
    /// Fewest finite samples in a window for an estimate (default 5); else NaN.
    pub min_points: usize,
    /// Longest housekeeping gap bridged by interpolation, seconds (default 900).
    pub max_gap_s: f64,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        ThermalConfig {
            dtdt_window_s: 600.0,
            temp_window_s: 3600.0,
            dtdt_threshold: -0.0005,
            min_stretch_s: 600.0,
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
    /// Eclipse-branch stretches `[start, end)` (see [`Smoothed::find_stretches`]).
    pub stretches: Vec<(i64, i64)>,
    /// The slope of the temperature's local quadratic fit (`temp_window_s`), °C/s:
    /// a slower but much quieter dT_S/dt (its noise ~2e-6 °C/s against ~4e-5).
    pub dtdt_slow: Vec<f64>,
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
        if !self.dtdt_threshold.is_finite()
            || self.min_stretch_s.is_nan()
            || self.min_stretch_s < 0.0
        {
            return Err(ThermalError::Config(
                "dtdt_threshold must be finite and min_stretch_s ≥ 0".into(),
            ));
        }
        if self.min_points < 2 {
            return Err(ThermalError::Config("min_points must be ≥ 2".into()));
        }
        Ok(())
    }
}

/// Local polynomial regression (degree 1 or 2, uniform kernel) at every sample;
/// returns (level, slope) per sample. With `zone`, a window only uses samples of the
/// same zone as its centre (zones are non-decreasing along the series).
fn local_fit(
    t: &[i64],
    y: &[f64],
    half_ns: i64,
    min_points: usize,
    degree: usize,
    zone: Option<&[usize]>,
) -> (Vec<f64>, Vec<f64>) {
    use rayon::prelude::*;
    let n = t.len();
    let mut lev = vec![f64::NAN; n];
    let mut slo = vec![f64::NAN; n];
    let scale = (half_ns.max(1)) as f64;
    let inv = 1.0 / scale;
    let per_s = 1e9 / scale;
    // Every point is its own fit; blocks of points run in parallel, each sliding
    // its window from a binary search.
    const BLOCK: usize = 2048;
    lev.par_chunks_mut(BLOCK)
        .zip(slo.par_chunks_mut(BLOCK))
        .enumerate()
        .for_each(|(k, (lev, slo))| {
            let i0 = k * BLOCK;
            let mut lo = t.partition_point(|&x| x < t[i0].saturating_sub(half_ns));
            let mut hi = lo;
            for (off, (lev, slo)) in lev.iter_mut().zip(slo.iter_mut()).enumerate() {
                let i = i0 + off;
                let ti = t[i];
                while t[lo] < ti.saturating_sub(half_ns) {
                    lo += 1;
                }
                while hi < n && t[hi] <= ti.saturating_add(half_ns) {
                    hi += 1;
                }
                let (a, b) = match zone {
                    // Zones are non-decreasing: the run of i's zone by bisection.
                    Some(z) => (
                        lo.max(z.partition_point(|&x| x < z[i])),
                        hi.min(z.partition_point(|&x| x <= z[i])),
                    ),
                    None => (lo, hi),
                };
                let m = b - a;
                if m < min_points.max(degree + 1) {
                    continue;
                }
                // Centred, scaled abscissa u = (t − t_i)/half, y relative to y_i.
                let y0 = y[i];
                let mut s = [0.0f64; 5];
                let mut r = [0.0f64; 3];
                for j in a..b {
                    let u = (t[j] - ti) as f64 * inv;
                    let v = y[j] - y0;
                    let u2 = u * u;
                    s[0] += 1.0;
                    s[1] += u;
                    s[2] += u2;
                    s[3] += u2 * u;
                    s[4] += u2 * u2;
                    r[0] += v;
                    r[1] += u * v;
                    r[2] += u2 * v;
                }
                if degree == 2 {
                    // Solve the 3×3 normal equations by Cramer's rule.
                    let m3 = [[s[0], s[1], s[2]], [s[1], s[2], s[3]], [s[2], s[3], s[4]]];
                    let det3 = |m: &[[f64; 3]; 3]| {
                        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
                    };
                    let d = det3(&m3);
                    if d.abs() > 1e-12 * s[0].powi(3) && d.is_finite() {
                        let mut m0 = m3;
                        let mut m1 = m3;
                        for k in 0..3 {
                            m0[k][0] = r[k];
                            m1[k][1] = r[k];
                        }
                        *lev = y0 + det3(&m0) / d;
                        *slo = det3(&m1) / d * per_s;
                        continue;
                    }
                }
                let det = s[0] * s[2] - s[1] * s[1];
                if det <= 1e-12 * s[0] * s[0] || !det.is_finite() {
                    *lev = y0 + r[0] / s[0];
                    continue;
                }
                *slo = (s[0] * r[1] - s[1] * r[0]) / det * per_s;
                *lev = y0 + (s[2] * r[0] - s[1] * r[1]) / det;
            }
        });
    (lev, slo)
}

/// Smooths the housekeeping T_S series (see the module text for the method).
///
/// Non-finite temperatures are dropped. An empty series gives an empty [`Smoothed`]
/// whose evaluations are NaN.
pub fn smooth(hk_t: &[i64], temp: &[f32], cfg: &ThermalConfig) -> Result<Smoothed, ThermalError> {
    smooth_zoned(hk_t, temp, cfg, None)
}

/// As [`smooth`], with the temperature window cut at `edges` (sorted) instead of at
/// the stretch edges: the model passes the eclipse edges from the ephemeris, where
/// T_S has its kinks.
pub fn smooth_zoned(
    hk_t: &[i64],
    temp: &[f32],
    cfg: &ThermalConfig,
    edges: Option<&[i64]>,
) -> Result<Smoothed, ThermalError> {
    let (mut sm, y) = slope_pass(hk_t, temp, cfg)?;
    level_pass(&mut sm, &y, cfg, edges);
    Ok(sm)
}

/// The finite samples, dT_S/dt and the stretches (T_S left empty), and the finite
/// temperatures.
fn slope_pass(
    hk_t: &[i64],
    temp: &[f32],
    cfg: &ThermalConfig,
) -> Result<(Smoothed, Vec<f64>), ThermalError> {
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
    let max_gap_ns = (cfg.max_gap_s * NS) as i64;
    let (_, dtdt) = local_fit(
        &t,
        &y,
        half_window(cfg.dtdt_window_s),
        cfg.min_points,
        1,
        None,
    );
    let mut sm = Smoothed {
        t,
        t_s: Vec::new(),
        dtdt,
        stretches: Vec::new(),
        dtdt_slow: Vec::new(),
        max_gap_ns,
    };
    sm.stretches = sm.find_stretches(cfg.dtdt_threshold, cfg.min_stretch_s);
    Ok((sm, y))
}

fn half_window(w: f64) -> i64 {
    (w * 0.5 * NS) as i64
}

/// T_S and its slow slope on `sm` from the finite temperatures `y`, the window cut at
/// `edges` (None: at the stretch edges), where dT/dt jumps.
fn level_pass(sm: &mut Smoothed, y: &[f64], cfg: &ThermalConfig, edges: Option<&[i64]>) {
    let mut edges: Vec<i64> = match edges {
        Some(e) => e.to_vec(),
        None => sm.stretches.iter().flat_map(|s| [s.0, s.1]).collect(),
    };
    edges.sort_unstable();
    let zone: Vec<usize> =
        sm.t.iter()
            .map(|&x| edges.partition_point(|&e| e <= x))
            .collect();
    let (t_s, slow) = local_fit(&sm.t, y, half_window(cfg.temp_window_s), 3, 2, Some(&zone));
    sm.t_s = t_s;
    sm.dtdt_slow = slow;
}

/// Smoothings of one housekeeping series, kept for the fits that repeat it: a block
/// of the final table fits its model two to four times (residual-step candidates,
/// jumps placed to a spin) on the same T_S. A call with another series or
/// configuration drops what is kept and starts again, so a hit is always the same
/// computation.
#[derive(Debug, Default)]
pub struct SmoothCache {
    inner: std::sync::Mutex<CacheInner>,
}

#[derive(Debug, Default)]
struct CacheInner {
    hk_t: Vec<i64>,
    temp_bits: Vec<u32>,
    cfg: Option<ThermalConfig>,
    /// The slope pass and the finite temperatures.
    slope: Option<(Smoothed, Vec<f64>)>,
    /// Whole smoothings by their window edges.
    done: Vec<(Option<Vec<i64>>, Smoothed)>,
}

impl CacheInner {
    fn holds(&self, hk_t: &[i64], temp: &[f32], cfg: &ThermalConfig) -> bool {
        self.cfg.as_ref() == Some(cfg)
            && self.hk_t == hk_t
            && self.temp_bits.len() == temp.len()
            && self
                .temp_bits
                .iter()
                .zip(temp)
                .all(|(&b, v)| b == v.to_bits())
    }

    /// The slope pass of this series, computed once (what was kept for another
    /// series is dropped).
    fn slope(
        &mut self,
        hk_t: &[i64],
        temp: &[f32],
        cfg: &ThermalConfig,
    ) -> Result<&(Smoothed, Vec<f64>), ThermalError> {
        if !self.holds(hk_t, temp, cfg) {
            *self = CacheInner {
                hk_t: hk_t.to_vec(),
                temp_bits: temp.iter().map(|v| v.to_bits()).collect(),
                cfg: Some(cfg.clone()),
                slope: None,
                done: Vec::new(),
            };
        }
        let s = match self.slope.take() {
            Some(s) => s,
            None => slope_pass(hk_t, temp, cfg)?,
        };
        Ok(&*self.slope.insert(s))
    }
}

impl SmoothCache {
    fn lock(&self) -> std::sync::MutexGuard<'_, CacheInner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// [`smooth_zoned`], from the cache where these arguments were smoothed before.
    pub fn smooth_zoned(
        &self,
        hk_t: &[i64],
        temp: &[f32],
        cfg: &ThermalConfig,
        edges: Option<&[i64]>,
    ) -> Result<Smoothed, ThermalError> {
        let mut c = self.lock();
        if c.holds(hk_t, temp, cfg) {
            if let Some((_, sm)) = c.done.iter().find(|(e, _)| e.as_deref() == edges) {
                return Ok(sm.clone());
            }
        }
        let (sm, y) = c.slope(hk_t, temp, cfg)?;
        let mut sm = sm.clone();
        level_pass(&mut sm, y, cfg, edges);
        c.done.push((edges.map(<[i64]>::to_vec), sm.clone()));
        Ok(sm)
    }

    /// The eclipse-branch stretches of the series alone ([`smooth`] without its T_S),
    /// from the cache.
    pub fn stretches(
        &self,
        hk_t: &[i64],
        temp: &[f32],
        cfg: &ThermalConfig,
    ) -> Result<Vec<(i64, i64)>, ThermalError> {
        Ok(self.lock().slope(hk_t, temp, cfg)?.0.stretches.clone())
    }
}

/// Finds the interpolation bracket of `t` in a sorted series, remembering its position
/// so that increasing query times cost O(1) each (any order is still correct).
#[derive(Clone, Debug)]
pub(crate) struct Cursor {
    k: usize,
}

impl Default for Cursor {
    /// No position yet: the first query searches (from index 0 it would walk the
    /// series, O(n) for every one-off `temp_at`).
    fn default() -> Self {
        Cursor { k: usize::MAX }
    }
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
    /// Longest housekeeping gap interpolated across, and the reach beyond the ends, ns.
    pub fn max_gap_ns(&self) -> i64 {
        self.max_gap_ns
    }

    /// Smoothed T_S at any time (NaN where not covered).
    pub fn temp_at(&self, t: Tt2000) -> f64 {
        match Cursor::default().locate(&self.t, t.0, self.max_gap_ns) {
            Some((i, w)) => lerp(&self.t_s, i, w),
            None => f64::NAN,
        }
    }

    /// Smoothed dT_S/dt at any time (NaN where not covered).
    pub fn dtdt_at(&self, t: Tt2000) -> f64 {
        match Cursor::default().locate(&self.t, t.0, self.max_gap_ns) {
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
    pub fn find_stretches(&self, threshold: f64, min_len_s: f64) -> Vec<(i64, i64)> {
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
        assert!((s.temp_at(Tt2000(t[50] + 5_000_000_000)) - (20.0 - 0.505)).abs() < 1e-4);
        assert!(s.temp_at(Tt2000(t[199] + 10_000 * 1_000_000_000)).is_nan());
        let st = s.find_stretches(-0.0005, 600.0);
        assert_eq!(st.len(), 1);
    }

    #[test]
    fn cache_gives_what_smoothing_gives() {
        // A cooling spell in the middle, so the stretches and the zones matter.
        let t: Vec<i64> = (0..2000).map(|i| i * 10_000_000_000).collect();
        let temp = |i: usize| {
            let x = i as f32;
            if (800..1400).contains(&i) {
                20.0 - 0.01 * (x - 800.0)
            } else if i >= 1400 {
                14.0 + 0.002 * (x - 1400.0)
            } else {
                20.0 + 0.3 * (x * 0.01).sin()
            }
        };
        let y: Vec<f32> = (0..2000).map(temp).collect();
        let c = ThermalConfig::default();
        let cache = SmoothCache::default();
        let edges = [7_000_000_000_000, 14_500_000_000_000];
        let direct = smooth_zoned(&t, &y, &c, Some(&edges)).unwrap();
        let st = smooth(&t, &y, &c).unwrap().stretches;
        assert_eq!(st.len(), 1);
        assert_eq!(cache.stretches(&t, &y, &c).unwrap(), st);
        for _ in 0..2 {
            let hit = cache.smooth_zoned(&t, &y, &c, Some(&edges)).unwrap();
            assert_eq!(hit.t_s, direct.t_s);
            assert_eq!(hit.dtdt, direct.dtdt);
            assert_eq!(hit.stretches, direct.stretches);
        }
        let unzoned = cache.smooth_zoned(&t, &y, &c, None).unwrap();
        assert_eq!(unzoned.t_s, smooth(&t, &y, &c).unwrap().t_s);
        assert_ne!(unzoned.t_s, direct.t_s);
        // Another series (one value changed) is smoothed afresh, not taken from before.
        let mut y2 = y.clone();
        y2[1000] += 1.0;
        let other = cache.smooth_zoned(&t, &y2, &c, Some(&edges)).unwrap();
        assert_eq!(
            other.t_s,
            smooth_zoned(&t, &y2, &c, Some(&edges)).unwrap().t_s
        );
        assert_ne!(other.t_s, direct.t_s);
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
        assert!(s.temp_at(Tt2000(0)).is_nan());
        assert!(s.find_stretches(-0.0005, 600.0).is_empty());
        let s = smooth(&[0, 1, 2], &[f32::NAN, 1.0, f32::NAN], &c).unwrap();
        assert_eq!(s.t, vec![1]);
    }
}
