//! The final windows, centred every `block_stride` orbits, with segment levels and a
//! step term kept on an axis only where the data ask for it.

use super::cells::{fit_window, window_range};
use super::fit::{AxisFit, Terms};
use super::jumps::Segments;
use super::state::FitState;
use super::{sigma, EclipseEffect, WindowFit};

impl FitState<'_> {
    /// The windows fitted, and the centre orbits of those that could not be.
    pub(super) fn final_windows(&self, seg: &Segments) -> (Vec<WindowFit>, Vec<i64>) {
        let n = self.n;
        let mut centres: Vec<usize> = (0..n).step_by(self.cfg.block_stride).collect();
        if *centres.last().unwrap() != n - 1 {
            centres.push(n - 1);
        }
        let mut windows = Vec::new();
        let mut skipped_windows = Vec::new();
        for &c in &centres {
            match self.window(seg, c) {
                Some(w) => windows.push(w),
                None => skipped_windows.push(self.orbits[c].number),
            }
        }
        (windows, skipped_windows)
    }

    /// The window centred on orbit `c` (None: too few points or singular).
    fn window(&self, seg: &Segments, c: usize) -> Option<WindowFit> {
        let (cfg, orbits) = (self.cfg, self.orbits);
        let (prep, seg_of_cell, n_seg) = (&seg.prep, &seg.seg_of_cell, seg.n_seg);
        let (lo, hi) = window_range(self.n, c, self.block);
        let s0 = seg_of_cell[prep.first_cell[lo]];
        let np = seg_of_cell[prep.first_cell[hi + 1] - 1] - s0 + 1;
        let t_centre =
            orbits[c].start_tt2000_ns + (orbits[c].end_tt2000_ns - orbits[c].start_tt2000_ns) / 2;
        let drift = cfg.fit_drift.then_some(t_centre);
        let piece = |k: usize| seg_of_cell[k] - s0;
        let with_step = [Terms {
            step: cfg.edge_step && self.with_response,
            cov: true,
            eclipse_prior_nt: cfg.eclipse_spread_nt,
            ..self.terms0[0]
        }; 2];
        let f = fit_window(prep, lo, hi, &piece, np, drift, with_step, cfg).ok()?;
        // Keep the step term on an axis only where the data ask for it.
        let keep = |a: &AxisFit| {
            a.step.is_some_and(|(v, sg)| {
                v.abs() >= cfg.edge_step_min_nt && v.abs() > cfg.edge_step_nsigma * sg
            })
        };
        let ask = [keep(&f[0]), keep(&f[1])];
        let f = if ask == [true, true] || f.iter().all(|a| a.step.is_none()) {
            f
        } else {
            let t2 = [
                Terms {
                    step: ask[0],
                    ..with_step[0]
                },
                Terms {
                    step: ask[1],
                    ..with_step[1]
                },
            ];
            fit_window(prep, lo, hi, &piece, np, drift, t2, cfg).ok()?
        };
        // Level of every global segment: its own, or the nearest fitted one's.
        let levels = (0..n_seg)
            .map(|s| {
                let mut out = [0.0; 2];
                for a in 0..2 {
                    let lv = &f[a].levels;
                    let local = s.saturating_sub(s0).min(np - 1);
                    let best = (0..np)
                        .filter(|&p| lv[p].is_some())
                        .min_by_key(|&p| p.abs_diff(local))
                        .and_then(|p| lv[p]);
                    out[a] = best.unwrap_or(0.0);
                }
                out
            })
            .collect();
        let cov = [0, 1].map(|a| {
            f[a].cov.clone().map(|p| {
                let seg_col = (0..n_seg)
                    .map(|sg| {
                        let local = sg.saturating_sub(s0).min(np - 1);
                        (0..np)
                            .filter(|&q| f[a].levels[q].is_some())
                            .min_by_key(|&q| q.abs_diff(local))
                            .and_then(|q| p.level[q])
                    })
                    .collect();
                sigma::WindowCov { p, seg_col }
            })
        });
        let eclipse_u = [0, 1].map(|a| self.eclipse_effects(&f[a]));
        let [f0, f1] = f;
        Some(WindowFit {
            first_orbit: orbits[lo].number,
            last_orbit: orbits[hi].number,
            t_centre,
            drift: [f0.drift, f1.drift],
            n_used: [f0.n_used, f1.n_used],
            n_clipped: [f0.n_clipped, f1.n_clipped],
            chi_red: [f0.chi_red, f1.chi_red],
            a: [f0.a, f1.a],
            c: [f0.c, f1.c],
            step: [f0.step.map(|x| x.0), f1.step.map(|x| x.0)],
            eclipse_u,
            levels,
            cov,
        })
    }

    /// Every thermal eclipse's own amplitude in a window's fit (0 and no column
    /// where the window had no data of it: the prior alone), when the fit has them.
    fn eclipse_effects(&self, f: &AxisFit) -> Vec<EclipseEffect> {
        let prior = f.cov.as_ref().map_or(0.0, |p| p.eclipse_prior_nt);
        if prior <= 0.0 || f.c.is_empty() {
            return Vec::new();
        }
        let st = &self.eclipse_starts;
        let cols = f.cov.as_ref().map(|p| p.eclipse.as_slice()).unwrap_or(&[]);
        (0..st.len())
            .map(|k| {
                let e = k as u32;
                EclipseEffect {
                    from: st[k],
                    to: st.get(k + 1).copied().unwrap_or(i64::MAX),
                    u: f.eclipse_u.iter().find(|x| x.0 == e).map_or(0.0, |x| x.1),
                    col: cols.iter().find(|x| x.0 == e).map(|x| x.1),
                }
            })
            .collect()
    }
}
