//! The usable observations: each dynamic offset with its orbit, its interval, T_S at
//! its sub-points and, once τ is chosen, its interval means of the eclipse drive.

use super::fit::{Obs, NO_ECLIPSE, NSUB};
use super::response::{Drive, Lagged, MAX_TERMS};
use super::thermal::Smoothed;
use super::{sub_time, OffsetSample};
use crate::time::Tt2000;
use crate::types::Orbit;
use std::collections::HashMap;

/// The observations per axis, in time order.
pub(super) struct Observations {
    /// (t, orbit index, observation) per axis.
    pub(super) all: [Vec<(i64, usize, Obs)>; 2],
    /// The interval [a, b) of each, aligned with `all` (a = b = t: unknown).
    pub(super) spans: [Vec<(i64, i64)>; 2],
    /// Samples not used at all (bad, non-finite, σ ≤ 0, outside every orbit,
    /// holding a placed jump).
    pub(super) n_unusable: usize,
    /// Samples used on at least one axis.
    pub(super) usable: usize,
}

impl Observations {
    /// The usable observations of `samples`, each in its orbit (by number, else by
    /// time); a sample whose interval holds one of `placed_jumps` is left out.
    pub(super) fn of(
        samples: &[OffsetSample],
        orbits: &[Orbit],
        starts: &[i64],
        smoothed: &Smoothed,
        placed_jumps: &[i64],
    ) -> Observations {
        let index: HashMap<i64, usize> = orbits
            .iter()
            .enumerate()
            .map(|(i, o)| (o.number, i))
            .collect();
        let mut all: [Vec<(i64, usize, Obs)>; 2] = [Vec::new(), Vec::new()];
        let mut spans: [Vec<(i64, i64)>; 2] = [Vec::new(), Vec::new()];
        let mut n_unusable = 0;
        let mut usable = 0;
        for s in samples {
            let k = index.get(&s.orbit).copied().or_else(|| {
                let k = starts.partition_point(|&x| x <= s.t).checked_sub(1)?;
                (s.t < orbits[k].end_tt2000_ns).then_some(k)
            });
            let dtdt = if s.dtdt.is_finite() {
                s.dtdt
            } else {
                smoothed.dtdt_at(Tt2000(s.t))
            };
            let (a, b) = if s.t_end > s.t_start {
                (s.t_start, s.t_end)
            } else {
                (s.t, s.t)
            };
            let holds_placed = placed_jumps.iter().any(|&j| j > a && j < b);
            let (Some(k), true, true, true, false) = (
                k,
                s.good,
                s.temp.is_finite(),
                dtdt.is_finite(),
                holds_placed,
            ) else {
                n_unusable += 1;
                continue;
            };
            // T_S at the interval's sub-points as the model maps it (the interval mean
            // where housekeeping is missing).
            let nsub = if b > a { NSUB } else { 1 };
            let mut temps = [s.temp; NSUB];
            for (i, tt) in temps.iter_mut().enumerate().take(nsub) {
                let v = smoothed.temp_at(Tt2000(sub_time(a, b, s.t, i, nsub)));
                if v.is_finite() {
                    *tt = v;
                }
            }
            let mut any = false;
            for (axis, list) in all.iter_mut().enumerate() {
                let (y, sg) = (s.o[axis], s.sigma[axis]);
                if y.is_finite() && sg.is_finite() && sg > 0.0 {
                    let o = Obs {
                        temps,
                        nsub,
                        y,
                        w: 1.0 / (sg * sg),
                        piece: 0,
                        days: 0.0,
                        x: [0.0; MAX_TERMS],
                        s: 0.0,
                        bz: if s.bz.is_finite() { s.bz } else { 0.0 },
                        ecl: NO_ECLIPSE,
                    };
                    list.push((s.t, k, o));
                    spans[axis].push((a, b));
                    any = true;
                }
            }
            if any {
                usable += 1;
            } else {
                n_unusable += 1;
            }
        }
        for axis in 0..2 {
            let mut idx: Vec<usize> = (0..all[axis].len()).collect();
            idx.sort_by_key(|&i| all[axis][i].0);
            all[axis] = idx.iter().map(|&i| all[axis][i]).collect();
            spans[axis] = idx.iter().map(|&i| spans[axis][i]).collect();
        }
        Observations {
            all,
            spans,
            n_unusable,
            usable,
        }
    }

    /// Marks each observation with the thermal eclipse it follows: the last of the
    /// sorted `eclipse_starts` at or before its time. The previous one's drive has
    /// decayed by then (eclipses are an orbit apart, τ at most hours).
    pub(super) fn mark_eclipses(&mut self, eclipse_starts: &[i64]) {
        for list in &mut self.all {
            for o in list.iter_mut() {
                let k = eclipse_starts.partition_point(|&s| s <= o.0);
                o.2.ecl = k.checked_sub(1).map_or(NO_ECLIPSE, |k| k as u32);
            }
        }
    }

    /// The end of the last usable interval before `t` and the start of the first
    /// after it (on either axis): where the data cannot tell when a jump at `t`
    /// happened.
    pub(super) fn bracket(&self, t: i64) -> (i64, i64) {
        let (all, spans) = (&self.all, &self.spans);
        let (mut lo, mut hi) = (i64::MIN, i64::MAX);
        for a in 0..2 {
            let k = all[a].partition_point(|o| o.0 < t);
            if k > 0 {
                lo = lo.max(spans[a][k - 1].1);
            }
            if k < spans[a].len() {
                hi = hi.min(spans[a][k].0);
            }
        }
        (lo.min(t), hi.max(t))
    }
}

/// Fills each observation's interval means of the lagged drive and the shadow.
pub(super) fn fill_response(
    all: &mut [Vec<(i64, usize, Obs)>; 2],
    spans: &[Vec<(i64, i64)>; 2],
    drive: &Drive,
    lagged: [Option<&Lagged>; 2],
) {
    for (axis, list) in all.iter_mut().enumerate() {
        for (o, &(a, b)) in list.iter_mut().zip(&spans[axis]) {
            let (mut x, mut s) = ([0.0; MAX_TERMS], 0.0);
            if let Some(lg) = lagged[axis] {
                let n = o.2.nsub;
                for i in 0..n {
                    let t = sub_time(a, b, o.0, i, n);
                    let (xi, si) = drive.at(lg, t);
                    for p in 0..MAX_TERMS {
                        x[p] += xi[p] / n as f64;
                    }
                    s += si / n as f64;
                }
            }
            o.2.x = x;
            o.2.s = s;
        }
    }
}
