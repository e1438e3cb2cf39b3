//! Fig 6/7: superposed epoch of 7 orbits about each orbit's T_S minimum.

use super::model::{minmax, window_for};
use super::{figure, orbit_text, out_path, second_line, HOUR_NS};
use crate::plot::data::InstData;
use crate::plot::draw::*;
use crate::plot::{Figure, Kind, PlotError, PlotRequest};
use crate::tempmodel::pwlin::PwLinear;
use plotters::prelude::{Color, BLACK};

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
