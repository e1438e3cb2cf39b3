//! The jumps: candidate times inside orbits moved to their best-fitting boundary,
//! the level test at each boundary between cells with data, the segments between
//! the jumps found, and each jump's size and span.

use super::cells::{fit_window, window_range, Prepared};
use super::state::FitState;
use super::{BoundaryTest, Jump, TempModelConfig};

/// The cells cut into segments at the jumps found.
pub(super) struct Segments {
    pub(super) prep: Prepared,
    /// The cells with data, in order.
    has_data: Vec<usize>,
    /// The cells p with a jump between p and the next cell with data.
    jump_after: Vec<usize>,
    /// Cell k is in segment (number of jumps after cells < k).
    pub(super) seg_of_cell: Vec<usize>,
    pub(super) n_seg: usize,
}

impl Segments {
    pub(super) fn new(prep: Prepared, jump_after: Vec<usize>) -> Segments {
        let nc = prep.cells.len();
        let has_data: Vec<usize> = (0..nc).filter(|&c| prep.has_data(c)).collect();
        let seg_of_cell: Vec<usize> = (0..nc)
            .map(|k| jump_after.iter().filter(|&&p| p < k).count())
            .collect();
        let n_seg = jump_after.len() + 1;
        Segments {
            prep,
            has_data,
            jump_after,
            seg_of_cell,
            n_seg,
        }
    }
}

impl FitState<'_> {
    /// The orbits' split times: the placed jumps, and each candidate jump time inside
    /// an orbit moved to the boundary between consecutive samples near it that fits
    /// best (least χ² with a free level on each side).
    pub(super) fn place_candidates(&self) -> Vec<i64> {
        let (inputs, cfg, orbits, all) = (self.inputs, self.cfg, self.orbits, &self.obs.all);
        let (n, block) = (self.n, self.block);
        let mut splits: Vec<i64> = inputs.placed_jumps.to_vec();
        splits.sort_unstable();
        splits.dedup();
        // Trial fits without clipping, so that their χ² are comparable (a misplaced step
        // would otherwise be clipped away).
        let trial_cfg = TempModelConfig {
            clip_iterations: 0,
            ..cfg.clone()
        };
        let mut cands: Vec<i64> = inputs.candidates.to_vec();
        cands.sort_unstable();
        let (before_ns, after_ns) = (
            (cfg.candidate_before_s * 1e9) as i64,
            (cfg.candidate_after_s * 1e9) as i64,
        );
        cands.retain(|&c| {
            !inputs
                .placed_jumps
                .iter()
                .any(|&p| p >= c - before_ns && p <= c + after_ns)
        });
        for &c in &cands {
            let Some(k) = self.starts.partition_point(|&x| x <= c).checked_sub(1) else {
                continue;
            };
            if c >= orbits[k].end_tt2000_ns {
                continue;
            }
            let (a, b) = (c - before_ns, c + after_ns);
            let ts: Vec<i64> = all[0].iter().filter(|x| x.1 == k).map(|x| x.0).collect();
            let mut best: Option<(f64, i64)> = None;
            for w in ts.windows(2) {
                let tb = w[0] / 2 + w[1] / 2;
                if tb < a || tb > b {
                    continue;
                }
                let mut sp = splits.clone();
                sp.push(tb);
                sp.sort_unstable();
                let prep = Prepared::new(orbits, all, &sp);
                let (lo, hi) = window_range(n, k, block.max(2));
                let c0 = prep.first_cell[lo];
                let np = prep.first_cell[hi + 1] - c0;
                let Ok(f) = fit_window(
                    &prep,
                    lo,
                    hi,
                    &|q| q - c0,
                    np,
                    None,
                    self.terms0,
                    &trial_cfg,
                ) else {
                    continue;
                };
                let chi2 = f[0].chi2 + f[1].chi2;
                if best.is_none_or(|(x, _)| chi2 < x) {
                    best = Some((chi2, tb));
                }
            }
            if let Some((_, tb)) = best {
                splits.push(tb);
                splits.sort_unstable();
            }
        }
        splits
    }

    /// Per-cell levels; the test of each boundary between consecutive cells with
    /// data, and the cells after which a jump falls.
    pub(super) fn test_boundaries(&self, prep: &Prepared) -> (Vec<BoundaryTest>, Vec<usize>) {
        let (cfg, orbits, n, block) = (self.cfg, self.orbits, self.n, self.block);
        let cells = &prep.cells;
        let has_data: Vec<usize> = (0..cells.len()).filter(|&c| prep.has_data(c)).collect();
        let mut boundary_tests = Vec::new();
        let mut jump_after: Vec<usize> = Vec::new();
        for w in has_data.windows(2) {
            let (p, q) = (w[0], w[1]);
            let (lo, hi) = window_range(n, cells[p].orbit, block.max(2));
            let (lo, hi) = (lo.min(cells[p].orbit), hi.max(cells[q].orbit));
            let c0 = prep.first_cell[lo];
            let np = prep.first_cell[hi + 1] - c0;
            let Ok(f) = fit_window(prep, lo, hi, &|k| k - c0, np, None, self.terms0, cfg) else {
                continue;
            };
            let (Some(d0), Some(d1)) = (
                f[0].level_diff(p - c0, q - c0),
                f[1].level_diff(p - c0, q - c0),
            ) else {
                continue;
            };
            let d = [d0.0, d1.0];
            let sigma = [d0.1, d1.1];
            let jump = (0..2)
                .any(|a| d[a].abs() >= cfg.jump_min_nt && d[a].abs() > cfg.jump_nsigma * sigma[a]);
            if jump {
                jump_after.push(p);
            }
            boundary_tests.push(BoundaryTest {
                t: cells[p].t1,
                orbit_before: orbits[cells[p].orbit].number,
                orbit_after: orbits[cells[q].orbit].number,
                d,
                sigma,
                jump,
            });
        }
        (boundary_tests, jump_after)
    }

    /// Each jump's size from a segment-level fit around it, and the span it may lie
    /// in (a placed jump's own; else between the usable intervals around it, and
    /// within the perigee window at an orbit boundary).
    pub(super) fn jump_sizes(&self, seg: &Segments) -> Vec<Jump> {
        let (cfg, orbits, n, block) = (self.cfg, self.orbits, self.n, self.block);
        let (prep, seg_of_cell) = (&seg.prep, &seg.seg_of_cell);
        let cells = &prep.cells;
        let mut jumps = Vec::new();
        for &p in &seg.jump_after {
            let q = *seg.has_data.iter().find(|&&k| k > p).unwrap_or(&p);
            let (lo, hi) = window_range(n, cells[p].orbit, block.max(2));
            let (lo, hi) = (lo.min(cells[p].orbit), hi.max(cells[q].orbit));
            let s0 = seg_of_cell[prep.first_cell[lo]];
            let np = seg_of_cell[prep.first_cell[hi + 1] - 1] - s0 + 1;
            let drift = cfg.fit_drift.then_some(cells[p].t1);
            let piece = |k: usize| seg_of_cell[k] - s0;
            let Ok(f) = fit_window(prep, lo, hi, &piece, np, drift, self.terms0, cfg) else {
                continue;
            };
            let (sp, sq) = (seg_of_cell[p] - s0, seg_of_cell[q] - s0);
            let mut d = [f64::NAN; 2];
            let mut sigma = [f64::NAN; 2];
            for a in 0..2 {
                if let Some((v, s)) = f[a].level_diff(sp, sq) {
                    d[a] = v;
                    sigma[a] = s;
                }
            }
            let tb = cells[p].t1;
            let (t_lo, t_hi) = self
                .inputs
                .placed_jumps
                .iter()
                .position(|&x| x == tb)
                .and_then(|k| self.inputs.placed_spans.get(k).copied())
                .unwrap_or_else(|| {
                    let (lo, hi) = self.obs.bracket(tb);
                    // A jump at an orbit boundary is a perigee's (the plan's orbits run
                    // from perigee to perigee): within the window around it.
                    if tb == orbits[cells[p].orbit].end_tt2000_ns {
                        let w = (cfg.sigma.perigee_jump_s * 1e9) as i64;
                        (lo.max(tb - w), hi.min(tb + w))
                    } else {
                        (lo, hi)
                    }
                });
            jumps.push(Jump {
                t: tb,
                orbit_before: orbits[cells[p].orbit].number,
                orbit_after: orbits[cells[q].orbit].number,
                d,
                sigma,
                t_lo: t_lo.min(tb),
                t_hi: t_hi.max(tb),
            });
        }
        jumps
    }
}
