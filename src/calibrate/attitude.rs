//! DMPA → GSE from the spin axis (L1 contract §3).
//!
//! z = the spin axis in GSE (linearly interpolated between state samples and
//! renormalised), x = the unit projection of GSE +X onto the plane normal to z,
//! y = z × x; B_GSE = [x y z]·B_DMPA.

use super::CalibrateError;
use crate::sensor::{Mat3, Vec3};

fn norm(v: Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The DMPA basis in GSE as the columns of a matrix: B_GSE = M·B_DMPA.
/// None if the axis is not finite, has zero length or lies along GSE X (then x
/// is undefined).
pub fn dmpa_basis_gse(axis: Vec3) -> Option<Mat3> {
    let n = norm(axis);
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let z = [axis[0] / n, axis[1] / n, axis[2] / n];
    // x = X − (X·z) z, normalised.
    let xp = [1.0 - z[0] * z[0], -z[0] * z[1], -z[0] * z[2]];
    let nx = norm(xp);
    if nx.is_nan() || nx <= 1e-9 {
        return None;
    }
    let x = [xp[0] / nx, xp[1] / nx, xp[2] / nx];
    let y = [
        z[1] * x[2] - z[2] * x[1],
        z[2] * x[0] - z[0] * x[2],
        z[0] * x[1] - z[1] * x[0],
    ];
    Some([[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]])
}

/// The spin-axis series of the state samples.
#[derive(Clone, Copy, Debug)]
pub struct Attitude<'a> {
    epoch: &'a [i64],
    axis: &'a [[f64; 3]],
    max_gap_ns: i64,
}

impl<'a> Attitude<'a> {
    /// `state_epoch` strictly increasing, one axis per time; interpolation across a
    /// gap longer than `max_gap_s` gives no attitude.
    pub fn new(
        state_epoch: &'a [i64],
        spin_axis_gse: &'a [[f64; 3]],
        max_gap_s: f64,
    ) -> Result<Self, CalibrateError> {
        super::check_len("spin_axis_gse", spin_axis_gse.len(), state_epoch.len())?;
        super::check_increasing("state_epoch", state_epoch)?;
        if !(max_gap_s > 0.0 && max_gap_s.is_finite()) {
            return Err(CalibrateError::Config(format!(
                "max_state_gap_s must be a finite number > 0, got {max_gap_s}"
            )));
        }
        Ok(Attitude {
            epoch: state_epoch,
            axis: spin_axis_gse,
            max_gap_ns: (max_gap_s * 1e9).min(i64::MAX as f64) as i64,
        })
    }

    /// The interpolated, renormalised axis at t; None outside the state coverage or
    /// across a long gap.
    pub fn axis_at(&self, t: i64) -> Option<Vec3> {
        let j = self.epoch.partition_point(|&s| s <= t).checked_sub(1)?;
        self.interp(j, t)
    }

    /// The DMPA basis at t (see [`dmpa_basis_gse`]).
    pub fn basis_at(&self, t: i64) -> Option<Mat3> {
        self.axis_at(t).and_then(dmpa_basis_gse)
    }

    pub fn cursor(&self) -> AttitudeCursor<'a> {
        AttitudeCursor {
            att: *self,
            j: usize::MAX,
        }
    }

    /// j: last state sample at or before t.
    fn interp(&self, j: usize, t: i64) -> Option<Vec3> {
        let (e, a) = (self.epoch, self.axis);
        if t == e[j] {
            return Some(a[j]);
        }
        if j + 1 >= e.len() || e[j + 1] - e[j] > self.max_gap_ns {
            return None;
        }
        let w = (t - e[j]) as f64 / (e[j + 1] - e[j]) as f64;
        let v = [
            a[j][0] + w * (a[j + 1][0] - a[j][0]),
            a[j][1] + w * (a[j + 1][1] - a[j][1]),
            a[j][2] + w * (a[j + 1][2] - a[j][2]),
        ];
        let n = norm(v);
        (n.is_finite() && n > 0.0).then(|| [v[0] / n, v[1] / n, v[2] / n])
    }
}

/// Attitude lookups for increasing times.
#[derive(Clone, Debug)]
pub struct AttitudeCursor<'a> {
    att: Attitude<'a>,
    j: usize,
}

impl AttitudeCursor<'_> {
    pub fn axis_at(&mut self, t: i64) -> Option<Vec3> {
        let e = self.att.epoch;
        let holds = |j: usize| j < e.len() && e[j] <= t && (j + 1 >= e.len() || t < e[j + 1]);
        if !holds(self.j) {
            let next = self.j.wrapping_add(1);
            self.j = if self.j != usize::MAX && holds(next) {
                next
            } else {
                e.partition_point(|&s| s <= t).checked_sub(1)?
            };
        }
        self.att.interp(self.j, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_and_gaps() {
        let e = [0i64, 10, 20, 1000];
        let a = [
            [0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
        ];
        let att = Attitude::new(&e, &a, 100e-9).unwrap();
        let v = att.axis_at(5).unwrap();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((v[1] - h).abs() < 1e-15 && (v[2] - h).abs() < 1e-15);
        assert!(att.axis_at(-1).is_none());
        assert!(att.axis_at(500).is_none()); // gap of 980 ns > 100 ns
        assert_eq!(att.axis_at(1000), Some([1.0, 0.0, 0.0]));
        assert!(att.axis_at(1001).is_none());
        // Axis along X: no DMPA x.
        assert!(att.basis_at(1000).is_none());
        let mut c = att.cursor();
        for t in -3..1005 {
            assert_eq!(c.axis_at(t), att.axis_at(t));
        }
        assert!(Attitude::new(&[0, 0], &a[..2], 1.0).is_err());
        assert!(Attitude::new(&e, &a[..2], 1.0).is_err());
    }
}
