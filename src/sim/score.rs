//! The accuracy figures of issue 18 against a simulated truth: the final table's
//! offset error at each low-range sample, binned by the truth's events: the sunlit
//! ROI, inside the eclipses, the 30 min after each exit and the 30 min around each
//! entry (docs/temperature-model.md §10). `tests/edges_hard.rs` and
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
