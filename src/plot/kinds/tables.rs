//! Fig 8: the orbit-constant against the final table, before and after.

use super::{figure, orbit_text, out_path, second_line, xspans};
use crate::plot::data::{self, InstData};
use crate::plot::draw::*;
use crate::plot::{Figure, Kind, PlotError, PlotRequest};
use crate::products::dynoff::IntervalRow;
use crate::table::TableEval;
use crate::time::Tt2000;
use crate::types::FieldRange;
use plotters::prelude::{Color, PathElement, BLACK};

pub fn tables(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Tables;
    let orbits = d.orbit_numbers(req.orbits.as_deref())?;
    let (t0, t1) = d.span_of(&orbits);
    let ax = TimeAxis::starting(t0, t1);
    let (x0, x1) = (ax.x(t0), ax.x(t1));
    let (Some(pre), Some(fin)) = (&d.prelim, &d.final_table) else {
        return Err(PlotError::NoData(format!(
            "{} {}: needs both a preliminary and a final table",
            d.sc, d.inst
        )));
    };
    let (Ok(pe), Ok(fe)) = (TableEval::new(&pre.table), TableEval::new(&fin.table)) else {
        return Err(PlotError::NoData("a table cannot be evaluated".into()));
    };
    let truth = req
        .truth
        .map(|r| data::truth_offsets(r, d.sc, d.inst, t0, t1))
        .unwrap_or_default();
    // Evaluation times: the truth's hk times, else every 5 min.
    let times: Vec<i64> = if truth.is_empty() {
        (t0..t1).step_by(300_000_000_000).collect()
    } else {
        truth.iter().map(|x| x.0).collect()
    };
    let at = |e: &TableEval, t: i64| e.at(FieldRange::Low, Tt2000(t)).map(|c| [c.o[0], c.o[1]]);
    let rows: Vec<&IntervalRow> = d.rows(&orbits).filter(|r| r.good).collect();
    let fin_rows: Vec<(i64, f64, f64)> = data::low_rows(fin)
        .into_iter()
        .filter(|r| r.0 >= t0 && r.0 < t1)
        .collect();
    let roi_mask = |t: i64| d.roi.iter().any(|s| t >= s.0 && t < s.1);
    let path = out_path(req, d, kind, &orbits);
    let notes = d.notes.clone();
    let line1 = format!(
        "{} {} — orbit-constant table v{} (before) against the final table v{} (after), {}",
        d.sc,
        d.inst,
        pre.version,
        fin.version,
        orbit_text(&orbits)
    );
    let line2 = format!(
        "{}; final table: {} low-range rows in the span",
        second_line(d, &notes),
        fin_rows.len()
    );
    let max_dx = ax.dx(1200e9);
    let roi = xspans(&ax, &d.roi);
    let ecl = xspans(&ax, &d.smoothed.stretches);
    let umbra = xspans(
        &ax,
        &req.truth
            .map(|r| data::truth_eclipses(r, d.sc, d.inst))
            .unwrap_or_default(),
    );
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let areas = body.split_evenly((2, 2));
        let frame = TimePanels {
            ax: &ax,
            x: x0..x1,
            roi: &roi,
            ecl: &ecl,
        };
        let mut panels = Vec::new();
        for axis in 0..2 {
            let (ca, la) = split_legend(&areas[axis], LEGEND_W);
            let pv: Vec<(f64, f64)> = times
                .iter()
                .filter_map(|&t| at(&pe, t).map(|o| (ax.x(t), o[axis])))
                .collect();
            let mut fv: Vec<(i64, f64)> = times
                .iter()
                .chain(fin_rows.iter().map(|r| &r.0))
                .filter_map(|&t| at(&fe, t).map(|o| (t, o[axis])))
                .collect();
            fv.sort_by_key(|x| x.0);
            let fv: Vec<(f64, f64)> = fv.iter().map(|&(t, v)| (ax.x(t), v)).collect();
            let dyn_pts: Vec<(f64, f64)> =
                rows.iter().map(|r| (ax.x(r.t_center), r.o[axis])).collect();
            let tv: Vec<(f64, f64)> = truth.iter().map(|x| (ax.x(x.0), x.1[axis])).collect();
            let (lo, hi) = robust_range(
                pv.iter().chain(&fv).chain(&dyn_pts).map(|p| p.1),
                0.002,
                0.1,
                0.05,
            );
            let cap = format!("O{}: the two tables", axis + 1);
            let mut c = frame.panel(&ca, &cap, lo..hi, &format!("O{} (nT)", axis + 1), &num(3))?;
            dots(&mut c, &dyn_pts, 2, GREY.filled())?;
            if !tv.is_empty() {
                line(&mut c, &tv, max_dx, BLACK.stroke_width(1))?;
            }
            line(&mut c, &pv, max_dx, BLUE.stroke_width(2))?;
            line(&mut c, &fv, f64::INFINITY, RED.stroke_width(2))?;
            let rp: Vec<(f64, f64)> = fin_rows
                .iter()
                .map(|r| (ax.x(r.0), [r.1, r.2][axis]))
                .collect();
            dots(&mut c, &rp, 3, RED.stroke_width(1))?;
            top_bars(&mut c, &umbra)?;
            panels.push(panel(&c, &cap, false));
            let mut lg = vec![
                (
                    Swatch::Line(BLUE),
                    format!("orbit-constant v{} (before)", pre.version),
                ),
                (Swatch::Line(RED), format!("final v{} (after)", fin.version)),
                (Swatch::Ring(RED), "final table rows".into()),
                (Swatch::Dot(GREY), "good dynamic offsets".into()),
            ];
            if !tv.is_empty() {
                lg.push((Swatch::Line(BLACK), "simulator truth".into()));
            }
            lg.push((Swatch::Box(ROI_SHADE), "region of interest".into()));
            lg.push((Swatch::Box(ECL_SHADE), "eclipse branch".into()));
            if !umbra.is_empty() {
                lg.push((Swatch::Box(UMBRA), "umbra (simulator truth)".into()));
            }
            legend(&la, &lg)?;
        }
        for axis in 0..2 {
            let (ca, la) = split_legend(&areas[2 + axis], LEGEND_W);
            let (series, cap, lg) = if truth.is_empty() {
                let dv: Vec<(f64, f64)> = times
                    .iter()
                    .filter_map(|&t| Some((ax.x(t), (at(&fe, t)?[axis] - at(&pe, t)?[axis]) * 1e3)))
                    .collect();
                (
                    vec![(dv, PURPLE)],
                    format!("O{}: final − orbit-constant", axis + 1),
                    vec![(Swatch::Line(PURPLE), "final − orbit-constant".to_string())],
                )
            } else {
                let err = |e: &TableEval| -> Vec<(f64, f64, bool)> {
                    truth
                        .iter()
                        .filter_map(|x| {
                            Some((
                                ax.x(x.0),
                                (at(e, x.0)?[axis] - x.1[axis]) * 1e3,
                                roi_mask(x.0),
                            ))
                        })
                        .collect()
                };
                let (ep, ef) = (err(&pe), err(&fe));
                let rms = |v: &[(f64, f64, bool)]| {
                    let r: Vec<f64> = v.iter().filter(|p| p.2).map(|p| p.1).collect();
                    (r.iter().map(|x| x * x).sum::<f64>() / r.len().max(1) as f64).sqrt()
                };
                let cap = format!(
                    "O{} error against truth; RMS in the ROI: before {:.1} pT, after {:.1} pT",
                    axis + 1,
                    rms(&ep),
                    rms(&ef)
                );
                let strip = |v: &[(f64, f64, bool)]| v.iter().map(|p| (p.0, p.1)).collect();
                (
                    vec![(strip(&ep), BLUE), (strip(&ef), RED)],
                    cap,
                    vec![
                        (
                            Swatch::Line(BLUE),
                            "orbit-constant − truth (before)".to_string(),
                        ),
                        (Swatch::Line(RED), "final − truth (after)".to_string()),
                    ],
                )
            };
            let (lo, hi) = robust_range(
                series.iter().flat_map(|s| s.0.iter().map(|p| p.1)),
                0.002,
                0.1,
                5.0,
            );
            let mut c = frame.panel(&ca, &cap, lo..hi, &format!("ΔO{} (pT)", axis + 1), &num(0))?;
            c.draw_series(std::iter::once(PathElement::new(
                vec![(x0, 0.0), (x1, 0.0)],
                BLACK.stroke_width(1),
            )))
            .d()?;
            for (s, col) in &series {
                line(&mut c, s, max_dx, col.stroke_width(2))?;
            }
            top_bars(&mut c, &umbra)?;
            panels.push(panel(&c, &cap, false));
            let mut lg = lg;
            lg.push((Swatch::Box(ROI_SHADE), "region of interest".into()));
            lg.push((Swatch::Box(ECL_SHADE), "eclipse branch".into()));
            if !umbra.is_empty() {
                lg.push((Swatch::Box(UMBRA), "umbra (simulator truth)".into()));
            }
            legend(&la, &lg)?;
        }
        Ok(panels)
    })?;
    Ok(figure(kind, path, panels, notes))
}
