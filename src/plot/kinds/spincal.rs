//! Figure `spincal`: the in-flight spin-harmonic parameters of the final table
//! (docs/spin-harmonics.md) against time. One panel per value the spin sees
//! (G2/G1, the orthogonality, U3a, U3b), each as its change from the prior: the
//! final table's rows, each orbit's estimate at its reference temperature with its
//! ±1σ (a ring where the prior's value is kept), and the simulator's true sensor
//! when `--truth` is given, with the table's rms error and the fraction of the
//! truth's samples that the orbit's estimate (its line in T_S, at the true T_S)
//! holds within 2σ (σ of the value and of the slope).

use super::{figure, orbit_text, out_path, xspans};
use crate::pipeline::InFlightEntry;
use crate::plot::data::{self, InstData};
use crate::plot::draw::*;
use crate::plot::{Figure, Kind, PlotError, PlotRequest};
use crate::spincal::Observed;
use crate::table::CalTable;
use crate::time::Tt2000;
use crate::types::FieldRange;
use plotters::prelude::{Color, PathElement, BLACK};

/// Per value: the caption, the axis unit and its scale from the value's units.
const VALUES: [(&str, &str, f64); 4] = [
    ("G2/G1", "1e-6", 1e6),
    ("orthogonality", "1e-3 °", 1e3),
    ("U3a", "1e-6", 1e6),
    ("U3b", "1e-6", 1e6),
];

/// The low-range values of `table` at time `t` (None before its first row).
fn values_at(table: &CalTable, t: i64) -> Option<[f64; 4]> {
    table
        .row_at(FieldRange::Low, Tt2000(t))
        .map(|r| Observed::of(&r.params).values())
}

/// The true values and T_S (°C) at the truth's hk times over [t0, t1).
fn truth_values(req: &PlotRequest, d: &InstData, t0: i64, t1: i64) -> Vec<(i64, [f64; 4], f64)> {
    let Some(root) = req.truth else {
        return Vec::new();
    };
    let mut v = Vec::new();
    for &date in d.days.keys() {
        let Some(day) = data::truth_day(root, d.sc, d.inst, date) else {
            continue;
        };
        for (k, &t) in day.hk_epoch.iter().enumerate() {
            if t < t0 || t >= t1 {
                continue;
            }
            if let Some(p) = day.cal(false, k, [0.0; 3]) {
                let temp = day.temp_sensor_true.get(k).copied().unwrap_or(f64::NAN);
                v.push((t, Observed::of(&p).values(), temp));
            }
        }
    }
    v.sort_by_key(|x| x.0);
    v.dedup_by_key(|x| x.0);
    v
}

pub fn spincal(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Spincal;
    let orbits = d.orbit_numbers(req.orbits.as_deref())?;
    let (t0, t1) = d.span_of(&orbits);
    let Some(fin) = &d.final_table else {
        return Err(PlotError::NoData(format!(
            "{} {}: no final table",
            d.sc, d.inst
        )));
    };
    let entries: Vec<(i64, i64, InFlightEntry)> = fin
        .in_flight
        .iter()
        .filter_map(|e| {
            let (a, b) = e.span()?;
            (b.0 > t0 && a.0 < t1).then(|| (a.0, b.0, e.clone()))
        })
        .collect();
    if entries.is_empty() {
        return Err(PlotError::NoData(format!(
            "{} {}: the final table v{} has no in-flight parameters (spincal disabled, or a table older than them)",
            d.sc, d.inst, fin.version
        )));
    }
    let (prior, _) = crate::pipeline::load_prior(req.archive, d.sc, d.inst)?;
    let ax = TimeAxis::starting(t0, t1);
    let (x0, x1) = (ax.x(t0), ax.x(t1));
    // The prior holds from its first row back, as the pipeline reads it.
    let base = |t: i64| {
        prior
            .row_at_or_first(FieldRange::Low, Tt2000(t))
            .map(|r| Observed::of(&r.params).values())
    };
    // The final table's rows as steps, and each orbit's σ for the truth's check.
    let rows: Vec<(i64, [f64; 4])> = fin
        .table
        .rows_of(FieldRange::Low)
        .filter(|r| r.valid_from.0 < t1)
        .map(|r| (r.valid_from.0.max(t0), Observed::of(&r.params).values()))
        .collect();
    // The orbit's estimate at `temp` °C and its 1σ, of value k.
    let estimate_at = |t: i64, temp: f64, k: usize| -> Option<(f64, f64)> {
        let (_, _, e) = entries.iter().find(|(a, b, _)| *a <= t && t < *b)?;
        let (v, s) = (e.values?[k], e.sigma[k]?);
        let d = e.t_ref_degc.map_or(0.0, |r| temp - r);
        let slope = e.slope_per_degc.map_or(0.0, |x| x[k]);
        let ss = if slope != 0.0 {
            e.slope_sigma_per_degc[k].unwrap_or(0.0) * d
        } else {
            0.0
        };
        Some((v + slope * d, s.hypot(ss)))
    };
    let truth = truth_values(req, d, t0, t1);
    let path = out_path(req, d, kind, &orbits);
    let notes = d.notes.clone();
    let applied = entries.iter().filter(|e| e.2.values.is_some()).count();
    let line1 = format!(
        "{} {} — in-flight spin-harmonic parameters of the final table v{}, change from the prior, {}",
        d.sc,
        d.inst,
        fin.version,
        orbit_text(&orbits)
    );
    let line2 = format!(
        "{} of {} orbits with values in flight (the others keep the prior's); dots: each orbit's estimate at its reference T_S, ±1σ",
        applied,
        entries.len()
    );
    let max_dx = ax.dx(1200e9);
    let roi = xspans(&ax, &d.roi);
    let ecl = xspans(&ax, &d.smoothed.stretches);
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
        for (k, &(name, unit, scale)) in VALUES.iter().enumerate() {
            let (ca, la) = split_legend(&areas[k], LEGEND_W);
            let rel = |t: i64, v: f64| base(t).map(|b| (v - b[k]) * scale);
            // Steps: each row to the next (or the span's end).
            let mut steps = Vec::with_capacity(2 * rows.len());
            for (i, (t, v)) in rows.iter().enumerate() {
                let next = rows.get(i + 1).map_or(t1, |r| r.0);
                if let (Some(a), Some(b)) = (rel(*t, v[k]), rel(next - 1, v[k])) {
                    steps.push((ax.x(*t), a));
                    steps.push((ax.x(next), b));
                }
            }
            // Each orbit's estimate at its middle, ±1σ.
            let marks: Vec<(f64, f64, f64, bool)> = entries
                .iter()
                .filter_map(|(a, b, e)| {
                    let mid = a / 2 + b / 2;
                    let held = e.values.is_none();
                    let v = match e.values {
                        Some(v) => rel(mid, v[k])?,
                        None => 0.0,
                    };
                    let s = e.sigma[k]? * scale;
                    Some((ax.x(mid.clamp(t0, t1 - 1)), v, s, held))
                })
                .collect();
            let tv: Vec<(f64, f64)> = truth
                .iter()
                .filter_map(|(t, v, _)| Some((ax.x(*t), rel(*t, v[k])?)))
                .collect();
            // The table against the truth (rms), and the estimate's 2σ coverage.
            let (mut n, mut ss, mut ne, mut n2) = (0usize, 0.0, 0usize, 0usize);
            for (t, v, temp) in &truth {
                if let Some(tab) = values_at(&fin.table, *t) {
                    n += 1;
                    ss += (tab[k] - v[k]).powi(2);
                }
                if let Some((e, s)) = estimate_at(*t, *temp, k) {
                    ne += 1;
                    n2 += usize::from((e - v[k]).abs() <= 2.0 * s);
                }
            }
            let cap = match (n, ne) {
                (0, _) => format!("{name} − prior"),
                (_, 0) => format!(
                    "{name} − prior; table − truth rms {:.2} ({unit})",
                    (ss / n as f64).sqrt() * scale
                ),
                _ => format!(
                    "{name} − prior; table − truth rms {:.2} ({unit}); estimate within 2σ {:.0}%",
                    (ss / n as f64).sqrt() * scale,
                    100.0 * n2 as f64 / ne as f64
                ),
            };
            let (lo, hi) = robust_range(
                steps
                    .iter()
                    .map(|p| p.1)
                    .chain(tv.iter().map(|p| p.1))
                    .chain(marks.iter().flat_map(|m| [m.1 - m.2, m.1 + m.2])),
                0.0,
                0.1,
                1.0,
            );
            let mut c = frame.panel(
                &ca,
                &cap,
                lo..hi,
                &format!("{name} − prior ({unit})"),
                &num(1),
            )?;
            if lo < 0.0 && hi > 0.0 {
                c.draw_series(std::iter::once(PathElement::new(
                    vec![(x0, 0.0), (x1, 0.0)],
                    GREY.stroke_width(1),
                )))
                .d()?;
            }
            if !tv.is_empty() {
                line(&mut c, &tv, max_dx, BLACK.stroke_width(1))?;
            }
            line(&mut c, &steps, f64::INFINITY, RED.stroke_width(2))?;
            c.draw_series(marks.iter().map(|&(x, v, s, _)| {
                PathElement::new(vec![(x, v - s), (x, v + s)], BLUE.stroke_width(2))
            }))
            .d()?;
            let (held, used): (Vec<_>, Vec<_>) = marks.iter().partition(|m| m.3);
            let pts =
                |m: &[&(f64, f64, f64, bool)]| m.iter().map(|m| (m.0, m.1)).collect::<Vec<_>>();
            dots(&mut c, &pts(&used), 4, BLUE.filled())?;
            dots(&mut c, &pts(&held), 4, BLUE.stroke_width(2))?;
            panels.push(panel(&c, &cap, false));
            let mut lg = vec![
                (Swatch::Line(RED), format!("final table v{}", fin.version)),
                (Swatch::Dot(BLUE), "orbit estimate ±1σ".into()),
                (Swatch::Ring(BLUE), "prior kept (±1σ)".into()),
            ];
            if !tv.is_empty() {
                lg.push((Swatch::Line(BLACK), "simulator truth".into()));
            }
            lg.push((Swatch::Box(ROI_SHADE), "region of interest".into()));
            lg.push((Swatch::Box(ECL_SHADE), "eclipse branch".into()));
            legend(&la, &lg)?;
        }
        Ok(panels)
    })?;
    Ok(figure(kind, path, panels, notes))
}
