//! The spin-axis coupling: κ per window (per-orbit levels, the chosen τ), their
//! weighted mean per axis (κ is a constant of the sensor), then taken out of every
//! observation: the model describes O, not O + κ·B_z.

use super::cells::{fit_window, window_range, Prepared};
use super::state::FitState;

impl FitState<'_> {
    /// κ per axis and its σ, and the observations without κ·B_z.
    pub(super) fn take_out_coupling(&mut self) {
        if !self.with_coupling {
            return;
        }
        let (n, block, cfg) = (self.n, self.block, self.cfg);
        let prep = Prepared::new(self.orbits, &self.obs.all, self.inputs.placed_jumps);
        let mut acc = [(0.0, 0.0, 0usize); 2];
        for c in (0..n).step_by(cfg.block_stride.max(1)) {
            let (lo, hi) = window_range(n, c, block);
            let c0 = prep.first_cell[lo];
            let np = prep.first_cell[hi + 1] - c0;
            let Ok(f) = fit_window(&prep, lo, hi, &|q| q - c0, np, None, self.terms_k, cfg) else {
                continue;
            };
            for axis in 0..2 {
                if let Some((k, sg)) = f[axis].coupling {
                    if sg > 0.0 && sg.is_finite() {
                        let w = 1.0 / (sg * sg);
                        acc[axis].0 += w * k;
                        acc[axis].1 += w;
                        acc[axis].2 += 1;
                    }
                }
            }
        }
        for (axis, &(sw, w, m)) in acc.iter().enumerate() {
            if w > 0.0 {
                self.coupling[axis] = sw / w;
                // The windows overlap: about block_orbits/stride of them share data.
                let share = (block / cfg.block_stride.max(1)).max(1).min(m.max(1)) as f64;
                self.coupling_sigma[axis] = (share / w).sqrt();
            }
            for o in self.obs.all[axis].iter_mut() {
                o.2.y -= self.coupling[axis] * o.2.bz;
            }
        }
    }
}
