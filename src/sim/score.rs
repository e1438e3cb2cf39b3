//! The accuracy figures of issue 18 against a simulated truth: the final table's
//! offset error at each low-range sample, binned by the truth's events: the sunlit
//! ROI, inside the eclipses, the 30 min after each exit and the 30 min around each
//! entry (docs/temperature-model.md §10). `tests/it/tempmodel/edges_hard.rs` and
//! `examples/accuracy_week.rs` score with this one definition.

use super::TruthEvents;

const MIN_NS: i64 = 60_000_000_000;
/// An edge's figure needs more error values than this (about 10 samples of both
/// axes), or it is left out.
const MIN_EDGE_VALUES: usize = 20;

/// Error values (nT, both spin-plane axes) gathered per class.
pub struct EdgeScore<'a> {
    ev: &'a TruthEvents,
    /// ROI outside the eclipses.
    pub sunlit: Vec<f64>,
    /// Inside the eclipses (first loss of light to full light).
    pub eclipse: Vec<f64>,
    exits: Vec<Vec<f64>>,
    entries: Vec<Vec<f64>>,
}

impl<'a> EdgeScore<'a> {
    pub fn new(ev: &'a TruthEvents) -> Self {
        EdgeScore {
            ev,
            sunlit: Vec::new(),
            eclipse: Vec::new(),
            exits: vec![Vec::new(); ev.eclipses.len()],
            entries: vec![Vec::new(); ev.eclipses.len()],
        }
    }

    /// The error `e` (table − truth, O1 and O2) at TT2000 time `x`.
    pub fn add(&mut self, x: i64, e: [f64; 2]) {
        let ev = self.ev;
        if ev
            .eclipses
            .iter()
            .any(|w| x >= w.start_tt2000 && x < w.end_tt2000)
        {
            self.eclipse.extend(e);
        } else if ev
            .roi
            .iter()
            .any(|r| x >= r.start_tt2000 && x < r.end_tt2000)
        {
            self.sunlit.extend(e);
        }
        for (j, w) in ev.eclipses.iter().enumerate() {
            if x >= w.end_tt2000 && x < w.end_tt2000 + 30 * MIN_NS {
                self.exits[j].extend(e);
            }
            if (x - w.start_tt2000).abs() < 15 * MIN_NS {
                self.entries[j].extend(e);
            }
        }
    }

    /// The worst rms of the 30 min after an exit, and how many exits were scored.
    pub fn worst_exit(&self) -> (usize, f64) {
        worst(&self.exits)
    }

    /// The worst rms of the 30 min around an entry, and how many entries were scored.
    pub fn worst_entry(&self) -> (usize, f64) {
        worst(&self.entries)
    }
}

fn worst(v: &[Vec<f64>]) -> (usize, f64) {
    let r: Vec<f64> = v
        .iter()
        .filter(|x| x.len() > MIN_EDGE_VALUES)
        .map(|x| rms(x))
        .collect();
    (r.len(), r.into_iter().fold(0.0, f64::max))
}

/// Root mean square (0 for no values).
pub fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|e| e * e).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// The classes of [`Coverage`], in its order.
pub const COVERAGE_CLASSES: [&str; 6] = ["all", "sunlit", "eclipse", "edge", "ends", "jumps"];

/// How well the final table's σ covers its error against the truth (issue 31):
/// per class, the fraction of low-range sample values (both axes) with
/// |table − truth| ≤ 2σ; and the worst 30 min, the largest mean |error|/σ over any
/// 30 min (in steps of 5 min). Classes: every sample; the sunlit ROI; the eclipses;
/// within 30 min of an eclipse edge (entry or exit, either side); the first and last
/// orbit of the run (before the first and after the last perigee); within 30 min of
/// a true jump.
pub struct Coverage<'a> {
    ev: &'a TruthEvents,
    /// Per class: (values, covered).
    pub counts: [(usize, usize); 6],
    /// (t, |e|/σ) of every value, in time order, for the worst 30 min.
    z: Vec<(i64, f64)>,
    /// Values without a finite σ (not counted).
    pub no_sigma: usize,
}

impl<'a> Coverage<'a> {
    pub fn new(ev: &'a TruthEvents) -> Self {
        Coverage {
            ev,
            counts: [(0, 0); 6],
            z: Vec::new(),
            no_sigma: 0,
        }
    }

    /// The classes a time belongs to ([`COVERAGE_CLASSES`] order).
    pub fn classes(&self, x: i64) -> [bool; 6] {
        let ev = self.ev;
        let inside = |s: i64, e: i64| x >= s && x < e;
        let ecl = ev
            .eclipses
            .iter()
            .any(|w| inside(w.start_tt2000, w.end_tt2000));
        let roi = ev.roi.iter().any(|r| inside(r.start_tt2000, r.end_tt2000));
        let m30 = 30 * MIN_NS;
        let edge = ev
            .eclipses
            .iter()
            .any(|w| (x - w.start_tt2000).abs() < m30 || (x - w.end_tt2000).abs() < m30);
        let first = ev.perigees.iter().map(|p| p.tt2000).min();
        let last = ev.perigees.iter().map(|p| p.tt2000).max();
        let ends = first.is_some_and(|f| x < f) || last.is_some_and(|l| x >= l);
        let jumps = ev.jumps.iter().any(|j| (x - j.tt2000).abs() < m30);
        [true, roi && !ecl, ecl, edge, ends, jumps]
    }

    /// The error `e` (table − truth) and the table's σ at time `x`, per axis.
    pub fn add(&mut self, x: i64, e: [f64; 2], sigma: [f64; 2]) {
        let cls = self.classes(x);
        for a in 0..2 {
            if !(sigma[a].is_finite() && sigma[a] > 0.0 && e[a].is_finite()) {
                self.no_sigma += 1;
                continue;
            }
            let z = e[a].abs() / sigma[a];
            let ok = usize::from(z <= 2.0);
            for (c, on) in cls.iter().enumerate() {
                if *on {
                    self.counts[c].0 += 1;
                    self.counts[c].1 += ok;
                }
            }
            self.z.push((x, z));
        }
    }

    /// The covered fraction of a class (NaN without values).
    pub fn fraction(&self, class: usize) -> f64 {
        let (n, k) = self.counts[class];
        if n == 0 {
            f64::NAN
        } else {
            k as f64 / n as f64
        }
    }

    /// The largest mean |e|/σ over any 30 min with at least 20 values, and where it
    /// starts.
    pub fn worst_30min(&self) -> (f64, i64) {
        let (w, step) = (30 * MIN_NS, 5 * MIN_NS);
        let z = &self.z;
        let (mut best, mut at) = (0.0, 0);
        let Some(&(t0, _)) = z.first() else {
            return (f64::NAN, 0);
        };
        let t1 = z.last().map_or(t0, |x| x.0);
        let (mut lo, mut hi, mut sum) = (0usize, 0usize, 0.0);
        let mut s = t0;
        while s <= t1 {
            while hi < z.len() && z[hi].0 < s + w {
                sum += z[hi].1;
                hi += 1;
            }
            while lo < hi && z[lo].0 < s {
                sum -= z[lo].1;
                lo += 1;
            }
            let n = hi - lo;
            if n >= 20 && sum / n as f64 > best {
                best = sum / n as f64;
                at = s;
            }
            s += step;
        }
        (best, at)
    }
}
