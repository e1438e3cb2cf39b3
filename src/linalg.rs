//! The 3×3 algebra of the sensor model, the frames and the small normal
//! equations: one implementation for every stage.

pub type Mat3 = [[f64; 3]; 3];
pub type Vec3 = [f64; 3];

pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for (i, ri) in r.iter_mut().enumerate() {
        for (j, rij) in ri.iter_mut().enumerate() {
            *rij = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

pub fn transpose(m: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for (i, ri) in r.iter_mut().enumerate() {
        for (j, rij) in ri.iter_mut().enumerate() {
            *rij = m[j][i];
        }
    }
    r
}

/// The cofactor matrix: `cof[i][j]` = (−1)^(i+j) × the minor without row i, column j.
fn cofactors(m: &Mat3) -> Mat3 {
    let c = |r: usize, k: usize| {
        // Cyclic indices give the sign of the cofactor without a (−1)^(r+k).
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        m[r1][k1] * m[r2][k2] - m[r1][k2] * m[r2][k1]
    };
    [
        [c(0, 0), c(0, 1), c(0, 2)],
        [c(1, 0), c(1, 1), c(1, 2)],
        [c(2, 0), c(2, 1), c(2, 2)],
    ]
}

pub fn det(m: &Mat3) -> f64 {
    let c = cofactors(m);
    m[0][0] * c[0][0] + m[0][1] * c[0][1] + m[0][2] * c[0][2]
}

/// Inverse by the adjugate; None where |det| is negligible against the entries
/// (below 1e-12 of the largest entry cubed) or not finite.
pub fn invert(m: &Mat3) -> Option<Mat3> {
    let cof = cofactors(m);
    let det = m[0][0] * cof[0][0] + m[0][1] * cof[0][1] + m[0][2] * cof[0][2];
    let scale = m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    if !det.is_finite() || det.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| cof[j][i] / det)
    }))
}

/// x with a·x = b by Cramer's rule; None if det a is zero or not finite. For
/// normal equations whose scale the caller has already fixed (no relative test).
pub fn solve(a: &Mat3, b: Vec3) -> Option<Vec3> {
    let d = det(a);
    if !d.is_finite() || d.abs() <= 1e-300 {
        return None;
    }
    Some(std::array::from_fn(|k| {
        let mut m = *a;
        for r in 0..3 {
            m[r][k] = b[r];
        }
        det(&m) / d
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against hand-computed values: a matrix with integer inverse and a system.
    #[test]
    fn hand_computed() {
        let m = [[2.0, 0.0, 1.0], [1.0, 1.0, 0.0], [0.0, 3.0, 1.0]];
        assert_eq!(det(&m), 5.0);
        let inv = invert(&m).unwrap();
        let want = [[0.2, 0.6, -0.2], [-0.2, 0.4, 0.2], [0.6, -1.2, 0.4]];
        for i in 0..3 {
            for j in 0..3 {
                assert!((inv[i][j] - want[i][j]).abs() < 1e-15, "{inv:?}");
            }
        }
        let x = solve(&m, [3.0, 2.0, 4.0]).unwrap();
        for (k, w) in [1.0, 1.0, 1.0].iter().enumerate() {
            assert!((x[k] - w).abs() < 1e-15, "{x:?}");
        }
        let p = mat_mul(&m, &inv);
        for i in 0..3 {
            for j in 0..3 {
                let e = if i == j { 1.0 } else { 0.0 };
                assert!((p[i][j] - e).abs() < 1e-15, "{p:?}");
            }
        }
        assert_eq!(transpose(&m)[0], [2.0, 1.0, 0.0]);
        assert_eq!(mat_vec(&m, [1.0, 2.0, 3.0]), [5.0, 3.0, 9.0]);
    }

    #[test]
    fn singular_and_non_finite_are_refused() {
        let s = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]];
        assert!(invert(&s).is_none());
        assert!(solve(&s, [1.0, 1.0, 1.0]).is_none());
        let mut n = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        n[1][1] = f64::NAN;
        assert!(invert(&n).is_none());
        assert!(solve(&n, [1.0, 1.0, 1.0]).is_none());
    }
}
