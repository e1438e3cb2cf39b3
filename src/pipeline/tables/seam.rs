//! How two neighbouring blocks meet (pinned, stepping or open), and one block's
//! compression with its edges.

use super::fit::BlockFit;
use super::header::FitEdges;
use super::BlockEdge;
use crate::pipeline::table_sigma;
use crate::pipeline::{Config, PipelineError};
use crate::table::compress::{self, Pin};
use crate::table::coverage::SampleRun;
use crate::table::{CalRow, CalTable};
use crate::tempmodel;
use crate::time::Tt2000;
use crate::types::FieldRange;

fn finite2(v: [f64; 2]) -> bool {
    v[0].is_finite() && v[1].is_finite()
}

/// How blocks `l` and `r` meet: pinned to the mean of both fits at the boundary,
/// unless a forced break falls there or the fits differ there by more than a pin can
/// reach from both (then the table steps there, as at a jump).
pub(crate) fn join(
    (l_end, l): (i64, &FitEdges),
    (r_start, r): (i64, &FitEdges),
    cc: &compress::CompressConfig,
) -> BlockEdge {
    if l_end != r_start {
        return BlockEdge::Open;
    }
    let (a, b) = (l.at_end, r.at_start);
    let seam_nt = (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
    if l.break_at[1] || r.break_at[0] {
        return BlockEdge::Step { seam_nt };
    }
    match (finite2(a), finite2(b)) {
        (true, true) if 0.5 * seam_nt <= cc.pin_reach() => BlockEdge::Pinned {
            o: [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])],
            seam_nt,
        },
        (true, true) => BlockEdge::Step { seam_nt },
        (true, false) => BlockEdge::Pinned { o: a, seam_nt },
        (false, true) => BlockEdge::Pinned { o: b, seam_nt },
        (false, false) => BlockEdge::Open,
    }
}

/// Figures of the part of an orbit inside one block.
pub(super) struct OrbitPart {
    pub(super) orbit: i64,
    /// [from, to): the orbit's part in the block.
    pub(super) from: i64,
    pub(super) to: i64,
    pub(super) rows: usize,
    pub(super) dev: f64,
    pub(super) samples: u64,
    pub(super) eclipse_samples: u64,
}

/// One compressed block.
pub(crate) struct BlockPart {
    pub(crate) rows: Vec<CalRow>,
    pub(crate) max_dev: f64,
    pub(super) orbit_acc: Vec<OrbitPart>,
}

/// Compresses one block on its points, with its edges: a pin at a joined edge, and
/// at a stepping one the block's own o(t) there (1 ns before a right edge, which is
/// then a break too), so the rows reach the boundary either way.
pub(crate) fn compress_block(
    f: &BlockFit,
    edges: [BlockEdge; 2],
    runs: &[SampleRun],
    prior: &CalTable,
    cfg: &Config,
    ctx: &dyn Fn() -> String,
) -> Result<BlockPart, PipelineError> {
    let (start, end) = (f.span.start, f.span.end);
    let cerr = |e| PipelineError::Compress {
        context: format!("{}, block from {}", ctx(), f.span.first_day),
        source: e,
    };
    let mut pins = Vec::new();
    let mut breaks = f.breaks.clone();
    // The samples: the block's points and, at a stepping edge, its own o(t) there;
    // checked besides: its own o(t) at each pin.
    let mut smp: Vec<(i64, [f64; 2])> = Vec::with_capacity(f.pt.len() + 2);
    let mut own_at_pins: Vec<(i64, [f64; 2])> = Vec::new();
    match edges[0] {
        BlockEdge::Pinned { o, .. } => {
            pins.push(Pin { t: start, o });
            own_at_pins.push((start, f.edges.at_start));
        }
        BlockEdge::Step { .. } if finite2(f.edges.at_start) => smp.push((start, f.edges.at_start)),
        _ => {}
    }
    smp.extend(
        f.pt.iter()
            .zip(&f.o[0])
            .zip(&f.o[1])
            .map(|((&t, &a), &b)| (t, [a, b])),
    );
    match edges[1] {
        BlockEdge::Pinned { o, .. } => {
            pins.push(Pin { t: end, o });
            own_at_pins.push((end, f.edges.at_end));
        }
        BlockEdge::Step { .. } => {
            breaks.push(end);
            if finite2(f.edges.before_end) {
                smp.push((end - 1, f.edges.before_end));
            }
        }
        BlockEdge::Open => {}
    }
    let unzip = |v: &[(i64, [f64; 2])]| -> (Vec<i64>, Vec<f64>, Vec<f64>) {
        (
            v.iter().map(|x| x.0).collect(),
            v.iter().map(|x| x.1[0]).collect(),
            v.iter().map(|x| x.1[1]).collect(),
        )
    };
    let (t, o1, o2) = unzip(&smp);
    let ms = table_sigma::ModelSigma {
        pt: &f.pt,
        sigma: [&f.sigma[0], &f.sigma[1]],
        spans: &f.sigma_spans,
        span: (f.span.start, f.span.end),
    };
    let sr = table_sigma::compress_with_sigma(&ms, &t, [&o1, &o2], &breaks, &pins, cfg).map_err(
        |e| match e {
            table_sigma::Fail::Compress(e) => cerr(e),
            table_sigma::Fail::Sigma(e) => {
                PipelineError::Plan(format!("{}, block from {}: {e}", ctx(), f.span.first_day))
            }
        },
    )?;
    let (mut knots, mut srows) = (sr.rows.knots.clone(), sr.rows.sigma.clone());
    let params = super::in_flight::InFlightRows {
        spans: &f.in_flight,
        prior,
        pt: &f.pt,
        temp: &f.temp,
        bperp: &f.bperp,
        cfg: &cfg.spincal,
    }
    .place(start, end, &mut knots, &mut srows);
    drop((t, o1, o2));
    smp.extend(own_at_pins);
    smp.sort_by_key(|x| x.0);
    let (ct, c1, c2) = unzip(&smp);
    // Every point within its own tolerance, and a pin's o(t) within the plain one.
    let tol: Vec<f64> = ct
        .iter()
        .map(|x| sr.tolerance_at(*x, cfg.compress.tolerance_nt))
        .collect();
    let excess = compress::max_excess(&knots, &ct, &c1, &c2, &tol);
    let max_dev = compress::max_deviation(&knots, &ct, &c1, &c2);
    if excess > 0.0 {
        return Err(cerr(compress::CompressError::Bound {
            dev: max_dev,
            tol: cfg.compress.tolerance_nt,
        }));
    }
    // Per orbit part: rows starting there, the deviation at its points (a pin at the
    // end counts in the part that reaches it), the eclipse-branch fraction of its
    // low-range samples (`TempModel::is_eclipse`: between half-light entry and exit
    // of a thermal eclipse).
    let orbit_acc = f
        .own_orbits
        .iter()
        .map(|o| {
            let (a, b) = (o.start_tt2000_ns.max(start), o.end_tt2000_ns.min(end));
            let i0 = ct.partition_point(|&x| x < a);
            let i1 = if b == end {
                ct.partition_point(|&x| x <= b)
            } else {
                ct.partition_point(|&x| x < b)
            };
            let dev = if i1 > i0 {
                compress::max_deviation(&knots, &ct[i0..i1], &c1[i0..i1], &c2[i0..i1])
            } else {
                0.0
            };
            let (mut ns, mut ne) = (0, 0);
            for r in runs.iter().filter(|r| r.last >= a && r.first < b) {
                ns += r.count_in(a, b);
                for e in f.eclipses.iter().filter(|e| e.thermal) {
                    let (e0, e1) = (e.shadow.half_light_entry(), e.shadow.half_light_exit());
                    ne += r.count_in(a.max(e0), b.min(e1));
                }
            }
            OrbitPart {
                orbit: o.number,
                from: a,
                to: b,
                rows: knots.iter().filter(|k| k.t >= a && k.t < b).count(),
                dev,
                samples: ns,
                eclipse_samples: ne,
            }
        })
        .collect();
    let rows = knots
        .iter()
        .zip(&srows)
        .zip(params)
        .map(|((k, &sg), mut p)| {
            p.o[0] = k.o[0];
            p.o[1] = k.o[1];
            // The spin-axis coupling the block's fit found, as a correction of dTheta.
            let dth = tempmodel::dtheta_correction_deg(f.coupling, [p.g[0], p.g[1]]);
            p.dtheta[0] += dth[0];
            p.dtheta[1] += dth[1];
            CalRow {
                valid_from: Tt2000(k.t),
                range: FieldRange::Low,
                params: p,
                sigma: Some(sg),
            }
        })
        .collect();
    Ok(BlockPart {
        rows,
        max_dev,
        orbit_acc,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::tables::blocks::{BlockSpan, BLOCK_EPOCH};
    use crate::table::compress::Knot;

    const S: i64 = 1_000_000_000;

    /// A block of one day from `start` whose fit is the line a + b·t (nT, t in h).
    fn block(start: i64, a: [f64; 2], b: f64) -> BlockFit {
        let end = start + 86_400 * S;
        let o = |t: i64| {
            let h = (t - start) as f64 / 3600e9;
            [a[0] + b * h, a[1] - b * h]
        };
        let pt: Vec<i64> = (0..96).map(|i| start + 60 * S + i * 900 * S).collect();
        BlockFit {
            span: BlockSpan {
                first_day: BLOCK_EPOCH,
                days: 1,
                start,
                end,
                sel: 0..0,
            },
            orbit_numbers: vec![],
            own_orbits: vec![],
            o: [
                pt.iter().map(|&t| o(t)[0]).collect(),
                pt.iter().map(|&t| o(t)[1]).collect(),
            ],
            sigma: [vec![0.005; pt.len()], vec![0.005; pt.len()]],
            pt,
            breaks: vec![],
            edges: FitEdges {
                break_at: [false, false],
                at_start: o(start),
                before_end: o(end - 1),
                at_end: o(end),
            },
            jumps: vec![],
            sigma_spans: vec![],
            eclipses: vec![],
            tau_s: [f64::NAN; 2],
            coupling: [0.0; 2],
            coupling_sigma: [0.0; 2],
            fit: None,
            in_flight: vec![],
            temp: vec![f64::NAN; 96],
            bperp: vec![],
        }
    }

    fn both(l: &BlockFit, r: &BlockFit, cfg: &Config) -> (BlockEdge, BlockPart, BlockPart) {
        let prior = CalTable {
            header: vec![],
            rows: vec![],
        };
        let e = join(
            (l.span.end, &l.edges),
            (r.span.start, &r.edges),
            &cfg.compress,
        );
        let ctx = || "test".to_string();
        let a = compress_block(l, [BlockEdge::Open, e], &[], &prior, cfg, &ctx).unwrap();
        let b = compress_block(r, [e, BlockEdge::Open], &[], &prior, cfg, &ctx).unwrap();
        (e, a, b)
    }

    fn knots(p: &BlockPart) -> Vec<Knot> {
        p.rows
            .iter()
            .map(|r| Knot {
                t: r.valid_from.0,
                o: [r.params.o[0], r.params.o[1]],
            })
            .collect()
    }

    /// Fits 6 pT apart at the boundary meet on their mean; 30 pT apart (or with a
    /// break there) the table steps, each side on its own fit.
    #[test]
    fn blocks_pin_or_step_at_their_edge() {
        let cfg = Config::default();
        let l = block(0, [1.0, -1.0], 0.01);
        let tb = l.span.end;
        let near = block(tb, [1.24 + 0.006, -1.24], -0.02);
        let (e, a, b) = both(&l, &near, &cfg);
        let BlockEdge::Pinned { o, seam_nt } = e else {
            panic!("{e:?}");
        };
        assert!((seam_nt - 0.006).abs() < 1e-9, "{seam_nt}");
        let (ka, kb) = (knots(&a), knots(&b));
        assert_eq!(*ka.last().unwrap(), Knot { t: tb, o });
        assert_eq!(ka.last(), kb.first());
        assert!(a.max_dev <= cfg.compress.tolerance_nt && b.max_dev <= cfg.compress.tolerance_nt);
        assert!(
            (a.max_dev - 0.003).abs() < 1e-6,
            "{}: the pin's half seam",
            a.max_dev
        );

        let far = block(tb, [1.24 + 0.03, -1.24], -0.02);
        let (e, a, b) = both(&l, &far, &cfg);
        assert!(matches!(e, BlockEdge::Step { seam_nt } if (seam_nt - 0.03).abs() < 1e-9));
        let (ka, kb) = (knots(&a), knots(&b));
        let (x, y) = (ka.last().unwrap(), kb[0]);
        assert_eq!((x.t, y.t), (tb - 1, tb));
        assert!((x.o[0] - l.edges.before_end[0]).abs() <= cfg.compress.tolerance_nt);
        assert!((y.o[0] - far.edges.at_start[0]).abs() <= cfg.compress.tolerance_nt);
        assert!(y.o[0] - x.o[0] > 0.01, "the step is kept");

        let mut jump = block(tb, [1.24 + 0.006, -1.24], -0.02);
        jump.edges.break_at[0] = true;
        let (e, a, b) = both(&l, &jump, &cfg);
        assert!(matches!(e, BlockEdge::Step { .. }));
        assert_eq!((knots(&a).last().unwrap().t, knots(&b)[0].t), (tb - 1, tb));

        // Days missing between two blocks: each ends at its own last point.
        let apart = block(tb + 86_400 * S, [1.0, -1.0], 0.0);
        let (e, a, _) = both(&l, &apart, &cfg);
        assert_eq!(e, BlockEdge::Open);
        assert_eq!(knots(&a).last().unwrap().t, *l.pt.last().unwrap());
    }
}
