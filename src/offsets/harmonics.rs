//! The spin harmonics that the non-offset sensor parameters make in the calibrated
//! field (docs/spin-harmonics.md): per interval, the 2nd harmonic of the despun
//! spin-plane field (gain ratio and orthogonality) and the 1st harmonic of the
//! spin-axis component (the spin-axis sensor's orientation).
//!
//! With the calibration error E = M_cal⁻¹·M_true − I, the calibrated OMB field is
//! C = (I + E)·B + δ. In complex form (w = B_x + iB_y in OMB, despun by e^{iφ}):
//! - despun C_x + iC_y holds s·e^{2iφ}·conj(B̄), s = (E11 − E22)/2 + i(E12 + E21)/2;
//! - C_z holds E31·w_x + E32·w_y, a line at the spin frequency.
//!
//! Both are fitted by least squares beside a cubic B-spline nuisance with knots at
//! the sun pulses (its Fourier transform vanishes at the spin harmonics, so a slowly
//! varying field does not leak into them).

use super::basis::{Cholesky, LocalBasis};
use super::spectrum::background_psd;
use super::{check_interval_inputs, median, OffsetError};
use rustfft::FftPlanner;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Configuration of [`interval_harmonics`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HarmonicConfig {
    /// Minimum number of whole spins (default 10).
    pub min_spins: usize,
    /// No estimate where the median despun |B⊥| is below this, nT (default 5): the
    /// harmonics scale with it.
    pub min_bperp_nt: f64,
    /// Background bands either side of each harmonic, as factors of its frequency
    /// (default 1.08 and 1.8, as the offsets' error estimate).
    pub psd_band_inner: f64,
    pub psd_band_outer: f64,
    /// Minimum independent bins per band (default 4).
    pub min_psd_bins: f64,
}

impl Default for HarmonicConfig {
    fn default() -> Self {
        HarmonicConfig {
            min_spins: 10,
            min_bperp_nt: 5.0,
            psd_band_inner: 1.08,
            psd_band_outer: 1.8,
            min_psd_bins: 4.0,
        }
    }
}

/// One interval's harmonic estimate of the calibration error E (dimensionless).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpinHarmonics {
    /// ((E11 − E22)/2, (E12 + E21)/2): the symmetric traceless spin-plane part.
    pub s: [f64; 2],
    /// Its 1σ per component.
    pub s_sigma: [f64; 2],
    /// (E31, E32): the spin-axis sensor's response to the spin-plane field.
    pub ez: [f64; 2],
    /// Its 1σ per component.
    pub ez_sigma: [f64; 2],
    /// RMS despun spin-plane field, nT.
    pub bperp_nt: f64,
    /// Whole spins used.
    pub n_spins: usize,
}

/// The spin harmonics of one interval of calibrated OMB data (`b_omb`, NaN where
/// invalid) between its sun pulses (`spin_boundaries`, s, as `times`). `Ok(None)`:
/// the interval cannot support an estimate (too few spins, a weak spin-plane field,
/// too short for the background spectrum).
pub fn interval_harmonics(
    times: &[f64],
    b_omb: &[[f64; 3]],
    spin_boundaries: &[f64],
    cfg: &HarmonicConfig,
) -> Result<Option<SpinHarmonics>, OffsetError> {
    check_interval_inputs(times, b_omb, spin_boundaries)?;
    let Some(sp) = Spun::of(times, b_omb, spin_boundaries, cfg) else {
        return Ok(None);
    };
    Ok(sp.estimate(cfg))
}

/// The valid samples of the whole spins with their phase, despun field and the
/// per-spin mean field.
struct Spun {
    n_spins: usize,
    /// Sample rate (1 / median spacing), Hz, and spin frequency, Hz.
    fs: f64,
    f_spin: f64,
    basis: LocalBasis,
    chol: Cholesky,
    cos: Vec<f64>,
    sin: Vec<f64>,
    /// Despun C_x + iC_y (up to the constant sensor azimuth), and C_z.
    dx: Vec<f64>,
    dy: Vec<f64>,
    z: Vec<f64>,
    /// The mean despun field B̄ at each sample, interpolated between spin centres.
    mx: Vec<f64>,
    my: Vec<f64>,
    /// Legendre polynomials 1, τ, (3τ² − 1)/2 of the time across the interval.
    p0: Vec<f64>,
    p1: Vec<f64>,
    p2: Vec<f64>,
}

impl Spun {
    fn of(times: &[f64], b_omb: &[[f64; 3]], bounds: &[f64], cfg: &HarmonicConfig) -> Option<Spun> {
        let n_spins = bounds.len().saturating_sub(1);
        if n_spins < cfg.min_spins.max(4) {
            return None;
        }
        let (t0, t1) = (bounds[0], bounds[n_spins]);
        let i0 = times.partition_point(|&t| t < t0);
        let i1 = times.partition_point(|&t| t < t1);
        let mut spin_index = Vec::with_capacity(i1 - i0);
        let mut frac = Vec::with_capacity(i1 - i0);
        let (mut cos, mut sin) = (Vec::new(), Vec::new());
        let (mut dx, mut dy, mut z) = (Vec::new(), Vec::new(), Vec::new());
        let mut tv = Vec::new();
        let mut j = 0usize;
        for i in i0..i1 {
            let b = b_omb[i];
            if !(b[0].is_finite() && b[1].is_finite() && b[2].is_finite()) {
                continue;
            }
            let t = times[i];
            while j + 1 < n_spins && t >= bounds[j + 1] {
                j += 1;
            }
            let x = ((t - bounds[j]) / (bounds[j + 1] - bounds[j])).clamp(0.0, 1.0);
            let (s, c) = (TAU * x).sin_cos();
            spin_index.push(j);
            frac.push(x);
            cos.push(c);
            sin.push(s);
            dx.push(c * b[0] - s * b[1]);
            dy.push(s * b[0] + c * b[1]);
            z.push(b[2]);
            tv.push(t);
        }
        if tv.len() < 8 * n_spins {
            return None;
        }
        let mut dts: Vec<f64> = tv.windows(2).map(|w| w[1] - w[0]).collect();
        let fs = 1.0 / median(&mut dts);
        let mut periods: Vec<f64> = bounds.windows(2).map(|w| w[1] - w[0]).collect();
        let f_spin = 1.0 / median(&mut periods);
        let (mx, my) = spin_means(&spin_index, &frac, &dx, &dy, n_spins)?;
        let basis = LocalBasis::cubic_spline(&spin_index, &frac, n_spins);
        let chol = basis.gram().cholesky(1e-10)?;
        let tau: Vec<f64> = tv
            .iter()
            .map(|t| 2.0 * (t - t0) / (t1 - t0) - 1.0)
            .collect();
        let sp = Spun {
            p0: vec![1.0; tau.len()],
            p2: tau.iter().map(|x| 1.5 * x * x - 0.5).collect(),
            p1: tau,
            n_spins,
            fs,
            f_spin,
            basis,
            chol,
            cos,
            sin,
            dx,
            dy,
            z,
            mx,
            my,
        };
        let mut b2: Vec<f64> = sp
            .mx
            .iter()
            .zip(&sp.my)
            .map(|(x, y)| (x * x + y * y).sqrt())
            .collect();
        (median(&mut b2) >= cfg.min_bperp_nt).then_some(sp)
    }

    fn estimate(&self, cfg: &HarmonicConfig) -> Option<SpinHarmonics> {
        let n = self.dx.len();
        // Despun x, y: the offset line e^{iφ} (u) and the gain/orthogonality line
        // s·e^{2iφ}·conj(B̄), both complex, as four real columns over (x, y).
        let (mut gr, mut gi) = (vec![0.0; n], vec![0.0; n]);
        let (mut hr, mut hi) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let (c, s) = (self.cos[i], self.sin[i]);
            let (c2, s2) = (c * c - s * s, 2.0 * s * c);
            let (bx, by) = (self.mx[i], -self.my[i]);
            gr[i] = c2 * bx - s2 * by;
            gi[i] = s2 * bx + c2 * by;
            // h = e^{−iφ}·B̄: the spin-plane field in the spinning frame.
            hr[i] = c * self.mx[i] + s * self.my[i];
            hi[i] = c * self.my[i] - s * self.mx[i];
        }
        let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<f64>>();
        let mut cols_xy = vec![[gr.clone(), gi.clone()], [neg(&gi), gr.clone()]];
        // The offset line with a quadratic trend over the interval: the spin-axis
        // coupling follows B_z, and a trend left out would leak into s.
        for p in [&self.p0, &self.p1, &self.p2] {
            let c: Vec<f64> = self.cos.iter().zip(p).map(|(a, b)| a * b).collect();
            let s: Vec<f64> = self.sin.iter().zip(p).map(|(a, b)| a * b).collect();
            cols_xy.push([neg(&s), c.clone()]);
            cols_xy.push([c, s]);
        }
        let (th, res) = self.solve(&[&self.dx, &self.dy], &cols_xy)?;
        let (thz, resz) = self.solve(&[&self.z], &[[hr.clone()], [hi.clone()]])?;
        let psd = |x: &[f64], f0: f64| {
            thread_local!(static PLANNER: std::cell::RefCell<FftPlanner<f64>> =
                std::cell::RefCell::new(FftPlanner::new()));
            PLANNER
                .with(|p| {
                    background_psd(
                        x,
                        self.fs,
                        f0,
                        cfg.psd_band_inner,
                        cfg.psd_band_outer,
                        cfg.min_psd_bins,
                        &mut p.borrow_mut(),
                    )
                })
                .map(|b| b.psd)
        };
        let f2 = 2.0 * self.f_spin;
        let s_xy = 0.5 * (psd(&res[0], f2)? + psd(&res[1], f2)?);
        let s_z = psd(&resz[0], self.f_spin)?;
        // White-equivalent variance at the line: σ² = S·f_s/2 per sample.
        let (var_xy, var_z) = (0.5 * s_xy * self.fs, 0.5 * s_z * self.fs);
        let sum2 = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        let g2 = sum2(&gr) + sum2(&gi);
        let b2 = self
            .mx
            .iter()
            .zip(&self.my)
            .map(|(x, y)| x * x + y * y)
            .sum::<f64>();
        let sig_s = (var_xy / g2).sqrt();
        Some(SpinHarmonics {
            s: [th[0], th[1]],
            s_sigma: [sig_s, sig_s],
            ez: [thz[0], thz[1]],
            ez_sigma: [(var_z / sum2(&hr)).sqrt(), (var_z / sum2(&hi)).sqrt()],
            bperp_nt: (b2 / n as f64).sqrt(),
            n_spins: self.n_spins,
        })
    }

    /// Least squares of `y` (one series per component) on a spline nuisance of each
    /// component and global columns `cols[j][component]`, by the Schur complement of
    /// the banded spline block. Returns the global coefficients and the residuals.
    fn solve<const C: usize>(
        &self,
        y: &[&Vec<f64>; C],
        cols: &[[Vec<f64>; C]],
    ) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
        let (b, m) = (&self.basis, cols.len());
        let nt = |v: &[f64]| {
            let mut out = vec![0.0; b.nb];
            for (i, &vi) in v.iter().enumerate() {
                let j0 = b.start[i];
                for (a, w) in b.vals[i * b.k..(i + 1) * b.k].iter().enumerate() {
                    out[j0 + a] += w * vi;
                }
            }
            out
        };
        let solved = |v: &[f64]| {
            let a = nt(v);
            let mut x = a.clone();
            self.chol.solve(&mut x);
            (a, x)
        };
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        // Per column and component: Nᵀcol and G⁻¹Nᵀcol.
        let k: Vec<Vec<(Vec<f64>, Vec<f64>)>> = cols
            .iter()
            .map(|cj| cj.iter().map(|v| solved(v)).collect())
            .collect();
        let zy: Vec<(Vec<f64>, Vec<f64>)> = y.iter().map(|v| solved(v)).collect();
        let mut s = vec![vec![0.0; m]; m];
        let mut r = vec![0.0; m];
        // S is symmetric: the lower triangle, then mirrored.
        for j in 0..m {
            for c in 0..C {
                for l in 0..=j {
                    s[j][l] += dot(&cols[j][c], &cols[l][c]) - dot(&k[j][c].0, &k[l][c].1);
                }
                r[j] += dot(&cols[j][c], y[c]) - dot(&k[j][c].0, &zy[c].1);
            }
            for l in 0..j {
                s[l][j] = s[j][l];
            }
        }
        let th = solve_dense(s, r)?;
        let mut res = Vec::with_capacity(C);
        for c in 0..C {
            let mut a = zy[c].1.clone();
            for (j, t) in th.iter().enumerate() {
                for (ai, wi) in a.iter_mut().zip(&k[j][c].1) {
                    *ai -= t * wi;
                }
            }
            let rc: Vec<f64> = (0..y[c].len())
                .map(|i| {
                    let j0 = b.start[i];
                    let fit: f64 = b.vals[i * b.k..(i + 1) * b.k]
                        .iter()
                        .enumerate()
                        .map(|(q, w)| w * a[j0 + q])
                        .sum();
                    let glob: f64 = (0..m).map(|j| th[j] * cols[j][c][i]).sum();
                    y[c][i] - fit - glob
                })
                .collect();
            res.push(rc);
        }
        Some((th, res))
    }
}

/// The per-spin mean of the despun field, linearly interpolated in spin count
/// between spin centres (flat beyond the first and last); None if a spin is empty.
fn spin_means(
    spin_index: &[usize],
    frac: &[f64],
    dx: &[f64],
    dy: &[f64],
    n_spins: usize,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let mut acc = vec![(0.0, 0.0, 0usize); n_spins];
    for (i, &j) in spin_index.iter().enumerate() {
        acc[j].0 += dx[i];
        acc[j].1 += dy[i];
        acc[j].2 += 1;
    }
    if acc.iter().any(|a| a.2 < 4) {
        return None;
    }
    let mean: Vec<(f64, f64)> = acc
        .iter()
        .map(|&(x, y, n)| (x / n as f64, y / n as f64))
        .collect();
    let at = |u: f64| {
        let v = (u - 0.5).clamp(0.0, (n_spins - 1) as f64);
        let k = (v.floor() as usize).min(n_spins - 2);
        let w = v - k as f64;
        let (a, b) = (mean[k], mean[k + 1]);
        (a.0 + w * (b.0 - a.0), a.1 + w * (b.1 - a.1))
    };
    Some(
        spin_index
            .iter()
            .zip(frac)
            .map(|(&j, &x)| at(j as f64 + x))
            .unzip(),
    )
}

/// Solve the small symmetric positive system `a·x = b` (Cholesky); None if singular.
fn solve_dense(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let m = b.len();
    for j in 0..m {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if !(d > 0.0) {
            return None;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..m {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / d;
        }
    }
    for i in 0..m {
        for k in 0..i {
            b[i] -= a[i][k] * b[k];
        }
        b[i] /= a[i][i];
    }
    for i in (0..m).rev() {
        for k in i + 1..m {
            b[i] -= a[k][i] * b[k];
        }
        b[i] /= a[i][i];
    }
    Some(b)
}
