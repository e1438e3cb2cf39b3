//! Figure `edges`: the eclipse edges from the ephemeris beside those of the dT_S/dt
//! criterion. Two panels, eclipse entries and exits: the smoothed dT_S/dt of every
//! thermal eclipse against the time from its geometric half-light edge, the penumbra
//! shaded, the −0.0005 °C/s threshold, and a dot where each curve's dT_S/dt stretch
//! starts or ends.

use super::data::InstData;
use super::draw::*;
use super::{Figure, Kind, PlotError, PlotRequest};
use plotters::prelude::Color;

const MIN_NS: f64 = 60e9;
/// Minutes shown on each side of an edge.
const SPAN_MIN: f64 = 60.0;

pub fn edges(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Edges;
    let (models, notes) = d.models_with_notes(req)?;
    let th = d.cfg.tempmodel.thermal.dtdt_threshold;
    // Each thermal eclipse from the block whose days hold it, with that block's T_S.
    let ecl: Vec<_> = models
        .in_force()
        .into_iter()
        .flat_map(|(lo, hi, m)| {
            m.eclipses
                .iter()
                .filter(move |e| e.thermal && e.shadow.start >= lo && e.shadow.start < hi)
                .map(move |e| (e, &m.smoothed))
        })
        .collect();
    if ecl.is_empty() {
        return Err(PlotError::NoData(format!(
            "{} {}: no eclipse drives the model",
            d.sc, d.inst
        )));
    }
    // Per side: curves (minutes from the edge, dT/dt in 1e-4 °C/s), the stretch edge,
    // the penumbra span.
    type Side = (Vec<(f64, f64)>, Option<f64>, (f64, f64));
    let mut sides: [Vec<Side>; 2] = [vec![], vec![]];
    let mut lags: [Vec<f64>; 2] = [vec![], vec![]];
    for &(e, sm) in &ecl {
        let s = &e.shadow;
        let (u0, u1) = s
            .umbra
            .unwrap_or((s.half_light_entry(), s.half_light_exit()));
        let edges = [
            (s.half_light_entry(), (s.start, u0)),
            (s.half_light_exit(), (u1, s.end)),
        ];
        for (side, (tb, pen)) in edges.into_iter().enumerate() {
            let a =
                sm.t.partition_point(|&x| (x as f64) < tb as f64 - SPAN_MIN * MIN_NS);
            let b =
                sm.t.partition_point(|&x| (x as f64) < tb as f64 + SPAN_MIN * MIN_NS);
            let pts: Vec<(f64, f64)> = (a..b)
                .map(|k| ((sm.t[k] - tb) as f64 / MIN_NS, sm.dtdt[k] * 1e4))
                .collect();
            let st = e
                .stretch
                .map(|st| (if side == 0 { st.0 } else { st.1 } - tb) as f64 / MIN_NS);
            if let Some(x) = st {
                lags[side].push(x * 60.0);
            }
            let pen = ((pen.0 - tb) as f64 / MIN_NS, (pen.1 - tb) as f64 / MIN_NS);
            sides[side].push((pts, st, pen));
        }
    }
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let path = req
        .out_dir
        .join(format!("{}_{}_{}.png", d.sc, d.inst, kind.as_str()));
    let line1 = format!(
        "{} {} — eclipse edges from the ephemeris (0, penumbra shaded) and from dT_S/dt (dots), {} eclipses",
        d.sc,
        d.inst,
        ecl.len()
    );
    let (le, lx) = (range(&lags[0]), range(&lags[1]));
    let line2 = format!(
        "dT_S/dt stretch edge − half-light edge: entry {:+.0}…{:+.0} s, exit {:+.0}…{:+.0} s; threshold {:.4} °C/s",
        le.0, le.1, lx.0, lx.1, th
    );
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let areas = body.split_evenly((1, 2));
        let mut panels = Vec::new();
        for (side, area) in areas.iter().enumerate() {
            let cap = if side == 0 { "entries" } else { "exits" };
            let ys: Vec<f64> = sides[side]
                .iter()
                .flat_map(|c| c.0.iter().map(|p| p.1))
                .chain([th * 1e4])
                .collect();
            let (lo, hi) = robust_range(ys.into_iter(), 0.0, 0.08, 1.0);
            let mut c = chart(area, cap, -SPAN_MIN..SPAN_MIN, lo..hi)?;
            let pens: Vec<(f64, f64)> = sides[side].iter().map(|c| c.2).collect();
            shade(&mut c, &pens, ECL_SHADE)?;
            mesh(
                &mut c,
                "minutes from the half-light edge",
                "dT_S/dt (1e-4 °C/s)",
                &num(0),
                &num(0),
            )?;
            line(
                &mut c,
                &[(-SPAN_MIN, th * 1e4), (SPAN_MIN, th * 1e4)],
                f64::INFINITY,
                GREY.stroke_width(2),
            )?;
            for (k, (pts, st, _)) in sides[side].iter().enumerate() {
                let col = PALETTE[k % PALETTE.len()];
                line(&mut c, pts, 1.0, col.stroke_width(2))?;
                if let Some(x) = st {
                    dots(&mut c, &[(*x, th * 1e4)], 5, col.filled())?;
                }
            }
            panels.push(panel(&c, cap, false));
        }
        Ok(panels)
    })?;
    Ok(Figure {
        kind: kind.as_str().into(),
        path,
        width: kind.size().0,
        height: kind.size().1,
        panels,
        notes,
    })
}
