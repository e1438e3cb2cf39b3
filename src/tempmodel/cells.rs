//! The cells of the orbits (an orbit, or its pieces between the jump candidates
//! placed inside it), their observations, and a window of orbits fitted over them.

use super::fit::{fit_axis, AxisFit, FitFail, Obs, Terms};
use super::{TempModelConfig, DAY_NS};
use crate::types::Orbit;

/// A piece of an orbit: the whole orbit, or the part between candidate jump times
/// inside it.
#[derive(Clone, Copy, Debug)]
pub(super) struct Cell {
    pub(super) orbit: usize,
    /// End of the cell (exclusive), TT2000 ns.
    pub(super) t1: i64,
}

pub(super) struct Prepared {
    pub(super) cells: Vec<Cell>,
    /// First cell of every orbit (and one past the last at the end).
    pub(super) first_cell: Vec<usize>,
    /// Per axis, per cell: observations.
    pub(super) obs: [Vec<Vec<(i64, Obs)>>; 2],
}

impl Prepared {
    /// Buckets the per-orbit observations into cells split at `splits` (sorted).
    pub(super) fn new(orbits: &[Orbit], all: &[Vec<(i64, usize, Obs)>; 2], splits: &[i64]) -> Self {
        let mut cells = Vec::new();
        let mut first_cell = Vec::with_capacity(orbits.len() + 1);
        for (k, o) in orbits.iter().enumerate() {
            first_cell.push(cells.len());
            for &s in splits
                .iter()
                .filter(|&&s| s > o.start_tt2000_ns && s < o.end_tt2000_ns)
            {
                cells.push(Cell { orbit: k, t1: s });
            }
            cells.push(Cell {
                orbit: k,
                t1: o.end_tt2000_ns,
            });
        }
        first_cell.push(cells.len());
        let mut obs = [vec![Vec::new(); cells.len()], vec![Vec::new(); cells.len()]];
        for axis in 0..2 {
            for &(t, k, o) in &all[axis] {
                let c = (first_cell[k]..first_cell[k + 1])
                    .find(|&c| t < cells[c].t1)
                    .unwrap_or(first_cell[k + 1] - 1);
                obs[axis][c].push((t, o));
            }
        }
        Prepared {
            cells,
            first_cell,
            obs,
        }
    }
    pub(super) fn has_data(&self, c: usize) -> bool {
        !self.obs[0][c].is_empty() || !self.obs[1][c].is_empty()
    }
}

pub(super) fn window_range(n: usize, centre: usize, block: usize) -> (usize, usize) {
    if n <= block {
        return (0, n - 1);
    }
    let lo = centre.saturating_sub((block - 1) / 2).min(n - block);
    (lo, lo + block - 1)
}

/// Fits both axes over the cells of orbits lo..=hi with the given piece of every cell.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
pub(super) fn fit_window(
    prep: &Prepared,
    lo: usize,
    hi: usize,
    piece_of_cell: &dyn Fn(usize) -> usize,
    n_pieces: usize,
    drift: Option<i64>,
    terms: [Terms; 2],
    cfg: &TempModelConfig,
) -> Result<[AxisFit; 2], FitFail> {
    let mut out = Vec::with_capacity(2);
    for axis in 0..2 {
        let mut obs = Vec::new();
        for c in prep.first_cell[lo]..prep.first_cell[hi + 1] {
            let p = piece_of_cell(c);
            obs.extend(prep.obs[axis][c].iter().map(|(t, o)| Obs {
                piece: p,
                days: drift.map_or(0.0, |r| (t - r) as f64 / DAY_NS),
                ..*o
            }));
        }
        out.push(fit_axis(&obs, n_pieces, drift.is_some(), terms[axis], cfg)?);
    }
    let b = out.pop().unwrap();
    let a = out.pop().unwrap();
    Ok([a, b])
}
