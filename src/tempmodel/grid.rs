//! o(t) on its nodes: the model is evaluated exactly at every time where it can
//! change slope or step, and is linear in between (docs/temperature-model.md §5.1).
//!
//! The nodes are the housekeeping times (T_S is linear between them), the times
//! where the linear T_S(t) crosses a knot of o^A(T), the ends of the T_S coverage
//! and of its gaps, both sides of every jump and forced break, the eclipse kinks
//! (first loss of light, umbra entry and exit, full light), every node of the
//! eclipse drive (penumbra profile points, the dT_S/dt cut points, the sunlit
//! cooling spells) and the window centres (the blend weight). Between two nodes
//! every window's ambient o(t) is then linear in t, the blend of two windows (a
//! product of two linear functions) leaves |w′·Δo′|·h²/4 for a node spacing h,
//! about 1e-8 nT at h = 10 s, and the lag of the eclipse response (exponential
//! between nodes) leaves |H − c·u|·h²/(8τ²), kept small by nodes at most 10 s
//! apart from each eclipse's start to 12 τ after its end. The tables stage
//! compresses this function, so its L∞ bound at the nodes holds at every time between them (`pipeline::tables`).

use super::TempModel;

/// o1, o2 at the nodes of the model, sorted by time; NaN where T_S is not covered.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NodeGrid {
    pub t: Vec<i64>,
    pub o: [Vec<f64>; 2],
    /// σ of o1, o2 at the nodes ([`super::sigma`]); empty until computed.
    pub s: [Vec<f64>; 2],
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

    /// σ1(t), σ2(t), interpolated like o (NaN before σ is computed).
    pub fn eval_sigma(&self, t: &[i64]) -> [Vec<f64>; 2] {
        let mut s1 = Vec::with_capacity(t.len());
        let mut s2 = Vec::with_capacity(t.len());
        let mut k = 0usize;
        for &x in t {
            let [a, b] = self.interp(&self.s, x, &mut k);
            s1.push(a);
            s2.push(b);
        }
        [s1, s2]
    }

    /// One value, with a forward-moving cursor `k` (any order is correct).
    #[inline]
    pub fn at(&self, x: i64, k: &mut usize) -> [f64; 2] {
        self.interp(&self.o, x, k)
    }

    #[inline]
    fn interp(&self, v: &[Vec<f64>; 2], x: i64, k: &mut usize) -> [f64; 2] {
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
        if v[0].len() != n || v[1].len() != n {
            return [f64::NAN; 2];
        }
        if ts[i] == x || i + 1 == n {
            return [v[0][i], v[1][i]];
        }
        let w = (x - ts[i]) as f64 / (ts[i + 1] - ts[i]) as f64;
        let lerp = |v: &[f64]| v[i] + w * (v[i + 1] - v[i]);
        [lerp(&v[0]), lerp(&v[1])]
    }

    /// The nodes in [a, b] (indices into `t` and `o`).
    pub fn range(&self, a: i64, b: i64) -> std::ops::Range<usize> {
        self.t.partition_point(|&x| x < a)..self.t.partition_point(|&x| x <= b)
    }
}

/// Largest node spacing where the eclipse response's lag is curved, ns.
const CURVED_STEP_NS: i64 = 10_000_000_000;
/// How many τ after an eclipse its lag is kept curved on the dense nodes
/// (e^{−12} ≈ 6·10⁻⁶ of the exit value is left beyond).
const CURVED_TAUS: f64 = 12.0;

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
        // Every knot of o^A(T), where the linear T_S(t) crosses it.
        let mut knots: Vec<f64> = self
            .windows
            .iter()
            .flat_map(|w| w.a.iter().flat_map(|p| p.knots.iter()))
            .copied()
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
        // Both sides of every jump, of its time span (where σ steps) and of every
        // forced break, every kink of the eclipses.
        let spans = self
            .jumps
            .iter()
            .flat_map(|j| [j.t_lo, j.t_hi])
            .chain(self.unverified.iter().flat_map(|u| [u.0, u.1]));
        for t in self
            .jumps
            .iter()
            .map(|j| j.t)
            .chain(self.breaks())
            .chain(spans)
        {
            v.push(t.saturating_sub(1));
            v.push(t);
        }
        v.extend(self.kinks());
        // The nodes of the eclipse drive (inputs linear between them) ...
        v.extend(self.drive.node_times());
        v.extend(self.windows.iter().map(|w| w.t_centre));
        v.retain(|&t| t >= lo && t <= hi);
        v.sort_unstable();
        v.dedup();
        // ... and, where its lag is curved, no gap between nodes above CURVED_STEP_NS.
        let spans = self.curved_spans();
        let mut extra = Vec::new();
        for w in v.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b - a <= CURVED_STEP_NS {
                continue;
            }
            let k = spans.partition_point(|s| s.0 <= b);
            if !spans[..k].iter().any(|s| s.1 >= a) {
                continue;
            }
            let n = (b - a) / CURVED_STEP_NS;
            let h = (b - a) / (n + 1);
            extra.extend((1..=n).map(|i| a + i * h));
        }
        if !extra.is_empty() {
            v.extend(extra);
            v.sort_unstable();
            v.dedup();
        }
        v
    }

    /// Where the eclipse response's lag makes o(t) curved between nodes (from each
    /// eclipse's or cooling spell's start to 12 τ after its end), sorted by start.
    pub fn curved_spans(&self) -> Vec<(i64, i64)> {
        let tau = self
            .tau_s
            .iter()
            .copied()
            .filter(|t| t.is_finite())
            .fold(f64::NAN, f64::max);
        let mut spans = self.drive.curved_spans(tau, CURVED_TAUS);
        spans.sort_unstable();
        spans
    }

    /// The node table of this model (exact values at [`TempModel::node_times`]).
    pub(crate) fn build_grid(&self) -> NodeGrid {
        let t = self.node_times();
        let [o1, o2] = self.eval_exact(&t);
        NodeGrid {
            t,
            o: [o1, o2],
            s: [Vec::new(), Vec::new()],
        }
    }
}
