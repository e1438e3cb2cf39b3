//! Fig 5: the ambient and eclipse branches of every axis of all 8 instruments.

use super::model::{curve, level_at, minmax, transient, window_for, window_rows};
use super::{figure, is_eclipse, orbit_text, usable};
use crate::plot::data::InstData;
use crate::plot::draw::*;
use crate::plot::{Figure, Kind, PlotError, PlotRequest};
use crate::products::dynoff::IntervalRow;
use crate::types::{Instrument, Spacecraft};
use plotters::prelude::Color;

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
