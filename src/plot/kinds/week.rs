//! Fig 1/2: |B| and range, the dynamic offsets with the orbit-constant and final
//! tables, and the sensor temperature, over a span of orbits.

use super::{figure, orbit_text, out_path, second_line, xspans};
use crate::plot::data::{self, InstData};
use crate::plot::draw::*;
use crate::plot::{Figure, Kind, Panel, PlotError, PlotRequest};
use crate::products::dynoff::IntervalRow;
use crate::products::Level;
use crate::table::TableEval;
use crate::time::Tt2000;
use crate::types::FieldRange;
use plotters::prelude::{Color, PathElement, BLACK};

/// The data of the figure's span, drawn by the panels.
struct Week<'a> {
    d: &'a InstData<'a>,
    ax: &'a TimeAxis,
    t0: i64,
    t1: i64,
    rows: Vec<&'a IntervalRow>,
    prelim: Vec<(i64, f64, f64)>,
    fin: Vec<(i64, f64, f64)>,
    fin_eval: Option<TableEval>,
    /// The simulator's umbrae (when its truth is at hand), as chart x spans.
    umbra: Vec<(f64, f64)>,
}

/// |B| as min/max columns by range, low and high.
type BmagColumns = [Vec<(f64, f64, f64)>; 2];

pub fn week(req: &PlotRequest, d: &InstData) -> Result<Figure, PlotError> {
    let kind = Kind::Week;
    let orbits = d.orbit_numbers(req.orbits.as_deref())?;
    let (t0, t1) = d.span_of(&orbits);
    let ax = TimeAxis::starting(t0, t1);
    let (x0, x1) = (ax.x(t0), ax.x(t1));
    let (cols, l2pre_version) = bmag_columns(req, d, &ax, (t0, t1))?;
    let w = Week {
        d,
        ax: &ax,
        t0,
        t1,
        rows: d.rows(&orbits).collect(),
        prelim: d.prelim.as_ref().map(data::low_rows).unwrap_or_default(),
        fin: d
            .final_table
            .as_ref()
            .map(data::low_rows)
            .unwrap_or_default(),
        fin_eval: d
            .final_table
            .as_ref()
            .and_then(|t| TableEval::new(&t.table).ok()),
        umbra: xspans(
            &ax,
            &req.truth
                .map(|r| data::truth_eclipses(r, d.sc, d.inst))
                .unwrap_or_default(),
        ),
    };
    let roi = xspans(&ax, &d.roi);
    let ecl = xspans(&ax, &d.smoothed.stretches);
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
        let frame = TimePanels {
            ax: &ax,
            x: x0..x1,
            roi: &roi,
            ecl: &ecl,
        };
        Ok(vec![
            w.bmag_panel(&frame, &areas[0], &cols)?,
            w.offset_panel(&frame, &areas[1], 0)?,
            w.offset_panel(&frame, &areas[2], 1)?,
            w.temperature_panel(&frame, &areas[3])?,
        ])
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

/// |B| from the L2pre days in [t0, t1), decimated to min/max per column by range;
/// and the table version the L2pre was calibrated with.
fn bmag_columns(
    req: &PlotRequest,
    d: &InstData,
    ax: &TimeAxis,
    (t0, t1): (i64, i64),
) -> Result<(BmagColumns, Option<String>), PlotError> {
    let (x0, x1) = (ax.x(t0), ax.x(t1));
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
    Ok((cols, l2pre_version))
}

impl Week<'_> {
    /// A panel's legend, with the umbra's swatch where the truth shows them.
    fn with_umbra(&self, mut v: Vec<(Swatch, String)>) -> Vec<(Swatch, String)> {
        if !self.umbra.is_empty() {
            v.push((Swatch::Box(UMBRA), "umbra (simulator truth)".into()));
        }
        v
    }

    /// |B| and the range.
    fn bmag_panel(&self, frame: &TimePanels, area: &Area, cols: &BmagColumns) -> DResult<Panel> {
        let (ca, la) = split_legend(area, LEGEND_W);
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
        top_bars(&mut c, &self.umbra)?;
        let p = panel(&c, "|B|", false);
        legend(
            &la,
            &self.with_umbra(vec![
                (Swatch::Line(BLUE), "low range".into()),
                (Swatch::Line(ORANGE), "high range".into()),
                (Swatch::Box(ROI_SHADE), "region of interest".into()),
                (
                    Swatch::Box(ECL_SHADE),
                    "eclipse branch (dT_S/dt < θ)".into(),
                ),
            ]),
        )?;
        Ok(p)
    }

    /// One offset axis: the dynamic offsets, the orbit-constant and the final table.
    fn offset_panel(&self, frame: &TimePanels, area: &Area, axis: usize) -> DResult<Panel> {
        let Week {
            ax,
            t0,
            t1,
            rows,
            prelim,
            fin,
            fin_eval,
            ..
        } = self;
        let (ax, t0, t1) = (*ax, *t0, *t1);
        let (ca, la) = split_legend(area, LEGEND_W);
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
        top_bars(&mut c, &self.umbra)?;
        let p = panel(&c, &cap, false);
        legend(
            &la,
            &self.with_umbra(vec![
                (Swatch::Dot(RED), "good dynamic offset".into()),
                (Swatch::Dot(BLACK), "rejected (with a value)".into()),
                (Swatch::Tick(BLACK), "rejected (no value)".into()),
                (Swatch::Thick(BLUE), "orbit-constant (preliminary)".into()),
                (Swatch::Line(GREEN), "final table o(t)".into()),
                (Swatch::Box(ROI_SHADE), "region of interest".into()),
                (Swatch::Box(ECL_SHADE), "eclipse branch".into()),
            ]),
        )?;
        Ok(p)
    }

    /// The sensor temperature from the L1 housekeeping.
    fn temperature_panel(&self, frame: &TimePanels, area: &Area) -> DResult<Panel> {
        let Week { d, ax, t0, t1, .. } = *self;
        let max_dx = ax.dx(1200e9);
        let (ca, la) = split_legend(area, LEGEND_W);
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
        top_bars(&mut c, &self.umbra)?;
        let p = panel(&c, "T_S", false);
        legend(
            &la,
            &self.with_umbra(vec![
                (Swatch::Line(PURPLE), "T_S".into()),
                (Swatch::Box(ROI_SHADE), "region of interest".into()),
                (Swatch::Box(ECL_SHADE), "eclipse branch".into()),
            ]),
        )?;
        Ok(p)
    }
}
