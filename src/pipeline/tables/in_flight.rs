//! The in-flight parameters on a block's rows (docs/spin-harmonics.md §6): every row
//! holds G2/G1, the orthogonality and U3 of its orbit, at the sensor temperature
//! over the row. A row is added where the values move within a row by more than
//! its tolerance: the value's own σ, or more where the field is weak (a step in a
//! parameter leaves a field error of the step times the spin-plane field).

use crate::pipeline::spincal_orbit::OrbitSpan;
use crate::sensor::CalParams;
use crate::spincal::{Observed, SpinCalConfig};
use crate::table::compress::{self, Knot};
use crate::table::CalTable;
use crate::time::Tt2000;
use crate::types::FieldRange;

/// What the rows of one block take their parameters from.
pub(super) struct InFlightRows<'a> {
    pub(super) spans: &'a [OrbitSpan],
    pub(super) prior: &'a CalTable,
    /// The block's points and the smoothed T_S there (°C).
    pub(super) pt: &'a [i64],
    pub(super) temp: &'a [f64],
    /// (interval centre, RMS despun spin-plane field nT), sorted.
    pub(super) bperp: &'a [(i64, f64)],
    pub(super) cfg: &'a SpinCalConfig,
}

/// The prior's low-range parameters in force at `t`.
fn prior_at(prior: &CalTable, t: i64) -> CalParams {
    prior
        .row_at_or_first(FieldRange::Low, Tt2000(t))
        .map(|r| r.params)
        .unwrap_or(CalParams::IDENTITY)
}

/// Farthest an interval's field is taken from its centre, ns (an interval is
/// about 15 min; beyond this the tolerance is the value's σ alone).
const BPERP_REACH_NS: i64 = 3600 * 1_000_000_000;

impl InFlightRows<'_> {
    fn span_at(&self, t: i64) -> Option<&OrbitSpan> {
        self.spans.iter().find(|o| o.start <= t && t < o.end)
    }

    /// The values at point time `t` with T_S `temp`, where in-flight ones hold.
    fn values(&self, t: i64, temp: f64) -> Option<[f64; 4]> {
        self.span_at(t)?.values_at(temp)
    }

    fn bperp_at(&self, t: i64) -> f64 {
        let i = self.bperp.partition_point(|x| x.0 < t);
        [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|j| self.bperp.get(j))
            .filter(|x| (x.0 - t).abs() <= BPERP_REACH_NS)
            .min_by_key(|x| (x.0 - t).abs())
            .map_or(f64::NAN, |x| x.1)
    }

    /// Per value, how far a row's value may be from the model at `t`: the larger of
    /// the value's σ and the step that leaves `row_tolerance_nt` at the field there
    /// (|δs| = |δ(G2/G1)|/2 = |δ(orthogonality)|/2 in rad, |δez| = |δU3|).
    fn tolerance(&self, t: i64) -> [f64; 4] {
        let sigma = self.span_at(t).map_or([f64::NAN; 4], |o| o.sigma);
        let per = self.cfg.row_tolerance_nt / self.bperp_at(t);
        let field = [2.0 * per, 2.0 * per.to_degrees(), per, per];
        let mut tol = [0.0; 4];
        for k in 0..4 {
            let (a, b) = (sigma[k], field[k]);
            tol[k] = match (a.is_finite(), b.is_finite()) {
                (true, true) => a.max(b),
                (true, false) => a,
                (false, true) => b,
                (false, false) => f64::INFINITY,
            };
        }
        tol
    }

    /// The non-offset parameters of each of `knots` (sorted, inside [start, end]);
    /// knots are added, with the table's O1, O2 and σ there, where a row's values
    /// would otherwise move beyond their tolerance. Without in-flight values the
    /// prior's rows, bit for bit.
    pub(super) fn place(
        &self,
        start: i64,
        end: i64,
        knots: &mut Vec<Knot>,
        srows: &mut Vec<[f64; 2]>,
    ) -> Vec<CalParams> {
        if self.spans.iter().all(|o| o.low.is_none()) {
            return knots.iter().map(|k| prior_at(self.prior, k.t)).collect();
        }
        let (a, b) = (
            self.pt.partition_point(|&t| t < start),
            self.pt.partition_point(|&t| t < end),
        );
        let mut out = Vec::with_capacity(knots.len());
        let mut i = 0;
        while i < knots.len() {
            let t0 = knots[i].t;
            let t1 = knots.get(i + 1).map_or(end, |k| k.t);
            let (p0, p1) = (
                a + self.pt[a..b].partition_point(|&t| t < t0),
                a + self.pt[a..b].partition_point(|&t| t < t1),
            );
            let (run, split) = self.run(t0, p0..p1);
            out.push(run);
            if let Some(ts) = split {
                // The next pass starts at the new knot.
                insert_knot(knots, srows, ts);
            }
            i += 1;
        }
        out
    }

    /// The parameters of a row from `t0` over the points `pts`: the midrange of the
    /// values there, and the first point beyond the tolerance (where the next row
    /// starts) if any.
    fn run(&self, t0: i64, pts: std::ops::Range<usize>) -> (CalParams, Option<i64>) {
        let base = prior_at(self.prior, t0);
        let (mut lo, mut hi, mut tol) = (
            [f64::INFINITY; 4],
            [f64::NEG_INFINITY; 4],
            [f64::INFINITY; 4],
        );
        let (mut any, mut split) = (false, None);
        let first = self
            .values(t0, pts.clone().next().map_or(f64::NAN, |j| self.temp[j]))
            .or_else(|| self.span_at(t0).and_then(|o| o.values_at(f64::NAN)));
        let mut none = first.is_none();
        for j in pts {
            let (t, v) = (self.pt[j], self.values(self.pt[j], self.temp[j]));
            let v = match v {
                Some(v) => v,
                None => Observed::of(&prior_at(self.prior, t)).values(),
            };
            let tt = self.tolerance(t);
            let mut out = false;
            for k in 0..4 {
                let (l, h, m) = (lo[k].min(v[k]), hi[k].max(v[k]), tol[k].min(tt[k]));
                out |= h - l > 2.0 * m;
            }
            if out && any && t > t0 {
                split = Some(t);
                break;
            }
            for k in 0..4 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
                tol[k] = tol[k].min(tt[k]);
            }
            any = true;
            none &= self.span_at(t).and_then(|o| o.low).is_none();
        }
        if none {
            return (base, split);
        }
        let v = if any {
            [0, 1, 2, 3].map(|k| 0.5 * (lo[k] + hi[k]))
        } else {
            first.unwrap_or_else(|| Observed::of(&base).values())
        };
        let obs = Observed {
            gain_ratio: v[0],
            orthogonality_deg: v[1],
            u3: [v[2], v[3]],
        };
        (obs.apply(&base), split)
    }
}

/// A knot at `t` on the table's O1, O2 and σ there (the offsets do not move); false
/// where one is there already or `t` is outside the knots.
fn insert_knot(knots: &mut Vec<Knot>, srows: &mut Vec<[f64; 2]>, t: i64) -> bool {
    if knots.iter().any(|k| k.t == t) {
        return false;
    }
    let Some(o) = compress::table_at(knots, t) else {
        return false;
    };
    let i = knots.partition_point(|k| k.t < t);
    let sg = match (i.checked_sub(1), srows.get(i)) {
        (Some(j), Some(&sb)) => {
            let w = (t - knots[j].t) as f64 / (knots[i].t - knots[j].t) as f64;
            let sa = srows[j];
            [sa[0] + w * (sb[0] - sa[0]), sa[1] + w * (sb[1] - sa[1])]
        }
        (Some(j), None) => srows[j],
        _ => return false,
    };
    knots.insert(i, Knot { t, o });
    srows.insert(i, sg);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::CalRow;

    const S: i64 = 1_000_000_000;

    fn prior() -> CalTable {
        let p = CalParams {
            g: [1.01, 1.02, 0.99],
            dtheta: [0.1, -0.05],
            dphi: [0.02, -0.3],
            u3: [0.003, 0.007],
            o: [0.0; 3],
        };
        CalTable {
            header: vec![],
            rows: vec![CalRow {
                valid_from: Tt2000(0),
                range: FieldRange::Low,
                params: p,
                sigma: None,
            }],
        }
    }

    /// T_S falling 1 °C an hour over 10 h, U3a with a slope of 1e-5/°C against a
    /// σ of 1e-6 and 50 nT (0.5 pT: tolerance 1e-5): a row every 2 h (the step at most 1e-5
    /// from the model), the offsets on the table's line through the new rows.
    #[test]
    fn rows_follow_a_value_along_the_temperature() {
        let prior = prior();
        let base = Observed::of(&prior.rows[0].params);
        let end = 10 * 3600 * S;
        let span = OrbitSpan {
            start: 0,
            end,
            low: Some(base),
            sigma: [1e-6; 4],
            t_ref: 20.0,
            slope: [0.0, 0.0, 1e-5, 0.0],
            slope_sigma: [1e-7; 4],
            prior: base.values(),
        };
        let pt: Vec<i64> = (0..=600).map(|m| m * 60 * S).filter(|&t| t < end).collect();
        let temp: Vec<f64> = pt
            .iter()
            .map(|&t| 25.0 - t as f64 / (3600.0 * S as f64))
            .collect();
        let bperp: Vec<(i64, f64)> = (0..40).map(|k| (k * 900 * S, 50.0)).collect();
        // The table's line from (0, 1, 2) to (end − 1 s, 2, 1), σ 10 pT.
        let two_knots = || {
            (
                vec![
                    Knot {
                        t: 0,
                        o: [1.0, 2.0],
                    },
                    Knot {
                        t: end - S,
                        o: [2.0, 1.0],
                    },
                ],
                vec![[0.01; 2]; 2],
            )
        };
        let cfg = SpinCalConfig {
            row_tolerance_nt: 0.0005,
            ..SpinCalConfig::default()
        };
        let rows = InFlightRows {
            spans: &[span],
            prior: &prior,
            pt: &pt,
            temp: &temp,
            bperp: &bperp,
            cfg: &cfg,
        };
        let (mut knots, mut srows) = two_knots();
        let params = rows.place(0, end, &mut knots, &mut srows);
        assert_eq!(params.len(), knots.len());
        assert_eq!(knots.len(), srows.len());
        // 1e-5 per 2 h of tolerance 2·1e-5/2 → a new row each 2 h: 0, 2, 4, 6, 8 h
        // and the end knot.
        let hours: Vec<f64> = knots
            .iter()
            .map(|k| k.t as f64 / (3600.0 * S as f64))
            .collect();
        assert_eq!(knots.len(), 6, "{hours:?}");
        for (k, p) in knots.iter().zip(&params).take(5) {
            let h = k.t as f64 / (3600.0 * S as f64);
            // The row holds the midrange of its 2 h: T from 25 − h to 23 − h.
            let want = base.u3[0] + 1e-5 * (24.0 - h - 20.0);
            assert!((p.u3[0] - want).abs() < 1.1e-7, "{h}: {} {want}", p.u3[0]);
            let o = 1.0 + (k.t as f64) / ((end - S) as f64);
            assert!((k.o[0] - o).abs() < 1e-12);
            assert!((p.u3[1] - base.u3[1]).abs() < 1e-15);
        }
        // What the spin cannot see stays the prior's.
        let p0 = prior.rows[0].params;
        assert!((params[2].g[0] * params[2].g[1] - p0.g[0] * p0.g[1]).abs() < 1e-14);

        // Without in-flight values: the prior bit for bit, no row added.
        let none = OrbitSpan { low: None, ..span };
        let rows = InFlightRows {
            spans: &[none],
            ..rows
        };
        let (mut knots, mut srows) = two_knots();
        let params = rows.place(0, end, &mut knots, &mut srows);
        assert_eq!(knots.len(), 2);
        assert_eq!(params, vec![p0, p0]);
    }
}
