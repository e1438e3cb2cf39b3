//! Spin-tone estimator of the residual spin-plane offset `d` (docs/offsets.md).

use super::basis::{Cholesky, LocalBasis};
use super::spectrum::{background_psd, Background};
use super::{check_interval_inputs, median, OffsetError, RejectReason};
use rustfft::FftPlanner;
use serde::{Deserialize, Serialize};

/// Slowly varying nuisance model removed jointly with the spin tone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Nuisance {
    /// Uniform cubic B-splines in spin phase with knots at the sun pulses
    /// (`n_spins + 3` functions). Their Fourier transform vanishes at the spin
    /// frequency and its harmonics, so they absorb slow field variations without
    /// absorbing the spin tone (default; see docs).
    CubicSpline,
    /// Independent Legendre polynomials of degree `0..=degree` in each spin.
    PerSpinPolynomial {
        /// Polynomial degree per spin (≤ 5).
        degree: usize,
    },
}

/// Starting point of the Gauss–Newton iteration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum InitialGuess {
    /// Exact linear fit of `|B⊥|² = 2 d·B⊥ + slow` (circle-centre fit); robust for
    /// offsets comparable to `|B⊥|` (default).
    Algebraic,
    /// Start at `d = 0` (the prior calibration).
    Zero,
}

/// Configuration of [`estimate_interval`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EstimatorConfig {
    /// Nuisance model (default [`Nuisance::CubicSpline`]).
    pub nuisance: Nuisance,
    /// Starting point (default [`InitialGuess::Algebraic`]).
    pub initial_guess: InitialGuess,
    /// Stop when the Gauss–Newton update is below this, nT (default 1e-6).
    pub tolerance_nt: f64,
    /// Maximum number of Gauss–Newton steps (default 30).
    pub max_iterations: usize,
    /// Minimum number of whole spins (default 3; the spectral error estimate needs
    /// more, see `min_psd_bins`).
    pub min_spins: usize,
    /// Reject if the median corrected `|B⊥|` is below this, nT (default 1.0).
    pub min_bperp_nt: f64,
    /// Reject if more than this fraction of samples is non-finite (default 0.05).
    pub max_invalid_fraction: f64,
    /// Reject if a gap exceeds this multiple of the median cadence (default 1.5).
    pub max_gap_factor: f64,
    /// Reject if the larger per-component σ exceeds this, nT (default 0.02).
    pub sigma_threshold_nt: f64,
    /// Inner edge of the background bands, as a factor of f_s (default 1.08).
    pub psd_band_inner: f64,
    /// Outer edge of the background bands, as a factor of f_s (default 1.8).
    pub psd_band_outer: f64,
    /// Minimum number of independent frequency bins per band (default 4).
    pub min_psd_bins: f64,
    /// Reject a spin-frequency line the offset cannot make: the despun field's
    /// counter-rotating component at f_s (the 2 f_s side band in the spinning frame,
    /// which a linearly polarised wave near f_s has and an offset has not) above this
    /// many σ (default 4; 0: no check) ...
    pub line_nsigma: f64,
    /// ... and above this, nT (default 0.005).
    pub line_min_nt: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            nuisance: Nuisance::CubicSpline,
            initial_guess: InitialGuess::Algebraic,
            tolerance_nt: 1e-6,
            max_iterations: 30,
            min_spins: 3,
            min_bperp_nt: 1.0,
            max_invalid_fraction: 0.05,
            max_gap_factor: 1.5,
            sigma_threshold_nt: 0.02,
            psd_band_inner: 1.08,
            psd_band_outer: 1.8,
            min_psd_bins: 4.0,
            line_nsigma: 4.0,
            line_min_nt: 0.005,
        }
    }
}

impl EstimatorConfig {
    fn validate(&self) -> Result<(), OffsetError> {
        let bad = |m: &str| Err(OffsetError::Config(m.to_string()));
        if !(self.tolerance_nt > 0.0) {
            return bad("tolerance_nt must be > 0");
        }
        if self.max_iterations == 0 {
            return bad("max_iterations must be ≥ 1");
        }
        if !(self.min_bperp_nt >= 0.0) {
            return bad("min_bperp_nt must be ≥ 0");
        }
        if !(0.0..1.0).contains(&self.max_invalid_fraction) {
            return bad("max_invalid_fraction must be in [0, 1)");
        }
        if !(self.max_gap_factor > 1.0) {
            return bad("max_gap_factor must be > 1");
        }
        if !(self.sigma_threshold_nt > 0.0) {
            return bad("sigma_threshold_nt must be > 0");
        }
        if !(self.psd_band_inner > 1.0
            && self.psd_band_outer > self.psd_band_inner
            && self.psd_band_outer < 2.0)
        {
            return bad("need 1 < psd_band_inner < psd_band_outer < 2");
        }
        if !(self.min_psd_bins >= 1.0) {
            return bad("min_psd_bins must be ≥ 1");
        }
        if !(self.line_nsigma >= 0.0 && self.line_min_nt >= 0.0) {
            return bad("line_nsigma and line_min_nt must be ≥ 0");
        }
        if let Nuisance::PerSpinPolynomial { degree } = self.nuisance {
            if degree > 5 {
                return bad("per-spin polynomial degree must be ≤ 5");
            }
        }
        Ok(())
    }
}

/// A successful fit of the residual spin-plane offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpinFit {
    /// Residual offset `d = (d_x, d_y)` in OMB, nT: `B_OMB,corrected = B_OMB − d`.
    pub d_nt: [f64; 2],
    /// Per-component 1σ error of `d`, nT.
    pub sigma_nt: [f64; 2],
    /// Covariance of `d`, nT².
    pub cov_nt2: [[f64; 2]; 2],
    /// Starting point of the iteration, nT.
    pub initial_nt: [f64; 2],
    /// Gauss–Newton steps taken.
    pub iterations: usize,
    /// Whether the last update was below the tolerance.
    pub converged: bool,
    /// Background one-sided PSD of the corrected `|B⊥|` at f_s, nT²/Hz.
    pub background_psd: f64,
    /// Local spectral index of the background (`S ∝ f^a`).
    pub spectral_index: f64,
    /// Mean spin frequency of the interval, Hz.
    pub spin_frequency_hz: f64,
    /// Sample rate (1 / median cadence), Hz.
    pub sample_rate_hz: f64,
    /// Interval duration (first to last spin boundary), s.
    pub duration_s: f64,
    /// Median corrected `|B⊥|`, nT.
    pub median_bperp_nt: f64,
    /// Amplitude of the despun field's counter-rotating line at f_s, nT (an offset
    /// makes none; a linearly polarised wave as much as its co-rotating part).
    #[serde(default)]
    pub counter_rotating_nt: f64,
}

/// Outcome of [`estimate_interval`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OffsetEstimate {
    /// The fit, if the solve got as far as an estimate (present for
    /// `SigmaTooLarge` and `NotConverged` too, for diagnostics).
    pub fit: Option<SpinFit>,
    /// Why the interval must not be used; `None` means accepted.
    pub reason: Option<RejectReason>,
    /// Samples inside the spin boundaries.
    pub n_samples: usize,
    /// Of which valid (finite time and spin-plane components).
    pub n_valid: usize,
    /// Whole spins.
    pub n_spins: usize,
}

impl OffsetEstimate {
    /// The fit if the interval is accepted.
    pub fn accepted(&self) -> Option<&SpinFit> {
        match self.reason {
            None => self.fit.as_ref(),
            Some(_) => None,
        }
    }

    fn reject(reason: RejectReason, n_samples: usize, n_valid: usize, n_spins: usize) -> Self {
        OffsetEstimate {
            fit: None,
            reason: Some(reason),
            n_samples,
            n_valid,
            n_spins,
        }
    }
}

/// Normal equations of one linearised step.
#[derive(Debug, Clone, Copy)]
struct Normal {
    a: [[f64; 2]; 2],
    b: [f64; 2],
    /// `yᵀ P y`, residual energy after the nuisance and before the tone.
    cost: f64,
    /// `yᵀ y`, for relative comparisons.
    scale: f64,
}

impl Normal {
    fn solve(&self) -> Option<[f64; 2]> {
        let [[a00, a01], [a10, a11]] = self.a;
        let det = a00 * a11 - a01 * a10;
        if !(a00 > 0.0 && a11 > 0.0 && det > 1e-9 * a00 * a11 && det.is_finite()) {
            return None;
        }
        Some([
            (a11 * self.b[0] - a01 * self.b[1]) / det,
            (a00 * self.b[1] - a10 * self.b[0]) / det,
        ])
    }

    fn inverse(&self) -> Option<[[f64; 2]; 2]> {
        let [[a00, a01], [a10, a11]] = self.a;
        let det = a00 * a11 - a01 * a10;
        if !(a00 > 0.0 && a11 > 0.0 && det > 1e-9 * a00 * a11) {
            return None;
        }
        Some([[a11 / det, -a01 / det], [-a10 / det, a00 / det]])
    }
}

/// Projected normal equations for regressors `(r1, r2)` and response `y` given per
/// valid sample by `f`, with the nuisance basis projected out:
/// `A = RᵀPR`, `b = RᵀPy`, `P = I − B (BᵀB)⁻¹ Bᵀ`.
fn normal_equations<F>(basis: &LocalBasis, chol: &Cholesky, n: usize, f: F) -> Normal
where
    F: Fn(usize) -> (f64, f64, f64),
{
    let nb = basis.nb;
    let mut g = vec![[0.0; 3]; nb];
    let (mut s11, mut s12, mut s22, mut s1y, mut s2y, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..n {
        let (r1, r2, y) = f(i);
        s11 += r1 * r1;
        s12 += r1 * r2;
        s22 += r2 * r2;
        s1y += r1 * y;
        s2y += r2 * y;
        syy += y * y;
        basis.accumulate3(i, [r1, r2, y], &mut g);
    }
    let g1: Vec<f64> = g.iter().map(|x| x[0]).collect();
    let g2: Vec<f64> = g.iter().map(|x| x[1]).collect();
    let gy: Vec<f64> = g.iter().map(|x| x[2]).collect();
    let mut z1 = g1.clone();
    let mut z2 = g2.clone();
    let mut zy = gy.clone();
    chol.solve(&mut z1);
    chol.solve(&mut z2);
    chol.solve(&mut zy);
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let a12 = s12 - dot(&g1, &z2);
    Normal {
        a: [[s11 - dot(&g1, &z1), a12], [a12, s22 - dot(&g2, &z2)]],
        b: [s1y - dot(&g1, &zy), s2y - dot(&g2, &zy)],
        cost: syy - dot(&gy, &zy),
        scale: syy,
    }
}

/// Estimate the residual spin-plane offset of one interval.
///
/// * `times`: sample times, s, finite and strictly increasing.
/// * `b_omb`: B in OMB computed with the prior calibration, nT. Samples whose x or y
///   component is not finite are treated as invalid (set fill samples to NaN);
///   the z component is not used.
/// * `spin_boundaries`: the sun-pulse times delimiting the whole spins of the
///   interval (`n_spins + 1` values, strictly increasing). Samples outside
///   `[first, last)` are ignored.
///
/// Errors only for API misuse; data problems give `reason = Some(..)`.
pub fn estimate_interval(
    times: &[f64],
    b_omb: &[[f64; 3]],
    spin_boundaries: &[f64],
    cfg: &EstimatorConfig,
) -> Result<OffsetEstimate, OffsetError> {
    cfg.validate()?;
    check_interval_inputs(times, b_omb, spin_boundaries)?;
    let iv = match Interval::of(times, b_omb, spin_boundaries, cfg) {
        Ok(iv) => iv,
        Err(Rejected(r, n_samples, n_valid, n_spins)) => {
            return Ok(OffsetEstimate::reject(r, n_samples, n_valid, n_spins))
        }
    };
    Ok(iv.estimate(cfg).unwrap_or_else(|r| iv.reject(r)))
}

/// A data problem found before the fit, with the samples, valid samples and spins.
struct Rejected(RejectReason, usize, usize, usize);

/// One interval's valid samples in their spins, with the nuisance basis: what every
/// step of the estimate takes.
struct Interval {
    n_samples: usize,
    n_valid: usize,
    n_spins: usize,
    t_start: f64,
    t_end: f64,
    /// Median sample spacing, s.
    cadence: f64,
    /// Per sample of the interval: valid (x and y finite); the valid ones' indices.
    valid: Vec<bool>,
    vidx: Vec<usize>,
    /// Per valid sample: its spin, its fractional phase in it, B_x and B_y.
    spin_index: Vec<usize>,
    frac: Vec<f64>,
    bx: Vec<f64>,
    by: Vec<f64>,
    basis: LocalBasis,
    chol: Cholesky,
}

impl Interval {
    /// The samples inside the whole spins, checked for spins, gaps, invalid samples
    /// and the nuisance's geometry (a rejected estimate where they fail).
    fn of(
        times: &[f64],
        b_omb: &[[f64; 3]],
        spin_boundaries: &[f64],
        cfg: &EstimatorConfig,
    ) -> Result<Interval, Rejected> {
        let n_spins = spin_boundaries.len().saturating_sub(1);
        if n_spins < cfg.min_spins.max(1) {
            return Err(Rejected(
                RejectReason::TooFewSpins { spins: n_spins },
                0,
                0,
                n_spins,
            ));
        }
        let t_start = spin_boundaries[0];
        let t_end = spin_boundaries[n_spins];
        let i0 = times.partition_point(|&t| t < t_start);
        let i1 = times.partition_point(|&t| t < t_end);
        let ts = &times[i0..i1];
        let bs = &b_omb[i0..i1];
        let n_samples = ts.len();
        if n_samples < 2 {
            return Err(Rejected(
                RejectReason::DataGap {
                    max_gap_s: t_end - t_start,
                },
                n_samples,
                0,
                n_spins,
            ));
        }
        // cadence and gaps
        let mut dts: Vec<f64> = ts.windows(2).map(|w| w[1] - w[0]).collect();
        let max_gap = dts
            .iter()
            .copied()
            .fold(0.0_f64, f64::max)
            .max(ts[0] - t_start)
            .max(t_end - ts[n_samples - 1]);
        let cadence = median(&mut dts);
        if max_gap > cfg.max_gap_factor * cadence {
            return Err(Rejected(
                RejectReason::DataGap { max_gap_s: max_gap },
                n_samples,
                0,
                n_spins,
            ));
        }
        // valid samples, spin index and fractional phase
        let valid: Vec<bool> = bs
            .iter()
            .map(|b| b[0].is_finite() && b[1].is_finite())
            .collect();
        let vidx: Vec<usize> = (0..n_samples).filter(|&i| valid[i]).collect();
        let n_valid = vidx.len();
        let invalid_fraction = 1.0 - n_valid as f64 / n_samples as f64;
        if invalid_fraction > cfg.max_invalid_fraction || n_valid < 4 {
            return Err(Rejected(
                RejectReason::TooManyInvalid {
                    fraction: invalid_fraction,
                },
                n_samples,
                n_valid,
                n_spins,
            ));
        }
        let mut spin_index = Vec::with_capacity(n_valid);
        let mut frac = Vec::with_capacity(n_valid);
        let mut j = 0usize;
        for &i in &vidx {
            let t = ts[i];
            while j + 1 < n_spins && t >= spin_boundaries[j + 1] {
                j += 1;
            }
            let x = (t - spin_boundaries[j]) / (spin_boundaries[j + 1] - spin_boundaries[j]);
            spin_index.push(j);
            frac.push(x.clamp(0.0, 1.0));
        }
        let bx: Vec<f64> = vidx.iter().map(|&i| bs[i][0]).collect();
        let by: Vec<f64> = vidx.iter().map(|&i| bs[i][1]).collect();
        let basis = match cfg.nuisance {
            Nuisance::CubicSpline => LocalBasis::cubic_spline(&spin_index, &frac, n_spins),
            Nuisance::PerSpinPolynomial { degree } => {
                LocalBasis::per_spin_polynomial(&spin_index, &frac, n_spins, degree)
            }
        };
        let Some(chol) = basis.gram().cholesky(1e-10) else {
            return Err(Rejected(
                RejectReason::DegenerateGeometry,
                n_samples,
                n_valid,
                n_spins,
            ));
        };
        Ok(Interval {
            n_samples,
            n_valid,
            n_spins,
            t_start,
            t_end,
            cadence,
            valid,
            vidx,
            spin_index,
            frac,
            bx,
            by,
            basis,
            chol,
        })
    }

    fn reject(&self, r: RejectReason) -> OffsetEstimate {
        OffsetEstimate::reject(r, self.n_samples, self.n_valid, self.n_spins)
    }

    /// The projected normal equations over the valid samples ([`normal_equations`]).
    fn normal<F: Fn(usize) -> (f64, f64, f64)>(&self, f: F) -> Normal {
        normal_equations(&self.basis, &self.chol, self.n_valid, f)
    }

    /// Median of |B⊥ − d| over the valid samples, nT.
    fn bperp_median(&self, d: [f64; 2]) -> f64 {
        let (bx, by) = (&self.bx, &self.by);
        let mut m: Vec<f64> = (0..self.n_valid)
            .map(|i| ((bx[i] - d[0]).powi(2) + (by[i] - d[1]).powi(2)).sqrt())
            .collect();
        median(&mut m)
    }

    /// The fit and its verdict: start, Gauss–Newton, σ from the background, the
    /// counter-rotating line; Err where the geometry or the field cannot carry it.
    fn estimate(&self, cfg: &EstimatorConfig) -> Result<OffsetEstimate, RejectReason> {
        let d0 = self.starting_point(cfg)?;
        let med0 = self.bperp_median(d0);
        if !(med0 >= cfg.min_bperp_nt) || !d0[0].is_finite() || !d0[1].is_finite() {
            return Err(RejectReason::WeakSpinPlaneField {
                median_bperp_nt: med0,
            });
        }
        let gn = self.gauss_newton(d0, cfg)?;
        let d = gn.d;
        let median_bperp = self.bperp_median(d);
        let sample_rate = 1.0 / self.cadence;
        let duration = self.t_end - self.t_start;
        let f_spin = self.n_spins as f64 / duration;
        let bg = self.background(d, sample_rate, f_spin, cfg);
        let ainv = gn.cur.inverse().ok_or(RejectReason::DegenerateGeometry)?;
        // Cov(d) = (F S / 2) A⁻¹  (docs/offsets.md, eq. σ)
        let (psd, index) = bg
            .as_ref()
            .map_or((f64::NAN, f64::NAN), |b| (b.psd, b.index));
        let white = 0.5 * sample_rate * psd;
        let cov = [
            [white * ainv[0][0], white * ainv[0][1]],
            [white * ainv[1][0], white * ainv[1][1]],
        ];
        let sigma = [cov[0][0].sqrt(), cov[1][1].sqrt()];
        let counter = self.counter_rotating(d);
        let fit = SpinFit {
            d_nt: d,
            sigma_nt: sigma,
            cov_nt2: cov,
            initial_nt: d0,
            iterations: gn.iterations,
            converged: gn.converged,
            background_psd: psd,
            spectral_index: index,
            spin_frequency_hz: f_spin,
            sample_rate_hz: sample_rate,
            duration_s: duration,
            median_bperp_nt: median_bperp,
            counter_rotating_nt: counter,
        };
        Ok(OffsetEstimate {
            reason: verdict(&fit, bg.is_some(), cfg),
            fit: Some(fit),
            n_samples: self.n_samples,
            n_valid: self.n_valid,
            n_spins: self.n_spins,
        })
    }

    /// The iteration's start ([`InitialGuess`]).
    fn starting_point(&self, cfg: &EstimatorConfig) -> Result<[f64; 2], RejectReason> {
        let (bx, by) = (&self.bx, &self.by);
        match cfg.initial_guess {
            InitialGuess::Zero => Ok([0.0, 0.0]),
            InitialGuess::Algebraic => {
                let ne = self.normal(|i| (bx[i], by[i], bx[i] * bx[i] + by[i] * by[i]));
                match ne.solve() {
                    Some(x) => Ok([0.5 * x[0], 0.5 * x[1]]),
                    None => Err(RejectReason::DegenerateGeometry),
                }
            }
        }
    }

    /// Gauss–Newton on r(d) = P |B⊥ − d|, Jacobian −P U, U = unit vector of B⊥ − d.
    fn gauss_newton(
        &self,
        d0: [f64; 2],
        cfg: &EstimatorConfig,
    ) -> Result<GaussNewton, RejectReason> {
        let (bx, by) = (&self.bx, &self.by);
        let eval = |d: [f64; 2]| -> Option<Normal> {
            let ne = self.normal(|i| {
                let ex = bx[i] - d[0];
                let ey = by[i] - d[1];
                let m = (ex * ex + ey * ey).sqrt();
                if m > 0.0 {
                    (ex / m, ey / m, m)
                } else {
                    (0.0, 0.0, 0.0)
                }
            });
            (ne.cost.is_finite() && ne.b[0].is_finite() && ne.b[1].is_finite()).then_some(ne)
        };
        let mut d = d0;
        let mut cur = eval(d).ok_or(RejectReason::DegenerateGeometry)?;
        let mut converged = false;
        let mut iterations = 0;
        while iterations < cfg.max_iterations {
            let delta = cur.solve().ok_or(RejectReason::DegenerateGeometry)?;
            iterations += 1;
            let norm = delta[0].hypot(delta[1]);
            // step halving guards against overshoot far from the solution
            let mut step = 1.0;
            let (trial, next) = loop {
                let trial = [d[0] + step * delta[0], d[1] + step * delta[1]];
                match eval(trial) {
                    Some(e) if e.cost <= cur.cost + 1e-10 * cur.scale || step < 1e-3 => {
                        break (trial, e)
                    }
                    Some(_) => step *= 0.5,
                    None if step >= 1e-3 => step *= 0.5,
                    None => return Err(RejectReason::DegenerateGeometry),
                }
            };
            d = trial;
            cur = next;
            if norm * step < cfg.tolerance_nt {
                converged = true;
                break;
            }
        }
        Ok(GaussNewton {
            d,
            cur,
            iterations,
            converged,
        })
    }

    /// The background PSD at the spin frequency of |B⊥ − d| on the full sample grid
    /// (invalid samples interpolated).
    fn background(
        &self,
        d: [f64; 2],
        sample_rate: f64,
        f_spin: f64,
        cfg: &EstimatorConfig,
    ) -> Option<Background> {
        let mut mc = vec![f64::NAN; self.n_samples];
        for (k, &i) in self.vidx.iter().enumerate() {
            mc[i] = ((self.bx[k] - d[0]).powi(2) + (self.by[k] - d[1]).powi(2)).sqrt();
        }
        fill_invalid(&mut mc, &self.valid);
        // One planner per thread: a plan (and its twiddles) serves every interval of
        // that length.
        thread_local!(static PLANNER: std::cell::RefCell<FftPlanner<f64>> =
            std::cell::RefCell::new(FftPlanner::new()));
        PLANNER.with(|p| {
            background_psd(
                &mc,
                sample_rate,
                f_spin,
                cfg.psd_band_inner,
                cfg.psd_band_outer,
                cfg.min_psd_bins,
                &mut p.borrow_mut(),
            )
        })
    }

    /// The counter-rotating line: fit Re and Im of the despun corrected field with
    /// (cos φ, sin φ) after the nuisance, w = C₊ e^{iφ} + C₋ e^{−iφ}; |C₋|, nT.
    fn counter_rotating(&self, d: [f64; 2]) -> f64 {
        let (bx, by, spin_index, frac) = (&self.bx, &self.by, &self.spin_index, &self.frac);
        let phase = |i: usize| std::f64::consts::TAU * (spin_index[i] as f64 + frac[i]);
        let despun = |i: usize| {
            let (ex, ey) = (bx[i] - d[0], by[i] - d[1]);
            let (s, c) = phase(i).sin_cos();
            (c * ex - s * ey, s * ex + c * ey)
        };
        let fit_re = self
            .normal(|i| {
                let (s, c) = phase(i).sin_cos();
                (c, s, despun(i).0)
            })
            .solve();
        let fit_im = self
            .normal(|i| {
                let (s, c) = phase(i).sin_cos();
                (c, s, despun(i).1)
            })
            .solve();
        match (fit_re, fit_im) {
            (Some([ar, br]), Some([ai, bi])) => 0.5 * (ar - bi).hypot(ai + br),
            _ => f64::NAN,
        }
    }
}

/// Where the Gauss–Newton iteration ended.
struct GaussNewton {
    d: [f64; 2],
    /// The normal equations at `d`.
    cur: Normal,
    iterations: usize,
    converged: bool,
}

/// Why a fit is not taken (None: it is): not converged, weak field, no spectrum
/// (`has_background` false), σ too large, or a counter-rotating line that an offset
/// cannot make.
fn verdict(fit: &SpinFit, has_background: bool, cfg: &EstimatorConfig) -> Option<RejectReason> {
    let (sigma, counter, median_bperp) =
        (fit.sigma_nt, fit.counter_rotating_nt, fit.median_bperp_nt);
    if !fit.converged {
        Some(RejectReason::NotConverged {
            iterations: fit.iterations,
        })
    } else if !(median_bperp >= cfg.min_bperp_nt) {
        Some(RejectReason::WeakSpinPlaneField {
            median_bperp_nt: median_bperp,
        })
    } else if !has_background {
        Some(RejectReason::InsufficientSpectrum)
    } else {
        let smax = sigma[0].max(sigma[1]);
        // σ of each component of C₋ is about σ_d/√2 (half the sum of two amplitudes).
        let sc = smax / std::f64::consts::SQRT_2;
        if !(smax <= cfg.sigma_threshold_nt) {
            Some(RejectReason::SigmaTooLarge {
                sigma_nt: smax,
                threshold_nt: cfg.sigma_threshold_nt,
            })
        } else if cfg.line_nsigma > 0.0
            && counter > cfg.line_min_nt
            && counter > cfg.line_nsigma * sc
        {
            Some(RejectReason::SpinLineNotOffset {
                counter_nt: counter,
                sigma_nt: sc,
            })
        } else {
            None
        }
    }
}

/// Replace invalid entries by linear interpolation between valid neighbours (nearest
/// valid value at the ends). At least one entry must be valid.
fn fill_invalid(x: &mut [f64], valid: &[bool]) {
    let n = x.len();
    let mut last: Option<usize> = None;
    let mut i = 0;
    while i < n {
        if valid[i] {
            last = Some(i);
            i += 1;
            continue;
        }
        let next = (i..n).find(|&k| valid[k]);
        match (last, next) {
            (Some(a), Some(b)) => {
                for k in i..b {
                    let w = (k - a) as f64 / (b - a) as f64;
                    x[k] = x[a] * (1.0 - w) + x[b] * w;
                }
                i = b;
            }
            (Some(a), None) => {
                let va = x[a];
                for v in x.iter_mut().skip(i) {
                    *v = va;
                }
                i = n;
            }
            (None, Some(b)) => {
                for k in i..b {
                    x[k] = x[b];
                }
                i = b;
            }
            (None, None) => i = n,
        }
    }
}
