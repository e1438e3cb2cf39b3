//! The figures of the seed paper: week (Fig 1/2), temperature (Fig 3/4), branches
//! (Fig 5), epoch (Fig 6/7) and tables (Fig 8).

use super::data::{self, InstData};
use super::draw::*;
use super::{Figure, Kind, Panel, PlotError, PlotRequest};
use crate::pipeline::ModelFit;
use crate::products::dynoff::IntervalRow;
use crate::products::Level;
use crate::table::TableEval;
use crate::tempmodel::pwlin::PwLinear;
use crate::tempmodel::{TempModel, WindowFit};
use crate::time::Tt2000;
use crate::types::{FieldRange, Instrument, Spacecraft};
use plotters::prelude::{Color, PathElement, BLACK};
use std::path::PathBuf;

const HOUR_NS: f64 = 3.6e12;
const DAY_NS: f64 = 86_400e9;

/// `479–485` or `479, 481`.
fn orbit_text(o: &[i64]) -> String {
    match (o.first(), o.last()) {
        (Some(a), Some(b)) if a == b => format!("orbit {a}"),
        (Some(a), Some(b)) if o.len() as i64 == b - a + 1 => format!("orbits {a}–{b}"),
        _ => format!(
            "orbits {}",
            o.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn out_path(req: &PlotRequest, d: &InstData, kind: Kind, orbits: &[i64]) -> PathBuf {
    let (a, b) = (
        orbits.first().copied().unwrap_or(0),
        orbits.last().copied().unwrap_or(0),
    );
    req.out_dir
        .join(format!("{}_{}_{}_orbits{a}-{b}.png", d.sc, d.inst, kind))
}

fn figure(kind: Kind, path: PathBuf, panels: Vec<Panel>, notes: Vec<String>) -> Figure {
    let (width, height) = kind.size();
    Figure {
        kind: kind.as_str().into(),
        path,
        width,
        height,
        panels,
        notes,
    }
}

fn second_line(d: &InstData, notes: &[String]) -> String {
    let mut s = d.table_label();
    if !notes.is_empty() {
        s.push_str(&format!(" — {} note(s), see the report", notes.len()));
    }
    s
}

/// Whether a row is on the eclipse branch, as the fit classifies it.
fn is_eclipse(r: &IntervalRow, d: &InstData) -> bool {
    let dtdt = if r.dtemp_dt.is_finite() {
        r.dtemp_dt
    } else {
        d.smoothed.dtdt_at(Tt2000(r.t_center))
    };
    dtdt < d.cfg.tempmodel.thermal.dtdt_threshold
}

fn usable(r: &IntervalRow) -> bool {
    r.good && r.temp_sensor.is_finite()
}

/// Time spans as chart x spans.
fn xspans(ax: &TimeAxis, s: &[(i64, i64)]) -> Vec<(f64, f64)> {
    s.iter().map(|&(a, b)| (ax.x(a), ax.x(b))).collect()
}

// ---------------------------------------------------------------- week

pub fn week(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Week;
    let orbits = d.orbit_numbers(req.orbits.as_deref())?;
    let (t0, t1) = d.span_of(&orbits);
    let ax = TimeAxis::starting(t0, t1);
    let (x0, x1) = (ax.x(t0), ax.x(t1));
    let max_dx = ax.dx(1200e9);
    // |B| from the L2pre days, decimated to min/max per column by range.
    let mut pts: [Vec<(f64, f64)>; 2] = [Vec::new(), Vec::new()];
    let mut l2pre_version = None;
    for (date, path) in data::product_files(req.products, d.sc, d.inst.as_str(), Level::L2pre) {
        let (Ok(a), Some(Ok(b))) = (
            Tt2000::from_date(date),
            date.succ_opt().map(Tt2000::from_date),
        ) else {
            continue;
        };
        if b.0 <= t0 || a.0 >= t1 {
            continue;
        }
        let f = d.day_bmag(date, &path)?;
        l2pre_version = l2pre_version.or(f.table_version.clone());
        for (k, &t) in f.t.iter().enumerate() {
            if t >= t0 && t < t1 {
                let p = &mut pts[usize::from(f.hirange[k] != 0)];
                p.push((ax.x(t), f64::from(f.lo[k]).log10()));
                p.push((ax.x(t), f64::from(f.hi[k]).log10()));
            }
        }
    }
    let cols = [
        minmax_columns(&pts[0], x0, x1, 1200),
        minmax_columns(&pts[1], x0, x1, 1200),
    ];
    drop(pts);
    let rows: Vec<&IntervalRow> = d.rows(&orbits).collect();
    let prelim = d.prelim.as_ref().map(data::low_rows).unwrap_or_default();
    let fin = d
        .final_table
        .as_ref()
        .map(data::low_rows)
        .unwrap_or_default();
    let fin_eval = d
        .final_table
        .as_ref()
        .and_then(|t| TableEval::new(&t.table).ok());
    let roi = xspans(&ax, &d.roi);
    let ecl = xspans(&ax, &d.smoothed.stretches);
    let umbra = xspans(
        &ax,
        &req.truth
            .map(|r| data::truth_eclipses(r, d.sc, d.inst))
            .unwrap_or_default(),
    );
    let umbra_lg = |mut v: Vec<(Swatch, String)>| {
        if !umbra.is_empty() {
            v.push((Swatch::Box(UMBRA), "umbra (simulator truth)".into()));
        }
        v
    };
    let path = out_path(req, d, kind, &orbits);
    let notes = d.notes.clone();
    let line1 = format!(
        "{} {} — field, dynamic offsets, tables and sensor temperature, {}",
        d.sc,
        d.inst,
        orbit_text(&orbits)
    );
    let line2 = second_line(d, &notes);
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let areas = body.split_evenly((4, 1));
        let mut panels = Vec::new();
        let frame = TimePanels {
            ax: &ax,
            x: x0..x1,
            roi: &roi,
            ecl: &ecl,
        };
        // |B| and range.
        {
            let (ca, la) = split_legend(&areas[0], LEGEND_W);
            let all = cols.iter().flatten().flat_map(|c| [c.1, c.2]);
            let (lo, hi) = robust_range(all, 0.0, 0.05, 0.5);
            let mut c = frame.panel(
                &ca,
                "|B| from L2pre (DMPA Bt) and the range",
                lo..hi,
                "|B| (nT, log scale)",
                &|v| {
                    let b = 10f64.powf(*v);
                    if b >= 10.0 {
                        format!("{b:.0}")
                    } else {
                        format!("{b:.1}")
                    }
                },
            )?;
            for (k, color) in [(0, BLUE), (1, ORANGE)] {
                c.draw_series(cols[k].iter().map(|&(x, a, b)| {
                    PathElement::new(vec![(x, a), (x, b + 1e-3)], color.stroke_width(2))
                }))
                .d()?;
            }
            top_bars(&mut c, &umbra)?;
            panels.push(panel(&c, "|B|", false));
            legend(
                &la,
                &umbra_lg(vec![
                    (Swatch::Line(BLUE), "low range".into()),
                    (Swatch::Line(ORANGE), "high range".into()),
                    (Swatch::Box(ROI_SHADE), "region of interest".into()),
                    (
                        Swatch::Box(ECL_SHADE),
                        "eclipse branch (dT_S/dt < θ)".into(),
                    ),
                ]),
            )?;
        }
        for axis in 0..2 {
            let (ca, la) = split_legend(&areas[1 + axis], LEGEND_W);
            let good: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.good)
                .map(|r| (ax.x(r.t_center), r.o[axis]))
                .collect();
            let rej: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| !r.good && r.o[axis].is_finite())
                .map(|r| (ax.x(r.t_center), r.o[axis]))
                .collect();
            let rej_none: Vec<f64> = rows
                .iter()
                .filter(|r| !r.good && !r.o[axis].is_finite())
                .map(|r| ax.x(r.t_center))
                .collect();
            let in_t = |t: i64| t >= t0 && t < t1;
            let vals = good
                .iter()
                .map(|p| p.1)
                .chain(fin.iter().filter(|r| in_t(r.0)).map(|r| [r.1, r.2][axis]))
                .chain(
                    prelim
                        .iter()
                        .filter(|r| in_t(r.0))
                        .map(|r| [r.1, r.2][axis]),
                );
            let (lo, hi) = robust_range(vals, 0.005, 0.12, 0.05);
            let cap = format!("O{} (sensor frame)", axis + 1);
            let mut c = frame.panel(&ca, &cap, lo..hi, &format!("O{} (nT)", axis + 1), &num(3))?;
            // Orbit-constant values: one horizontal line per row, until the next.
            for (k, r) in prelim.iter().enumerate() {
                let a = r.0.max(t0);
                let b = prelim.get(k + 1).map_or(t1, |n| n.0).min(t1);
                if b > a {
                    let v = [r.1, r.2][axis].clamp(lo, hi);
                    c.draw_series(std::iter::once(PathElement::new(
                        vec![(ax.x(a), v), (ax.x(b), v)],
                        BLUE.stroke_width(3),
                    )))
                    .d()?;
                }
            }
            // The final table: exact through its rows (linear between them).
            if let Some(e) = &fin_eval {
                let mut ts: Vec<i64> = fin.iter().map(|r| r.0).filter(|&t| in_t(t)).collect();
                ts.push(t0);
                ts.push(t1 - 1);
                ts.sort_unstable();
                let pts: Vec<(f64, f64)> = ts
                    .iter()
                    .filter_map(|&t| {
                        e.at(FieldRange::Low, Tt2000(t))
                            .map(|x| (ax.x(t), x.o[axis]))
                    })
                    .collect();
                line(&mut c, &pts, f64::INFINITY, GREEN.stroke_width(2))?;
            }
            dots(&mut c, &good, 2, RED.filled())?;
            dots(&mut c, &rej, 2, BLACK.filled())?;
            let h = 0.04 * (hi - lo);
            c.draw_series(
                rej_none
                    .iter()
                    .map(|&x| PathElement::new(vec![(x, lo), (x, lo + h)], BLACK.stroke_width(1))),
            )
            .d()?;
            top_bars(&mut c, &umbra)?;
            panels.push(panel(&c, &cap, false));
            legend(
                &la,
                &umbra_lg(vec![
                    (Swatch::Dot(RED), "good dynamic offset".into()),
                    (Swatch::Dot(BLACK), "rejected (with a value)".into()),
                    (Swatch::Tick(BLACK), "rejected (no value)".into()),
                    (Swatch::Thick(BLUE), "orbit-constant (preliminary)".into()),
                    (Swatch::Line(GREEN), "final table o(t)".into()),
                    (Swatch::Box(ROI_SHADE), "region of interest".into()),
                    (Swatch::Box(ECL_SHADE), "eclipse branch".into()),
                ]),
            )?;
        }
        {
            let (ca, la) = split_legend(&areas[3], LEGEND_W);
            let pts: Vec<(f64, f64)> = d
                .hk_t
                .iter()
                .zip(&d.hk_v)
                .filter(|(&t, _)| t >= t0 && t < t1)
                .map(|(&t, &v)| (ax.x(t), v as f64))
                .collect();
            let (lo, hi) = robust_range(pts.iter().map(|p| p.1), 0.0, 0.06, 1.0);
            let mut c = frame.panel(
                &ca,
                "sensor temperature T_S (L1 housekeeping)",
                lo..hi,
                "T_S (°C)",
                &num(1),
            )?;
            line(&mut c, &pts, max_dx, PURPLE.stroke_width(2))?;
            top_bars(&mut c, &umbra)?;
            panels.push(panel(&c, "T_S", false));
            legend(
                &la,
                &umbra_lg(vec![
                    (Swatch::Line(PURPLE), "T_S".into()),
                    (Swatch::Box(ROI_SHADE), "region of interest".into()),
                    (Swatch::Box(ECL_SHADE), "eclipse branch".into()),
                ]),
            )?;
        }
        Ok(panels)
    })?;
    let mut notes = notes;
    if cols[0].is_empty() && cols[1].is_empty() {
        notes.push(format!(
            "{} {}: no L2pre products in the span",
            d.sc, d.inst
        ));
    }
    if let Some(v) = l2pre_version {
        notes.push(format!("L2pre calibrated with table v{v}"));
    }
    Ok(figure(kind, path, panels, notes))
}

// ------------------------------------------------------- model helpers

/// The window whose centre lies in the middle orbit of `orbits` (else the nearest).
fn window_for<'m>(fit: &'m ModelFit, orbits: &[i64]) -> Option<&'m WindowFit> {
    let mid = orbits.get(orbits.len() / 2).copied()?;
    let t_mid = fit
        .orbits
        .iter()
        .find(|o| o.number == mid)
        .map(|o| o.start_tt2000_ns / 2 + o.end_tt2000_ns / 2)?;
    fit.model
        .windows
        .iter()
        .min_by_key(|w| (w.t_centre - t_mid).unsigned_abs())
}

/// Every row of the window's orbits, from the products and the partial end orbits.
fn window_rows<'r>(d: &'r InstData, fit: &'r ModelFit, w: &WindowFit) -> Vec<&'r IntervalRow> {
    d.offsets
        .iter()
        .chain(fit.extra.iter())
        .filter(|o| o.orbit >= w.first_orbit && o.orbit <= w.last_orbit)
        .flat_map(|o| o.rows.iter())
        .collect()
}

/// The window's level and drift at t (what the normalisation removes).
fn level_at(m: &TempModel, w: &WindowFit, axis: usize, t: i64) -> f64 {
    w.level(axis, t, m.segment_at(Tt2000(t)))
}

/// Temperature grid over [a, b].
fn tgrid(a: f64, b: f64) -> Vec<f64> {
    if !(a.is_finite() && b.is_finite()) || b < a {
        return Vec::new();
    }
    let n = 200;
    (0..=n).map(|k| a + (b - a) * k as f64 / n as f64).collect()
}

fn minmax(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        })
}

/// o^A(T) + `shift` over the temperatures of `pts` (the eclipse branch adds the
/// time-dependent response H(t), which is no curve in T).
fn curve(w: &WindowFit, axis: usize, temps: &[f64], shift: f64) -> Vec<(f64, f64)> {
    let (a, b) = minmax(temps.iter().copied());
    tgrid(a, b)
        .into_iter()
        .map(|t| (t, w.a[axis].eval(t) + shift))
        .collect()
}

/// The model along [t0, t1) every 2 min as (T_S, o) with NaN breaks: ambient-branch
/// and eclipse-branch parts, o minus `norm(t)`.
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

/// The window's eclipse response H at a sample (what the model adds to o^A there).
fn transient(m: &TempModel, w: &WindowFit, axis: usize, r: &IntervalRow) -> f64 {
    let (x, s) = m.drive_at(axis, Tt2000(r.t_center));
    let v = w.response(axis, &x, s);
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

// --------------------------------------------------------- temperature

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
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let areas = body.split_evenly((2, 2));
        let mut panels = Vec::new();
        for axis in 0..2 {
            let (ca, la) = split_legend(&areas[axis], LEGEND_W);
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
            let mut c = chart(&ca, &cap, tlo..thi, lo..hi)?;
            mesh(
                &mut c,
                "T_S (°C)",
                &format!("O{} (nT)", axis + 1),
                &num(1),
                &num(3),
            )?;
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
            panels.push(panel(&c, &cap, false));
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
        }
        for axis in 0..2 {
            let (ca, la) = split_legend(&areas[2 + axis], LEGEND_W);
            let (Some(j), Some(wj), Some(ax)) = (jump, wj, ax_t) else {
                let cap = format!("O{}: no jump detected in the archive", axis + 1);
                let mut c = chart(&ca, &cap, 0.0..1.0, 0.0..1.0)?;
                mesh(&mut c, "T_S (°C)", "O (nT)", &num(1), &num(2))?;
                note(&c, "no jump detected")?;
                panels.push(panel(&c, &cap, true));
                continue;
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
            let norm =
                |r: &IntervalRow| r.o[axis] - (level_at(m, wj, axis, r.t_center) - lv_before);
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
            let mut c = chart(&ca, &cap, tlo..thi, lo..hi)?;
            mesh(
                &mut c,
                "T_S (°C)",
                &format!("O{} (nT)", axis + 1),
                &num(1),
                &num(3),
            )?;
            dots(&mut c, &bpts, 2, BLUE.filled())?;
            dots(&mut c, &raw, 3, ORANGE.stroke_width(1))?;
            dots(&mut c, &npts, 3, RED.filled())?;
            let shift = |t: i64| level_at(m, wj, axis, t) - lv_before;
            let [ta, te] = trajectory(m, axis, j.t, t_after, &shift);
            line(&mut c, &ta, f64::INFINITY, GREEN.stroke_width(2))?;
            line(&mut c, &te, f64::INFINITY, ORANGE.stroke_width(2))?;
            panels.push(panel(&c, &cap, false));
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
        }
        Ok(panels)
    })?;
    Ok(figure(kind, path, panels, notes))
}

// ------------------------------------------------------------ branches

/// Per axis: ambient points, eclipse points, o^A curve, o^E curve.
type BranchPts = [[Vec<(f64, f64)>; 4]; 2];

pub fn branches(req: &PlotRequest) -> Result<Figure, PlotError> {
    let kind = Kind::Branches;
    struct Cell {
        sc: Spacecraft,
        inst: Instrument,
        /// Per axis: ambient and eclipse points (normalised), curves.
        pts: Option<BranchPts>,
        orbits: (i64, i64),
        why: String,
        version: String,
    }
    let mut cells = Vec::new();
    let mut notes = Vec::new();
    let mut all_orbits: Vec<i64> = Vec::new();
    for n in 1..=4u8 {
        let Some(sc) = Spacecraft::new(n) else {
            continue;
        };
        for inst in [Instrument::Afg, Instrument::Dfg] {
            let mut cell = Cell {
                sc,
                inst,
                pts: None,
                orbits: (0, 0),
                why: "no products".into(),
                version: String::new(),
            };
            let has = (req.select)(sc, inst)
                && req.archive.days.contains_key(&(sc, inst))
                && crate::products::dynoff::dir(req.products, sc, inst).is_dir();
            if has {
                let r = (|| -> Result<_, PlotError> {
                    let d = InstData::load(req, sc, inst)?;
                    let (models, dev) = d.fit(req.archive, req.products)?;
                    d.check_fit(dev, &mut notes);
                    let sel = d.orbit_numbers(req.orbits.as_deref())?;
                    let fit = d.model_for(&models, &sel)?;
                    let w = window_for(fit, &sel)
                        .ok_or_else(|| PlotError::NoData("no fitted window".into()))?
                        .clone();
                    let rows: Vec<IntervalRow> = window_rows(&d, fit, &w)
                        .into_iter()
                        .filter(|r| usable(r))
                        .cloned()
                        .collect();
                    let mut out: BranchPts = Default::default();
                    for (axis, o) in out.iter_mut().enumerate() {
                        for r in &rows {
                            let e = is_eclipse(r, &d);
                            let v = r.o[axis]
                                - level_at(&fit.model, &w, axis, r.t_center)
                                - transient(&fit.model, &w, axis, r);
                            o[usize::from(e)].push((r.temp_sensor, v));
                        }
                        let ta: Vec<f64> = o[0].iter().map(|p| p.0).collect();
                        let te: Vec<f64> = o[1].iter().map(|p| p.0).collect();
                        o[2] = curve(&w, axis, &ta, 0.0);
                        let _ = te;
                    }
                    let version = d
                        .final_table
                        .as_ref()
                        .map_or("no final table".into(), |t| format!("final v{}", t.version));
                    Ok((out, (w.first_orbit, w.last_orbit), version))
                })();
                match r {
                    Ok((p, o, v)) => {
                        cell.pts = Some(p);
                        cell.orbits = o;
                        cell.version = v;
                        all_orbits.extend(o.0..=o.1);
                    }
                    Err(e) => {
                        cell.why = "no model (see the report)".into();
                        notes.push(format!("{sc} {inst}: {e}"));
                    }
                }
            }
            cells.push(cell);
        }
    }
    all_orbits.sort_unstable();
    all_orbits.dedup();
    let path = req
        .out_dir
        .join(match (all_orbits.first(), all_orbits.last()) {
            (Some(a), Some(b)) => format!("branches_orbits{a}-{b}.png"),
            _ => "branches.png".into(),
        });
    let versions: Vec<String> = cells
        .iter()
        .filter(|c| c.pts.is_some())
        .map(|c| format!("{} {} {}", c.sc, c.inst, c.version))
        .collect();
    let line1 = format!(
        "Ambient and eclipse branches of O1, O2, all 8 instruments, 7-orbit windows in {}",
        orbit_text(&all_orbits)
    );
    let line2 = format!(
        "points: offsets minus the window's level, drift and switch transients (recovery, onset); final tables: {}",
        if versions.is_empty() { "none".into() } else { versions.join(", ") }
    );
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let (grid, la) = split_legend(&body, 230);
        let areas = grid.split_evenly((4, 4));
        let mut panels = Vec::new();
        for (ci, cell) in cells.iter().enumerate() {
            for axis in 0..2 {
                // Rows: spacecraft; columns: afg O1, afg O2, dfg O1, dfg O2.
                let idx = (ci / 2) * 4 + (ci % 2) * 2 + axis;
                let area = &areas[idx];
                let Some(p) = &cell.pts else {
                    let cap = format!("{} {} O{}: {}", cell.sc, cell.inst, axis + 1, cell.why);
                    let mut c = chart(area, &cap, 0.0..1.0, 0.0..1.0)?;
                    mesh(
                        &mut c,
                        "T_S (°C)",
                        "O − level − transient (nT)",
                        &num(1),
                        &num(2),
                    )?;
                    note(&c, &cell.why)?;
                    panels.push(panel(&c, &cap, true));
                    continue;
                };
                let p = &p[axis];
                let (tlo, thi) = minmax(p[0].iter().chain(&p[1]).map(|q| q.0));
                let (lo, hi) =
                    robust_range(p[0].iter().chain(&p[1]).map(|q| q.1), 0.002, 0.1, 0.05);
                let cap = format!(
                    "{} {} O{} (orbits {}–{})",
                    cell.sc,
                    cell.inst,
                    axis + 1,
                    cell.orbits.0,
                    cell.orbits.1
                );
                let mut c = chart(area, &cap, (tlo - 0.3)..(thi + 0.3), lo..hi)?;
                mesh(
                    &mut c,
                    "T_S (°C)",
                    "O − level − transient (nT)",
                    &num(1),
                    &num(3),
                )?;
                dots(&mut c, &p[0], 2, BLUE.filled())?;
                dots(&mut c, &p[1], 2, RED.filled())?;
                line(&mut c, &p[2], f64::INFINITY, GREEN.stroke_width(3))?;
                line(&mut c, &p[3], f64::INFINITY, ORANGE.stroke_width(3))?;
                panels.push(panel(&c, &cap, false));
            }
        }
        legend(
            &la,
            &[
                (Swatch::Dot(BLUE), "ambient (adiabatic)".into()),
                (Swatch::Dot(RED), "eclipse (dT_S/dt < θ)".into()),
                (Swatch::Thick(GREEN), "fit o^A(T)".into()),
                (Swatch::Thick(ORANGE), "fit o^E(T)".into()),
            ],
        )?;
        Ok(panels)
    })?;
    Ok(figure(kind, path, panels, notes))
}

// --------------------------------------------------------------- epoch

/// The P-spline of the time-domain smoothing of the epoch figure, on its knots:
/// the model's own penalised fit (`PwLinear::fit_penalised`).
fn pspline(pts: &[(f64, f64, f64)], step: f64, lambda: f64) -> Vec<(f64, f64)> {
    let (a, b) = minmax(pts.iter().map(|p| p.0));
    if !(a.is_finite() && b > a) || pts.len() < 4 {
        return Vec::new();
    }
    let n = ((b - a) / step).ceil() as usize + 1;
    let knots: Vec<f64> = (0..n).map(|k| a + k as f64 * step).collect();
    PwLinear::fit_penalised(knots, pts, lambda)
        .map(|c| c.knots.into_iter().zip(c.coef).collect())
        .unwrap_or_default()
}

pub fn epoch(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Epoch;
    let (models, notes) = d.models_with_notes(req)?;
    let sel = d.orbit_numbers(req.orbits.as_deref())?;
    let fit = d.model_for(&models, &sel)?;
    let m = &fit.model;
    // 7 orbits: those asked for, or the window around the middle one.
    let block: Vec<i64> = match &req.orbits {
        Some(_) if sel.len() > 1 => sel.clone(),
        _ => {
            let w = window_for(fit, &sel)
                .ok_or_else(|| PlotError::NoData("no fitted window".into()))?;
            d.orbit_numbers(Some(&(w.first_orbit..=w.last_orbit).collect::<Vec<_>>()))?
        }
    };
    let t_ref = d.span_of(&block).0;
    let norm = |axis: usize, t: i64| -> f64 {
        m.jumps
            .iter()
            .filter(|j| j.t <= t && j.t > t_ref && j.d[axis].is_finite())
            .map(|j| j.d[axis])
            .sum()
    };
    struct Orbit {
        n: i64,
        pts: [Vec<(f64, f64, f64)>; 2],
        model: [Vec<(f64, f64)>; 2],
        temp: Vec<(f64, f64)>,
    }
    let mut orbs = Vec::new();
    for o in d.offsets.iter().filter(|o| block.contains(&o.orbit)) {
        let sm = &m.smoothed;
        let a = sm.t.partition_point(|&t| t < o.orbit_start);
        let b = sm.t.partition_point(|&t| t < o.orbit_end);
        let Some(kmin) = (a..b)
            .filter(|&k| sm.t_s[k].is_finite())
            .min_by(|&x, &y| sm.t_s[x].total_cmp(&sm.t_s[y]))
        else {
            continue;
        };
        let tmin = sm.t[kmin];
        let tau = |t: i64| (t - tmin) as f64 / HOUR_NS;
        let grid: Vec<i64> = (o.orbit_start..o.orbit_end)
            .step_by(120_000_000_000)
            .collect();
        let ev = m.eval(&grid);
        let mut orb = Orbit {
            n: o.orbit,
            pts: [Vec::new(), Vec::new()],
            model: [Vec::new(), Vec::new()],
            temp: (a..b).map(|k| (tau(sm.t[k]), sm.t_s[k])).collect(),
        };
        for (axis, evx) in ev.iter().enumerate() {
            orb.pts[axis] = o
                .rows
                .iter()
                .filter(|r| r.good && r.sigma[axis] > 0.0)
                .map(|r| {
                    (
                        tau(r.t_center),
                        r.o[axis] - norm(axis, r.t_center),
                        1.0 / (r.sigma[axis] * r.sigma[axis]),
                    )
                })
                .collect();
            orb.model[axis] = grid
                .iter()
                .zip(evx)
                .map(|(&t, &v)| (tau(t), v - norm(axis, t)))
                .collect();
        }
        orbs.push(orb);
    }
    if orbs.is_empty() {
        return Err(PlotError::NoData(
            "no orbit with a temperature minimum".into(),
        ));
    }
    let (xlo, xhi) = minmax(orbs.iter().flat_map(|o| o.temp.iter().map(|p| p.0)));
    let (xlo, xhi) = (xlo.max(-16.0), xhi.min(16.0));
    let block_n: Vec<i64> = orbs.iter().map(|o| o.n).collect();
    let path = out_path(req, d, kind, &block_n);
    let line1 = format!(
        "{} {} — superposed epoch of {}, epoch 0 = each orbit's T_S minimum",
        d.sc,
        d.inst,
        orbit_text(&block_n)
    );
    let line2 = second_line(d, &notes);
    let jumps_in = m
        .jumps
        .iter()
        .filter(|j| j.t > t_ref && j.t < d.span_of(&block).1)
        .count();
    let panels = render(&path, kind.size(), req.png_style(), |root| {
        let body = titled(root, &line1, &line2)?;
        let areas = body.split_evenly((3, 1));
        let mut panels = Vec::new();
        let orbit_legend: Vec<(Swatch, String)> = orbs
            .iter()
            .enumerate()
            .map(|(k, o)| {
                (
                    Swatch::Dot(PALETTE[k % PALETTE.len()]),
                    format!("orbit {}", o.n),
                )
            })
            .collect();
        for (axis, area) in areas.iter().take(2).enumerate() {
            let (ca, la) = split_legend(area, LEGEND_W);
            let pooled: Vec<(f64, f64, f64)> = orbs
                .iter()
                .flat_map(|o| o.pts[axis].iter().copied())
                .filter(|p| p.0 >= xlo && p.0 <= xhi)
                .collect();
            let spline = pspline(&pooled, 0.25, 2.0);
            let (lo, hi) = robust_range(pooled.iter().map(|p| p.1), 0.005, 0.12, 0.05);
            let cap = if jumps_in > 0 {
                format!("O{} (jumps removed: {} in the block)", axis + 1, jumps_in)
            } else {
                format!("O{}", axis + 1)
            };
            let mut c = chart(&ca, &cap, xlo..xhi, lo..hi)?;
            mesh(
                &mut c,
                "epoch time from the orbit's T_S minimum (h)",
                &format!("O{} (nT)", axis + 1),
                &num(0),
                &num(3),
            )?;
            for (k, o) in orbs.iter().enumerate() {
                let col = PALETTE[k % PALETTE.len()];
                line(&mut c, &o.model[axis], 0.2, col.stroke_width(1))?;
                let p: Vec<(f64, f64)> = o.pts[axis].iter().map(|p| (p.0, p.1)).collect();
                dots(&mut c, &p, 3, col.filled())?;
            }
            line(&mut c, &spline, f64::INFINITY, BLACK.stroke_width(3))?;
            panels.push(panel(&c, &cap, false));
            let mut lg = orbit_legend.clone();
            lg.push((Swatch::Dot(GREY), "dynamic offsets (dots)".into()));
            lg.push((Swatch::Line(GREY), "temperature model o(t)".into()));
            lg.push((Swatch::Thick(BLACK), "smoothing spline of the dots".into()));
            legend(&la, &lg)?;
        }
        {
            let (ca, la) = split_legend(&areas[2], LEGEND_W);
            let (lo, hi) = robust_range(
                orbs.iter().flat_map(|o| o.temp.iter().map(|p| p.1)),
                0.0,
                0.06,
                1.0,
            );
            let mut c = chart(
                &ca,
                "sensor temperature T_S (smoothed as the model uses it)",
                xlo..xhi,
                lo..hi,
            )?;
            mesh(
                &mut c,
                "epoch time from the orbit's T_S minimum (h)",
                "T_S (°C)",
                &num(0),
                &num(1),
            )?;
            for (k, o) in orbs.iter().enumerate() {
                line(
                    &mut c,
                    &o.temp,
                    0.5,
                    PALETTE[k % PALETTE.len()].stroke_width(2),
                )?;
            }
            panels.push(panel(&c, "T_S", false));
            let lg: Vec<(Swatch, String)> = orbit_legend
                .iter()
                .map(|(s, l)| match s {
                    Swatch::Dot(c) => (Swatch::Line(*c), l.clone()),
                    _ => (*s, l.clone()),
                })
                .collect();
            legend(&la, &lg)?;
        }
        Ok(panels)
    })?;
    Ok(figure(kind, path, panels, notes))
}

// -------------------------------------------------------------- tables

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
