//! o(t) on its nodes: the model is evaluated exactly at every time where it can
//! change slope or step, and is linear in between (docs/temperature-model.md §5.1).
//!
//! The nodes are the housekeeping times (T_S is linear between them), the times
//! where the linear T_S(t) crosses a knot of a temperature branch, the ends of the
//! T_S coverage and of its gaps, both sides of every jump and eclipse edge, the
//! seam ramp ends, the window centres (the blend weight) and the knots of the
//! recovery and onset terms. Between two nodes every window's o(t) is then linear
//! in t, and only the blend of two windows (a product of two linear functions)
//! leaves a curvature: |w′·Δo′|·h²/4 for a node spacing h, about 1e-8 nT at
//! h = 10 s. The tables stage compresses this function, so its L∞ bound at the
//! nodes holds at every time between them (`pipeline::tables_instrument`).

use super::TempModel;

/// o1, o2 at the nodes of the model, sorted by time; NaN where T_S is not covered.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NodeGrid {
    pub t: Vec<i64>,
    pub o: [Vec<f64>; 2],
}

impl NodeGrid {
    /// o1(t), o2(t): the node value at a node, linear between nodes (NaN where
    /// either neighbour is NaN), NaN outside the nodes. O(len) for sorted times.
    pub fn eval(&self, t: &[i64]) -> [Vec<f64>; 2] {
        let mut o1 = Vec::with_capacity(t.len());
        let mut o2 = Vec::with_capacity(t.len());
        let mut k = 0usize;
        for &x in t {
            let [a, b] = self.at(x, &mut k);
            o1.push(a);
            o2.push(b);
        }
        [o1, o2]
    }

    /// One value, with a forward-moving cursor `k` (any order is correct).
    #[inline]
    pub fn at(&self, x: i64, k: &mut usize) -> [f64; 2] {
        let ts = &self.t;
        let n = ts.len();
        if n == 0 || x < ts[0] || x > ts[n - 1] {
            return [f64::NAN; 2];
        }
        if *k >= n || ts[*k] > x {
            *k = ts.partition_point(|&v| v <= x) - 1;
        } else {
            while *k + 1 < n && ts[*k + 1] <= x {
                *k += 1;
            }
        }
        let i = *k;
        if ts[i] == x || i + 1 == n {
            return [self.o[0][i], self.o[1][i]];
        }
        let w = (x - ts[i]) as f64 / (ts[i + 1] - ts[i]) as f64;
        let lerp = |v: &[f64]| v[i] + w * (v[i + 1] - v[i]);
        [lerp(&self.o[0]), lerp(&self.o[1])]
    }

    /// The nodes in [a, b] (indices into `t` and `o`).
    pub fn range(&self, a: i64, b: i64) -> std::ops::Range<usize> {
        self.t.partition_point(|&x| x < a)..self.t.partition_point(|&x| x <= b)
    }
}

impl TempModel {
    /// The node times of o(t) (see the module documentation), sorted, unique.
    pub(crate) fn node_times(&self) -> Vec<i64> {
        let sm = &self.smoothed;
        let (Some(&first), Some(&last)) = (sm.t.first(), sm.t.last()) else {
            return Vec::new();
        };
        let gap = sm.max_gap_ns();
        let (lo, hi) = (first.saturating_sub(gap), last.saturating_add(gap));
        let mut v: Vec<i64> = Vec::with_capacity(sm.t.len() + sm.t.len() / 8 + 64);
        v.push(lo);
        v.push(hi);
        v.extend_from_slice(&sm.t);
        // Every knot of a temperature branch, where the linear T_S(t) crosses it.
        let mut knots: Vec<f64> = self
            .windows
            .iter()
            .flat_map(|w| {
                let e = w.e.iter().flatten().flat_map(|p| p.knots.iter());
                w.a.iter().flat_map(|p| p.knots.iter()).chain(e).copied()
            })
            .filter(|k| k.is_finite())
            .collect();
        knots.sort_by(f64::total_cmp);
        knots.dedup();
        for i in 1..sm.t.len() {
            let (t0, t1) = (sm.t[i - 1], sm.t[i]);
            if t1 - t0 > gap {
                // T_S is NaN inside a longer gap: the nodes just inside it are NaN.
                v.push(t0 + 1);
                v.push(t1 - 1);
                continue;
            }
            let (y0, y1) = (sm.t_s[i - 1], sm.t_s[i]);
            if !(y0.is_finite() && y1.is_finite()) || y0 == y1 {
                continue;
            }
            let (a, b) = (y0.min(y1), y0.max(y1));
            let j0 = knots.partition_point(|&k| k <= a);
            let j1 = knots.partition_point(|&k| k < b);
            for &k in &knots[j0..j1] {
                let f = (k - y0) / (y1 - y0);
                v.push(t0 + (f * (t1 - t0) as f64) as i64);
            }
        }
        let mut edge = |t: i64| {
            v.push(t.saturating_sub(1));
            v.push(t);
        };
        for j in &self.jumps {
            edge(j.t);
        }
        for s in &sm.stretches {
            edge(s.0);
            edge(s.1);
        }
        for s in &self.seams {
            v.push(s.t.saturating_sub(s.before_ns));
            v.push(s.t.saturating_add(s.after_ns));
        }
        v.extend(self.windows.iter().map(|w| w.t_centre));
        // Knots of the recovery (after each stretch end) and onset (after each
        // stretch start) terms.
        let mut rk: Vec<f64> = Vec::new();
        let mut sk: Vec<f64> = Vec::new();
        for w in &self.windows {
            rk.extend(w.r.iter().flatten().flat_map(|p| p.knots.iter().copied()));
            sk.extend(w.s.iter().flatten().flat_map(|p| p.knots.iter().copied()));
        }
        for k in [&mut rk, &mut sk] {
            k.sort_by(f64::total_cmp);
            k.dedup();
        }
        for s in &sm.stretches {
            v.extend(rk.iter().map(|&k| s.1.saturating_add((k * 1e9) as i64)));
            v.extend(sk.iter().map(|&k| s.0.saturating_add((k * 1e9) as i64)));
        }
        v.retain(|&t| t >= lo && t <= hi);
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The node table of this model (exact values at [`TempModel::node_times`]).
    pub(crate) fn build_grid(&self) -> NodeGrid {
        let t = self.node_times();
        let [o1, o2] = self.eval_exact(&t);
        NodeGrid { t, o: [o1, o2] }
    }
}
