//! Fig 3/4: offsets against T_S for a 7-orbit window, with the model's curves and
//! a jump.

use super::model::{curve, level_at, minmax, window_for, window_rows};
use super::{figure, is_eclipse, orbit_text, out_path, second_line, usable, DAY_NS};
use crate::pipeline::ModelFit;
use crate::plot::data::InstData;
use crate::plot::draw::*;
use crate::plot::{Figure, Kind, Panel, PlotError, PlotRequest};
use crate::products::dynoff::IntervalRow;
use crate::tempmodel::{Jump, TempModel, WindowFit};
use crate::time::Tt2000;
use plotters::prelude::Color;

/// The window of the figure, its rows, and the jump nearest it with the window
/// that straddles that jump.
struct Window<'a> {
    d: &'a InstData<'a>,
    fit: &'a ModelFit,
    w: &'a WindowFit,
    rows: Vec<&'a IntervalRow>,
    jump: Option<&'a Jump>,
    wj: Option<&'a WindowFit>,
    ax_t: Option<TimeAxis>,
}

pub fn temperature(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Temperature;
    let (models, notes) = d.models_with_notes(req)?;
    let sel = d.orbit_numbers(req.orbits.as_deref())?;
    let fit = d.model_for(&models, &sel)?;
    let m = &fit.model;
    let w = window_for(fit, &sel)
        .ok_or_else(|| PlotError::NoData("no fitted window for these orbits".into()))?;
    let block: Vec<i64> = (w.first_orbit..=w.last_orbit).collect();
    let rows: Vec<&IntervalRow> = window_rows(d, fit, w)
        .into_iter()
        .filter(|r| usable(r))
        .collect();
    if rows.is_empty() {
        return Err(PlotError::NoData(format!(
            "{} {}: no good dynamic offsets in orbits {}–{}",
            d.sc, d.inst, w.first_orbit, w.last_orbit
        )));
    }
    // The jump nearest the block, and the window that straddles it.
    let jump = m
        .jumps
        .iter()
        .min_by_key(|j| (j.t - w.t_centre).unsigned_abs());
    let wj = jump.and_then(|j| {
        m.windows
            .iter()
            .min_by_key(|x| (x.t_centre - j.t).unsigned_abs())
    });
    let path = out_path(req, d, kind, &block);
    let line1 = format!(
        "{} {} — dynamic offsets against sensor temperature, the model's 7-orbit window {}",
        d.sc,
        d.inst,
        orbit_text(&block)
    );
    let line2 = second_line(d, &notes);
    let ax_t = jump.map(|j| TimeAxis::starting(j.t, j.t));
    let fig = Window {
        d,
        fit,
        w,
        rows,
        jump,
        wj,
        ax_t,
    };
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let areas = body.split_evenly((2, 2));
        let mut panels = Vec::new();
        for (axis, area) in areas[..2].iter().enumerate() {
            panels.push(fig.window_panel(area, axis)?);
        }
        for (axis, area) in areas[2..4].iter().enumerate() {
            panels.push(fig.jump_panel(area, axis)?);
        }
        Ok(panels)
    })?;
    Ok(figure(kind, path, panels, notes))
}

impl Window<'_> {
    /// One axis against T_S over the window: the rows by branch, the adiabatic
    /// curve of the centre orbit's level and the model along each orbit.
    fn window_panel(&self, area: &Area, axis: usize) -> DResult<Panel> {
        let Window {
            d, fit, w, rows, ..
        } = self;
        let (d, fit, w) = (*d, *fit, *w);
        let m = &fit.model;
        let (ca, la) = split_legend(area, LEGEND_W);
        let amb: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| !is_eclipse(r, d))
            .map(|r| (r.temp_sensor, r.o[axis]))
            .collect();
        let ecl: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| is_eclipse(r, d))
            .map(|r| (r.temp_sensor, r.o[axis]))
            .collect();
        let (tlo, thi) = minmax(rows.iter().map(|r| r.temp_sensor));
        let (tlo, thi) = (tlo - 0.3, thi + 0.3);
        let (lo, hi) = robust_range(rows.iter().map(|r| r.o[axis]), 0.002, 0.1, 0.05);
        let cap = format!(
            "O{} against T_S, orbits {}–{}",
            axis + 1,
            w.first_orbit,
            w.last_orbit
        );
        let mut c = offset_chart(&ca, &cap, tlo..thi, lo..hi, axis)?;
        // The adiabatic curve of the centre orbit's level, far from any switch.
        let seg_c = m
            .segment_at(Tt2000(w.t_centre))
            .min(w.levels.len().saturating_sub(1));
        let lv_c = w.levels.get(seg_c).map_or(0.0, |l| l[axis]);
        let ta: Vec<f64> = rows.iter().map(|r| r.temp_sensor).collect();
        line(
            &mut c,
            &curve(w, axis, &ta, lv_c),
            f64::INFINITY,
            GREY.stroke_width(2),
        )?;
        // The model along each orbit of the block, against the T_S it maps.
        for o in fit
            .orbits
            .iter()
            .filter(|o| o.number >= w.first_orbit && o.number <= w.last_orbit)
        {
            let [ta, te] = trajectory(m, axis, o.start_tt2000_ns, o.end_tt2000_ns, &|_| 0.0);
            line(&mut c, &ta, f64::INFINITY, GREEN.stroke_width(2))?;
            line(&mut c, &te, f64::INFINITY, ORANGE.stroke_width(2))?;
        }
        dots(&mut c, &amb, 3, BLUE.filled())?;
        dots(&mut c, &ecl, 3, RED.filled())?;
        let p = panel(&c, &cap, false);
        let lg = vec![
            (Swatch::Dot(BLUE), "ambient (adiabatic) branch".into()),
            (Swatch::Dot(RED), "eclipse branch (dT_S/dt < θ)".into()),
            (
                Swatch::Line(GREEN),
                "model o(t) on the ambient branch".into(),
            ),
            (
                Swatch::Line(ORANGE),
                "model o(t) on the eclipse branch".into(),
            ),
            (Swatch::Line(GREY), "o^A(T) + level, no transient".into()),
        ];
        legend(&la, &lg)?;
        Ok(p)
    }

    /// One axis across the jump: the rows before, and the 24 h after raw and
    /// normalised to the level before, with the model after.
    fn jump_panel(&self, area: &Area, axis: usize) -> DResult<Panel> {
        let Window {
            d,
            fit,
            jump,
            wj,
            ax_t,
            ..
        } = self;
        let (d, fit, jump, wj) = (*d, *fit, *jump, *wj);
        let m = &fit.model;
        let (ca, la) = split_legend(area, LEGEND_W);
        let (Some(j), Some(wj), Some(ax)) = (jump, wj, ax_t.as_ref()) else {
            let cap = format!("O{}: no jump detected in the archive", axis + 1);
            let mut c = chart(&ca, &cap, 0.0..1.0, 0.0..1.0)?;
            mesh(&mut c, "T_S (°C)", "O (nT)", &num(1), &num(2))?;
            note(&c, "no jump detected")?;
            return Ok(panel(&c, &cap, true));
        };
        let seg_before = m.segment_at(Tt2000(j.t - 1));
        let lv_before = wj.levels.get(seg_before).map_or(0.0, |l| l[axis]);
        let next_jump = m
            .jumps
            .iter()
            .map(|x| x.t)
            .find(|&t| t > j.t)
            .unwrap_or(i64::MAX);
        let t_after = (j.t + DAY_NS as i64).min(next_jump);
        let all: Vec<&IntervalRow> = window_rows(d, fit, wj)
            .into_iter()
            .chain(d.offsets.iter().flat_map(|o| o.rows.iter()))
            .filter(|r| usable(r))
            .collect();
        let mut before: Vec<&IntervalRow> = all
            .iter()
            .copied()
            .filter(|r| r.t_center < j.t && r.orbit >= wj.first_orbit)
            .collect();
        before.sort_by_key(|r| r.t_center);
        before.dedup_by_key(|r| r.t_center);
        let mut after: Vec<&IntervalRow> = all
            .iter()
            .copied()
            .filter(|r| r.t_center >= j.t && r.t_center < t_after)
            .collect();
        after.sort_by_key(|r| r.t_center);
        after.dedup_by_key(|r| r.t_center);
        let norm = |r: &IntervalRow| r.o[axis] - (level_at(m, wj, axis, r.t_center) - lv_before);
        let bpts: Vec<(f64, f64)> = before.iter().map(|r| (r.temp_sensor, norm(r))).collect();
        let raw: Vec<(f64, f64)> = after.iter().map(|r| (r.temp_sensor, r.o[axis])).collect();
        let npts: Vec<(f64, f64)> = after.iter().map(|r| (r.temp_sensor, norm(r))).collect();
        let (tlo, thi) = minmax(bpts.iter().chain(&raw).map(|p| p.0));
        let (tlo, thi) = (tlo - 0.3, thi + 0.3);
        let (lo, hi) = robust_range(
            bpts.iter().chain(&raw).chain(&npts).map(|p| p.1),
            0.002,
            0.1,
            0.05,
        );
        let cap = format!(
            "O{} across the jump at {} (ΔO{} = {:+.0} pT)",
            axis + 1,
            ax.stamp(j.t),
            axis + 1,
            j.d[axis] * 1e3
        );
        let mut c = offset_chart(&ca, &cap, tlo..thi, lo..hi, axis)?;
        dots(&mut c, &bpts, 2, BLUE.filled())?;
        dots(&mut c, &raw, 3, ORANGE.stroke_width(1))?;
        dots(&mut c, &npts, 3, RED.filled())?;
        let shift = |t: i64| level_at(m, wj, axis, t) - lv_before;
        let [ta, te] = trajectory(m, axis, j.t, t_after, &shift);
        line(&mut c, &ta, f64::INFINITY, GREEN.stroke_width(2))?;
        line(&mut c, &te, f64::INFINITY, ORANGE.stroke_width(2))?;
        let p = panel(&c, &cap, false);
        legend(
            &la,
            &[
                (
                    Swatch::Dot(BLUE),
                    format!("before the jump (from orbit {})", wj.first_orbit),
                ),
                (Swatch::Ring(ORANGE), "24 h after the jump, raw".into()),
                (Swatch::Dot(RED), "24 h after, normalised".into()),
                (Swatch::Line(GREEN), "model o(t) after, normalised".into()),
            ],
        )?;
        Ok(p)
    }
}

/// The model along [t0, t1) every 2 min as (T_S, o) with NaN breaks: ambient-branch
/// and eclipse-branch parts, o minus `norm(t)`.
/// A panel of offset `axis` against T_S over `x` × `y`.
fn offset_chart<'a, 'b>(
    ca: &'a Area<'b>,
    cap: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    axis: usize,
) -> DResult<Chart<'a, 'b>> {
    let mut c = chart(ca, cap, x, y)?;
    mesh(
        &mut c,
        "T_S (°C)",
        &format!("O{} (nT)", axis + 1),
        &num(1),
        &num(3),
    )?;
    Ok(c)
}

fn trajectory(
    m: &TempModel,
    axis: usize,
    t0: i64,
    t1: i64,
    norm: &dyn Fn(i64) -> f64,
) -> [Vec<(f64, f64)>; 2] {
    let grid: Vec<i64> = (t0..t1).step_by(120_000_000_000).collect();
    let ev = m.eval(&grid);
    let mut out = [Vec::new(), Vec::new()];
    let nan = (f64::NAN, f64::NAN);
    for (k, &t) in grid.iter().enumerate() {
        let p = (m.smoothed.temp_at(Tt2000(t)), ev[axis][k] - norm(t));
        let e = usize::from(m.is_eclipse(Tt2000(t)));
        out[e].push(p);
        out[1 - e].push(nan);
    }
    out
}
