//! Background power spectral density of the corrected magnitude next to the spin
//! frequency (see docs/offsets.md, "Error estimate").

use rustfft::{num_complex::Complex, FftPlanner};

/// Result of the background estimate.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Background {
    /// One-sided PSD at the spin frequency, nT²/Hz.
    pub psd: f64,
    /// Local spectral index `a` of the power-law fit `S ∝ f^a`.
    pub index: f64,
}

/// Variance inflation of a band mean of Hann-windowed periodogram ordinates:
/// `1 + 2 (4/9) + 2 (1/36)`.
const HANN_VAR_FACTOR: f64 = 1.0 + 8.0 / 9.0 + 1.0 / 18.0;

/// Smallest `n' ≥ n` of the form 2^a 3^b 5^c (fast FFT length).
fn fast_len(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for p in [2, 3, 5] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return m;
        }
        m += 1;
    }
}

/// The Hann window of `n` points, kept per thread for the last few lengths (the
/// intervals of an orbit share a handful).
fn hann(n: usize) -> std::rc::Rc<Vec<f64>> {
    use std::cell::RefCell;
    use std::rc::Rc;
    thread_local!(static CACHE: RefCell<Vec<Rc<Vec<f64>>>> = const { RefCell::new(Vec::new()) });
    CACHE.with(|c| {
        let mut c = c.borrow_mut();
        if let Some(w) = c.iter().find(|w| w.len() == n) {
            return Rc::clone(w);
        }
        let denom = (n - 1).max(1) as f64;
        let w: Vec<f64> = (0..n)
            .map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / denom).cos())
            .collect();
        let w = Rc::new(w);
        if c.len() >= 8 {
            c.remove(0);
        }
        c.push(Rc::clone(&w));
        w
    })
}

/// Estimate the one-sided PSD of the uniformly sampled series `x` (sample rate
/// `fs_hz`) at frequency `f0`, from the bands `[f0/outer, f0/inner]` and
/// `[f0·inner, f0·outer]`.
///
/// The series is first-differenced (pre-whitening against the red background),
/// Hann-windowed and transformed; the periodogram is divided by the differencing
/// response `4 sin²(π f/fs)`. A power law `S(f) = S0 (f/f0)^a` is then fitted exactly
/// to the two band means (accounting for the bin frequencies inside each band), and
/// `S0` is returned. Returns `None` if either band holds fewer than `min_bins`
/// independent (unpadded) bins or the spectrum is not positive.
pub(crate) fn background_psd(
    x: &[f64],
    fs_hz: f64,
    f0: f64,
    inner: f64,
    outer: f64,
    min_bins: f64,
    planner: &mut FftPlanner<f64>,
) -> Option<Background> {
    let n = x.len();
    if n < 8 || !(fs_hz > 0.0) || !(f0 > 0.0) || f0 * outer >= 0.5 * fs_hz {
        return None;
    }
    let duration = n as f64 / fs_hz;
    let lo_band = (f0 / outer, f0 / inner);
    let hi_band = (f0 * inner, f0 * outer);
    if (lo_band.1 - lo_band.0) * duration < min_bins
        || (hi_band.1 - hi_band.0) * duration < min_bins
    {
        return None;
    }
    // first difference, mean removed
    let nd = n - 1;
    let mut y: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let mean = y.iter().sum::<f64>() / nd as f64;
    let len = fast_len(nd);
    let mut buf: Vec<Complex<f64>> = vec![Complex::new(0.0, 0.0); len];
    let mut wsum2 = 0.0;
    let window = hann(nd);
    for (k, v) in y.iter_mut().enumerate() {
        let w = window[k];
        wsum2 += w * w;
        buf[k] = Complex::new((*v - mean) * w, 0.0);
    }
    if !(wsum2 > 0.0) {
        return None;
    }
    let fft = planner.plan_fft_forward(len);
    fft.process(&mut buf);
    let df = fs_hz / len as f64;
    let norm = 2.0 / (fs_hz * wsum2);
    let band = |lo: f64, hi: f64| -> Vec<(f64, f64)> {
        let j0 = (lo / df).ceil().max(1.0) as usize;
        let j1 = ((hi / df).floor() as usize).min(len / 2 - 1);
        (j0..=j1)
            .map(|j| {
                let f = j as f64 * df;
                let s = (std::f64::consts::PI * f / fs_hz).sin();
                let resp = 4.0 * s * s;
                (f / f0, buf[j].norm_sqr() * norm / resp)
            })
            .collect()
    };
    let lo = band(lo_band.0, lo_band.1);
    let hi = band(hi_band.0, hi_band.1);
    if lo.is_empty() || hi.is_empty() {
        return None;
    }
    let mean_p = |v: &[(f64, f64)]| v.iter().map(|p| p.1).sum::<f64>() / v.len() as f64;
    let m_lo = mean_p(&lo);
    let m_hi = mean_p(&hi);
    if !(m_lo > 0.0 && m_hi > 0.0 && m_lo.is_finite() && m_hi.is_finite()) {
        return None;
    }
    // mean of (f/f0)^a over the bins of a band
    let shape =
        |v: &[(f64, f64)], a: f64| v.iter().map(|p| p.0.powf(a)).sum::<f64>() / v.len() as f64;
    let target = (m_hi / m_lo).ln();
    let ratio = |a: f64| (shape(&hi, a) / shape(&lo, a)).ln();
    // ratio(a) is strictly increasing; bisection on a bounded index range
    let (mut a_lo, mut a_hi) = (-8.0_f64, 8.0_f64);
    let a = if target <= ratio(a_lo) {
        a_lo
    } else if target >= ratio(a_hi) {
        a_hi
    } else {
        for _ in 0..60 {
            let mid = 0.5 * (a_lo + a_hi);
            if ratio(mid) < target {
                a_lo = mid;
            } else {
                a_hi = mid;
            }
        }
        0.5 * (a_lo + a_hi)
    };
    // geometric mean of the two band-based estimates (identical unless clamped)
    let s_lo = m_lo / shape(&lo, a);
    let s_hi = m_hi / shape(&hi, a);
    // Second-order bias of the (log-linear) interpolation from noisy band means:
    // E[S] ≈ S (1 − λ(1−λ)(v_lo + v_hi)/2), λ the interpolation weight of the upper
    // band and v the relative variance of a band mean, 1.944/W for W unpadded Hann
    // periodogram bins (adjacent-bin correlations 4/9 and 1/36).
    let mean_ln = |v: &[(f64, f64)]| v.iter().map(|p| p.0.ln()).sum::<f64>() / v.len() as f64;
    let (c_lo, c_hi) = (mean_ln(&lo), mean_ln(&hi));
    let lambda = (-c_lo / (c_hi - c_lo)).clamp(0.0, 1.0);
    let v_lo = HANN_VAR_FACTOR / ((lo_band.1 - lo_band.0) * duration);
    let v_hi = HANN_VAR_FACTOR / ((hi_band.1 - hi_band.0) * duration);
    let bias = 1.0 - 0.5 * lambda * (1.0 - lambda) * (v_lo + v_hi);
    let psd = (s_lo * s_hi).sqrt() / bias.max(0.5);
    psd.is_finite().then_some(Background { psd, index: a })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn white_noise_psd() {
        let fs = 16.0;
        let sigma: f64 = 0.01;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let nd = Normal::new(0.0, sigma).unwrap();
        let mut planner = FftPlanner::new();
        let mut acc = 0.0;
        let trials: usize = std::env::var("PSD_TRIALS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(40);
        for _ in 0..trials {
            let x: Vec<f64> = (0..14400).map(|_| nd.sample(&mut rng)).collect();
            let b = background_psd(&x, fs, 0.05, 1.08, 1.8, 4.0, &mut planner).unwrap();
            acc += b.psd;
        }
        let expected = 2.0 * sigma * sigma / fs;
        let ratio = acc / trials as f64 / expected;
        eprintln!("white PSD ratio {ratio} over {trials}");
        assert!((ratio - 1.0).abs() < 0.05, "ratio {ratio}");
    }

    #[test]
    fn fast_len_values() {
        assert_eq!(fast_len(14399), 14400);
        assert_eq!(fast_len(7), 8);
        assert_eq!(fast_len(1), 1);
    }
}
