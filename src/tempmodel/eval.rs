//! Evaluation of the fitted model: o(t) at its nodes or composed exactly, the
//! response, the branch, its breaks and kinks.

use super::response::MAX_TERMS;
use super::{count_le, dtheta_correction_deg, thermal, TempModel, WindowFit};
use crate::time::Tt2000;

/// Evaluation state for increasing times (any order is still correct, just slower).
struct EvalCursor {
    temp: thermal::Cursor,
    seg: usize,
    win: usize,
}

impl TempModel {
    /// The segment (number of jumps at or before t) of time t.
    pub fn segment_at(&self, t: Tt2000) -> usize {
        self.jumps.iter().filter(|j| j.t <= t.0).count()
    }

    fn jump_times(&self) -> impl Iterator<Item = i64> + '_ {
        self.jumps.iter().map(|j| j.t)
    }

    /// The lagged drive terms and the shadowed fraction at t for one axis (zeros
    /// without a response).
    pub fn drive_at(&self, axis: usize, t: Tt2000) -> ([f64; MAX_TERMS], f64) {
        match &self.lagged[axis] {
            Some(lg) => self.drive.at(lg, t.0),
            None => ([0.0; MAX_TERMS], 0.0),
        }
    }

    /// o1(t), o2(t) at the given times, nT (NaN where T_S is not covered): the
    /// model at its nodes, linear in between ([`grid`]). O(len) for sorted times.
    pub fn eval(&self, t: &[i64]) -> [Vec<f64>; 2] {
        self.grid.eval(t)
    }

    /// The model itself at the given times (the branch of T_S(t), the lagged eclipse
    /// response, the time terms, the blend of the windows), not through its nodes;
    /// [`TempModel::eval`] differs from it by the curvature between nodes only.
    /// O(len) for sorted times.
    pub fn eval_exact(&self, t: &[i64]) -> [Vec<f64>; 2] {
        let jt: Vec<i64> = self.jump_times().collect();
        let centres: Vec<i64> = self.windows.iter().map(|w| w.t_centre).collect();
        let mut c = EvalCursor {
            temp: thermal::Cursor::default(),
            seg: 0,
            win: 0,
        };
        let mut o1 = Vec::with_capacity(t.len());
        let mut o2 = Vec::with_capacity(t.len());
        for &x in t {
            let v = self.eval_one(&mut c, &jt, &centres, x);
            o1.push(v[0]);
            o2.push(v[1]);
        }
        [o1, o2]
    }

    /// o1, o2 at one time.
    pub fn eval_at(&self, t: Tt2000) -> [f64; 2] {
        let r = self.eval(&[t.0]);
        [r[0][0], r[1][0]]
    }

    /// The eclipse response H(t) per axis (blended like o(t)), nT.
    pub fn response_at(&self, t: i64) -> [f64; 2] {
        let mut out = [0.0; 2];
        if self.windows.is_empty() {
            return out;
        }
        let nc = self.windows.partition_point(|w| w.t_centre <= t);
        for (axis, o) in out.iter_mut().enumerate() {
            let (x, s) = self.drive_at(axis, Tt2000(t));
            *o = self.blend(nc, t, |w| w.response(axis, t, &x, s));
        }
        out
    }

    /// Whether t lies in a thermal eclipse between its half-light entry and exit (the
    /// eclipse branch o^E = o^A + H; the response itself acts from the first loss of
    /// light on and decays after the eclipse).
    pub fn is_eclipse(&self, t: Tt2000) -> bool {
        let t = t.0;
        self.eclipses.iter().any(|e| {
            e.thermal && t >= e.shadow.half_light_entry() && t < e.shadow.half_light_exit()
        })
    }

    #[inline]
    pub(super) fn blend(&self, nc: usize, t: i64, f: impl Fn(&WindowFit) -> f64) -> f64 {
        let m = self.windows.len();
        if nc == 0 || nc == m {
            f(&self.windows[nc.min(m - 1)])
        } else {
            let (w0, w1) = (&self.windows[nc - 1], &self.windows[nc]);
            let w = (t - w0.t_centre) as f64 / (w1.t_centre - w0.t_centre) as f64;
            (1.0 - w) * f(w0) + w * f(w1)
        }
    }

    #[inline]
    fn eval_one(&self, c: &mut EvalCursor, jt: &[i64], centres: &[i64], t: i64) -> [f64; 2] {
        let temp = self.smoothed.eval_with(&mut c.temp, t);
        if temp.is_nan() {
            return [f64::NAN; 2];
        }
        let seg = count_le(jt, t, &mut c.seg);
        let nc = count_le(centres, t, &mut c.win);
        let mut out = [0.0; 2];
        for (axis, o) in out.iter_mut().enumerate() {
            let (x, s) = self.drive_at(axis, Tt2000(t));
            *o = self.blend(nc, t, |w| w.value(axis, t, temp, seg, &x, s));
        }
        out
    }

    /// Times of the forced discontinuities of o(t), sorted: the jumps, and the edges
    /// of a sharp thermal eclipse (no penumbra) where a window keeps a step term. At
    /// such a time tb the model changes between t < tb and t ≥ tb; everywhere else
    /// o(t) is continuous.
    pub fn breaks(&self) -> Vec<i64> {
        let mut b: Vec<i64> = self.jump_times().collect();
        let stepped = self
            .windows
            .iter()
            .any(|w| w.step.iter().any(|s| s.is_some()));
        if stepped {
            for e in self.eclipses.iter().filter(|e| e.thermal) {
                let sh = &e.shadow;
                if let Some((u0, u1)) = sh.umbra {
                    if u0 == sh.start {
                        b.push(sh.start);
                    }
                    if u1 == sh.end {
                        b.push(sh.end);
                    }
                }
            }
        }
        b.sort_unstable();
        b.dedup();
        b
    }

    /// What to add to the prior's dTheta_1, dTheta_2 (degrees) so that the spin-axis
    /// field no longer leaks into the spin-plane sensors, for their gains `g`.
    pub fn dtheta_correction_deg(&self, g: [f64; 2]) -> [f64; 2] {
        dtheta_correction_deg(self.coupling, g)
    }

    /// Times where o(t) may kink besides T_S's housekeeping samples: the edges of the
    /// thermal eclipses (first loss of light, umbra entry and exit, full light), sorted.
    pub fn kinks(&self) -> Vec<i64> {
        let mut k: Vec<i64> = self
            .eclipses
            .iter()
            .filter(|e| e.thermal)
            .flat_map(|e| {
                let s = &e.shadow;
                let u = s.umbra.unwrap_or((s.start, s.end));
                [s.start, u.0, u.1, s.end]
            })
            .collect();
        k.sort_unstable();
        k.dedup();
        k
    }
}
