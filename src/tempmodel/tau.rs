//! The response's time constant τ per axis: the least truncated loss of
//! per-orbit-level window fits over a log grid, refined by golden section between
//! the best neighbours (or τ as a previous fit of the same data chose it).

use super::cells::{window_range, Prepared};
use super::fit::{fit_axis, Obs};
use super::observe::fill_response;
use super::state::FitState;

impl FitState<'_> {
    /// τ per axis and the observations' interval means of its lagged drive.
    pub(super) fn search_tau(&mut self) {
        if !self.with_response {
            return;
        }
        let given = self
            .inputs
            .tau_s
            .filter(|t| t.iter().all(|v| v.is_finite() && *v > 0.0));
        self.tau_s = match given {
            Some(t) => t,
            None => self.tau_by_loss(),
        };
        let drive = &self.drive;
        self.lagged = [
            Some(drive.lag(self.tau_s[0])),
            Some(drive.lag(self.tau_s[1])),
        ];
        let (l0, l1) = (self.lagged[0].as_ref(), self.lagged[1].as_ref());
        fill_response(&mut self.obs.all, &self.obs.spans, drive, [l0, l1]);
    }

    /// τ per axis of least loss (each trial fills the observations' drive anew).
    fn tau_by_loss(&mut self) -> [f64; 2] {
        let (n, block, cfg, orbits) = (self.n, self.block, self.cfg, self.orbits);
        let (drive, spans, terms_k) = (&self.drive, &self.obs.spans, self.terms_k);
        let all = &mut self.obs.all;
        let centres: Vec<usize> = (0..n).step_by(cfg.block_stride.max(1)).collect();
        let no_split: Vec<i64> = self.inputs.placed_jumps.to_vec();
        let mut loss_at = |tau: f64, axes: [bool; 2]| -> [f64; 2] {
            let lg = drive.lag(tau);
            fill_response(all, spans, drive, [Some(&lg), Some(&lg)]);
            let prep = Prepared::new(orbits, all, &no_split);
            let mut loss = [0.0; 2];
            for &c in &centres {
                let (lo, hi) = window_range(n, c, block);
                let c0 = prep.first_cell[lo];
                let np = prep.first_cell[hi + 1] - c0;
                for axis in (0..2).filter(|&a| axes[a]) {
                    let mut obs = Vec::new();
                    for cell in c0..prep.first_cell[hi + 1] {
                        obs.extend(prep.obs[axis][cell].iter().map(|(_, o)| Obs {
                            piece: cell - c0,
                            ..*o
                        }));
                    }
                    if let Ok(f) = fit_axis(&obs, np, false, terms_k[axis], cfg) {
                        loss[axis] += f.loss;
                    } else {
                        loss[axis] += 1e30;
                    }
                }
            }
            loss
        };
        let (a, b) = (cfg.response_tau_min_s.ln(), cfg.response_tau_max_s.ln());
        let m = cfg.response_tau_steps.max(1);
        let grid: Vec<f64> = (0..m)
            .map(|k| {
                if m == 1 {
                    a
                } else {
                    a + (b - a) * k as f64 / (m - 1) as f64
                }
            })
            .collect();
        let losses: Vec<[f64; 2]> = grid
            .iter()
            .map(|&g| loss_at(g.exp(), [true, true]))
            .collect();
        let mut tau_s = [f64::NAN; 2];
        for axis in 0..2 {
            let k = (0..m)
                .min_by(|&i, &j| losses[i][axis].total_cmp(&losses[j][axis]))
                .unwrap_or(0);
            let mut ax = [false; 2];
            ax[axis] = true;
            let (lo, hi) = (grid[k.saturating_sub(1)], grid[(k + 1).min(m - 1)]);
            let (best, f_best) = golden((lo, hi), |x| loss_at(x.exp(), ax)[axis]);
            let best = if losses[k][axis] < f_best {
                grid[k]
            } else {
                best
            };
            tau_s[axis] = best.exp();
        }
        tau_s
    }
}

/// Six golden-section steps of `f` in [lo, hi] (ln τ): the better of the last two
/// points and the smaller of their losses.
fn golden((mut lo, mut hi): (f64, f64), mut f: impl FnMut(f64) -> f64) -> (f64, f64) {
    let gr = 0.381_966_011_250_105;
    let mut x1 = lo + gr * (hi - lo);
    let mut x2 = hi - gr * (hi - lo);
    let mut f1 = f(x1);
    let mut f2 = f(x2);
    for _ in 0..6 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = lo + gr * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = hi - gr * (hi - lo);
            f2 = f(x2);
        }
    }
    (if f1 <= f2 { x1 } else { x2 }, f1.min(f2))
}
