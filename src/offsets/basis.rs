//! Nuisance bases with local support (per-sample `k` non-zero values at consecutive
//! indices) and the banded Cholesky solver for their Gram matrix.

/// Local basis evaluated at the valid samples of an interval.
#[derive(Debug, Clone)]
pub(crate) struct LocalBasis {
    /// Values per sample.
    pub k: usize,
    /// Number of basis functions.
    pub nb: usize,
    /// First basis index touched by each sample.
    pub start: Vec<usize>,
    /// `k` values per sample, row-major.
    pub vals: Vec<f64>,
}

impl LocalBasis {
    /// Uniform cubic B-splines in the spin count `u = j + (t − s_j)/(s_{j+1} − s_j)`,
    /// knots at the spin boundaries; `n_spins + 3` functions.
    pub fn cubic_spline(spin_index: &[usize], frac: &[f64], n_spins: usize) -> Self {
        let k = 4;
        let mut vals = Vec::with_capacity(k * frac.len());
        for &x in frac {
            let x2 = x * x;
            let x3 = x2 * x;
            let omx = 1.0 - x;
            vals.push(omx * omx * omx / 6.0);
            vals.push((3.0 * x3 - 6.0 * x2 + 4.0) / 6.0);
            vals.push((-3.0 * x3 + 3.0 * x2 + 3.0 * x + 1.0) / 6.0);
            vals.push(x3 / 6.0);
        }
        LocalBasis {
            k,
            nb: n_spins + 3,
            start: spin_index.to_vec(),
            vals,
        }
    }

    /// Independent Legendre polynomials of degree `0..=degree` per spin.
    pub fn per_spin_polynomial(
        spin_index: &[usize],
        frac: &[f64],
        n_spins: usize,
        degree: usize,
    ) -> Self {
        let k = degree + 1;
        let mut vals = Vec::with_capacity(k * frac.len());
        for &x in frac {
            let y = 2.0 * x - 1.0;
            // Legendre recursion: (n+1) P_{n+1} = (2n+1) y P_n − n P_{n−1}
            let mut p0 = 1.0;
            let mut p1 = y;
            vals.push(p0);
            if k > 1 {
                vals.push(p1);
            }
            for n in 1..k.saturating_sub(1) {
                let nf = n as f64;
                let p2 = ((2.0 * nf + 1.0) * y * p1 - nf * p0) / (nf + 1.0);
                vals.push(p2);
                p0 = p1;
                p1 = p2;
            }
        }
        LocalBasis {
            k,
            nb: n_spins * k,
            start: spin_index.iter().map(|&j| j * k).collect(),
            vals,
        }
    }

    /// Half bandwidth of the Gram matrix.
    pub fn half_bandwidth(&self) -> usize {
        self.k - 1
    }

    /// Gram matrix `BᵀB` in lower band storage.
    pub fn gram(&self) -> Band {
        let w = self.half_bandwidth();
        let mut g = Band::zeros(self.nb, w);
        for (i, &j0) in self.start.iter().enumerate() {
            let v = &self.vals[i * self.k..(i + 1) * self.k];
            for a in 0..self.k {
                for b in 0..=a {
                    g.add(j0 + a, j0 + b, v[a] * v[b]);
                }
            }
        }
        g
    }

    /// Accumulate `Bᵀ y` for three values of sample `i` at once into `out`
    /// (interleaved per basis function): one pass over the sample's weights instead
    /// of three, each sum still taken in sample order.
    #[inline]
    pub fn accumulate3(&self, i: usize, y: [f64; 3], out: &mut [[f64; 3]]) {
        let j0 = self.start[i];
        if self.k == 4 {
            let v: &[f64; 4] = self.vals[i * 4..i * 4 + 4].try_into().unwrap();
            let o: &mut [[f64; 3]; 4] = (&mut out[j0..j0 + 4]).try_into().unwrap();
            for (o, &vv) in o.iter_mut().zip(v) {
                o[0] += vv * y[0];
                o[1] += vv * y[1];
                o[2] += vv * y[2];
            }
            return;
        }
        let v = &self.vals[i * self.k..(i + 1) * self.k];
        for (o, &vv) in out[j0..j0 + self.k].iter_mut().zip(v) {
            o[0] += vv * y[0];
            o[1] += vv * y[1];
            o[2] += vv * y[2];
        }
    }
}

/// Symmetric band matrix, lower storage: `a[i*(w+1) + d] = A(i, i−d)`.
#[derive(Debug, Clone)]
pub(crate) struct Band {
    pub n: usize,
    pub w: usize,
    pub a: Vec<f64>,
}

impl Band {
    pub fn zeros(n: usize, w: usize) -> Self {
        Band {
            n,
            w,
            a: vec![0.0; n * (w + 1)],
        }
    }

    #[inline]
    fn idx(&self, i: usize, j: usize) -> usize {
        debug_assert!(j <= i && i - j <= self.w);
        i * (self.w + 1) + (i - j)
    }

    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        let k = self.idx(i, j);
        self.a[k] += v;
    }

    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i - j > self.w {
            0.0
        } else {
            self.a[self.idx(i, j)]
        }
    }

    /// In-place Cholesky factorisation with a relative ridge on the diagonal (so basis
    /// functions without support get a zero coefficient instead of a failure).
    /// Returns `None` if the matrix is not positive definite.
    pub fn cholesky(mut self, rel_ridge: f64) -> Option<Cholesky> {
        let n = self.n;
        let w = self.w;
        let maxdiag = (0..n).map(|i| self.get(i, i)).fold(0.0_f64, f64::max);
        if !(maxdiag > 0.0) || !maxdiag.is_finite() {
            return None;
        }
        let ridge = rel_ridge * maxdiag;
        for i in 0..n {
            let k = self.idx(i, i);
            self.a[k] += ridge;
        }
        for i in 0..n {
            let j_lo = i.saturating_sub(w);
            for j in j_lo..=i {
                let mut s = self.get(i, j);
                let k_lo = j_lo.max(j.saturating_sub(w));
                for k in k_lo..j {
                    s -= self.get(i, k) * self.get(j, k);
                }
                let id = self.idx(i, j);
                if i == j {
                    if !(s > 0.0) {
                        return None;
                    }
                    self.a[id] = s.sqrt();
                } else {
                    self.a[id] = s / self.get(j, j);
                }
            }
        }
        Some(Cholesky { l: self })
    }
}

/// Banded Cholesky factor `L` (`A = L Lᵀ`).
#[derive(Debug, Clone)]
pub(crate) struct Cholesky {
    l: Band,
}

impl Cholesky {
    /// Solve `A x = b` in place.
    pub fn solve(&self, b: &mut [f64]) {
        let n = self.l.n;
        let w = self.l.w;
        for i in 0..n {
            let mut s = b[i];
            for k in i.saturating_sub(w)..i {
                s -= self.l.get(i, k) * b[k];
            }
            b[i] = s / self.l.get(i, i);
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in i + 1..(i + w + 1).min(n) {
                s -= self.l.get(k, i) * b[k];
            }
            b[i] = s / self.l.get(i, i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn banded_cholesky_matches_dense_solution() {
        // Random-ish SPD band matrix from a spline basis
        let n = 200;
        let frac: Vec<f64> = (0..n).map(|i| (i % 20) as f64 / 20.0).collect();
        let spin: Vec<usize> = (0..n).map(|i| i / 20).collect();
        let b = LocalBasis::cubic_spline(&spin, &frac, 10);
        let g = b.gram();
        let ch = g.clone().cholesky(0.0).expect("spd");
        let x_true: Vec<f64> = (0..b.nb).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut rhs = vec![0.0; b.nb];
        for i in 0..b.nb {
            for j in 0..b.nb {
                rhs[i] += g.get(i, j) * x_true[j];
            }
        }
        ch.solve(&mut rhs);
        for (a, b) in rhs.iter().zip(&x_true) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }

    #[test]
    fn legendre_values() {
        let b = LocalBasis::per_spin_polynomial(&[0], &[1.0], 1, 3);
        assert_eq!(b.vals, vec![1.0, 1.0, 1.0, 1.0]);
        let b = LocalBasis::per_spin_polynomial(&[0], &[0.75], 1, 2);
        // y = 0.5: P2 = (3y²−1)/2 = −0.125
        assert!((b.vals[2] + 0.125).abs() < 1e-15);
    }
}
