//! Piecewise-linear curves (linear B-splines) and the small dense SPD solver the
//! fits use.

use serde::{Deserialize, Serialize};

/// A continuous piecewise-linear curve through (knots[j], coef[j]); constant beyond
/// the end knots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PwLinear {
    pub knots: Vec<f64>,
    pub coef: Vec<f64>,
}

impl PwLinear {
    /// (j, w): value = (1−w) c_j + w c_{j+1}; clamps outside the knot range.
    #[inline]
    pub fn basis(knots: &[f64], x: f64) -> (usize, f64) {
        let m = knots.len();
        if m < 2 || x <= knots[0] || x.is_nan() {
            return (0, 0.0);
        }
        if x >= knots[m - 1] {
            return (m - 2, 1.0);
        }
        let j = knots.partition_point(|&k| k <= x) - 1;
        (j, (x - knots[j]) / (knots[j + 1] - knots[j]))
    }

    /// The curve at x (NaN for NaN x).
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        if x.is_nan() || self.coef.is_empty() {
            return f64::NAN;
        }
        if self.coef.len() == 1 {
            return self.coef[0];
        }
        let (j, w) = Self::basis(&self.knots, x);
        (1.0 - w) * self.coef[j] + w * self.coef[j + 1]
    }

    /// The penalised least-squares curve (P-spline) on uniform `knots` through
    /// weighted points (x, y, w): Σ w (y − c(x))² + λ w̄ Σ (second difference)².
    /// None with fewer than 2 knots or a singular system.
    pub fn fit_penalised(knots: Vec<f64>, pts: &[(f64, f64, f64)], lambda: f64) -> Option<Self> {
        let n = knots.len();
        if n < 2 || pts.is_empty() {
            return None;
        }
        let mut m = Spd::zeros(n);
        let mut rhs = vec![0.0; n];
        let wbar = pts.iter().map(|p| p.2).sum::<f64>() / pts.len() as f64;
        for &(x, y, w) in pts {
            let (j, f) = Self::basis(&knots, x);
            for (r, xr) in [(j, 1.0 - f), (j + 1, f)] {
                rhs[r] += w * xr * y;
                for (c, xc) in [(j, 1.0 - f), (j + 1, f)] {
                    m.add(r, c, w * xr * xc);
                }
            }
        }
        m.add_second_difference(0, n, lambda * wbar);
        for k in 0..n {
            m.add(k, k, 1e-9 * wbar);
        }
        if !m.factor() {
            return None;
        }
        let coef = m.solve(&rhs);
        coef.iter()
            .all(|c| c.is_finite())
            .then_some(PwLinear { knots, coef })
    }
}

/// Dense symmetric positive-definite matrix, row-major n×n, with Cholesky solve.
pub(crate) struct Spd {
    pub n: usize,
    pub a: Vec<f64>,
}

impl Spd {
    pub fn zeros(n: usize) -> Self {
        Spd {
            n,
            a: vec![0.0; n * n],
        }
    }
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        self.a[i * self.n + j] += v;
    }
    /// `lam` Σ_j (c_{j−1} − 2c_j + c_{j+1})² on the coefficients `first..first + n`
    /// (uniform knots).
    pub fn add_second_difference(&mut self, first: usize, n: usize, lam: f64) {
        for j in 1..n.saturating_sub(1) {
            let d = [(j - 1, 1.0), (j, -2.0), (j + 1, 1.0)];
            for &(r, xr) in &d {
                for &(c, xc) in &d {
                    self.add(first + r, first + c, lam * xr * xc);
                }
            }
        }
    }

    /// In-place Cholesky (lower factor); false if not positive definite.
    pub fn factor(&mut self) -> bool {
        let n = self.n;
        let a = &mut self.a;
        for j in 0..n {
            let mut d = a[j * n + j];
            for k in 0..j {
                d -= a[j * n + k] * a[j * n + k];
            }
            if d.is_nan() || d <= 0.0 || d.is_infinite() {
                return false;
            }
            let d = d.sqrt();
            a[j * n + j] = d;
            for i in j + 1..n {
                let mut s = a[i * n + j];
                for k in 0..j {
                    s -= a[i * n + k] * a[j * n + k];
                }
                a[i * n + j] = s / d;
            }
        }
        true
    }
    /// Solves with the factor from [`Spd::factor`].
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let n = self.n;
        let a = &self.a;
        let mut y = b.to_vec();
        for i in 0..n {
            let mut s = y[i];
            for k in 0..i {
                s -= a[i * n + k] * y[k];
            }
            y[i] = s / a[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            for k in i + 1..n {
                s -= a[k * n + i] * y[k];
            }
            y[i] = s / a[i * n + i];
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_clamps_and_interpolates() {
        let p = PwLinear {
            knots: vec![0.0, 1.0, 3.0],
            coef: vec![1.0, 2.0, 0.0],
        };
        assert_eq!(p.eval(-5.0), 1.0);
        assert_eq!(p.eval(0.5), 1.5);
        assert_eq!(p.eval(2.0), 1.0);
        assert_eq!(p.eval(9.0), 0.0);
        assert!(p.eval(f64::NAN).is_nan());
    }

    #[test]
    fn cholesky_solves() {
        let mut m = Spd::zeros(2);
        m.add(0, 0, 4.0);
        m.add(0, 1, 2.0);
        m.add(1, 0, 2.0);
        m.add(1, 1, 3.0);
        assert!(m.factor());
        let x = m.solve(&[2.0, 1.0]);
        assert!((4.0 * x[0] + 2.0 * x[1] - 2.0).abs() < 1e-12);
        assert!((2.0 * x[0] + 3.0 * x[1] - 1.0).abs() < 1e-12);
        let mut z = Spd::zeros(1);
        assert!(!z.factor());
    }
}
