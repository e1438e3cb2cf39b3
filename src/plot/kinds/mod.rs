//! The figures of the seed paper, one per file: week (Fig 1/2), temperature
//! (Fig 3/4), branches (Fig 5), epoch (Fig 6/7) and tables (Fig 8); the helpers
//! they share here and in `model.rs` (the fitted model as the figures draw it).

mod branches;
mod epoch;
mod model;
mod spincal;
mod tables;
mod temperature;
mod week;

pub use branches::branches;
pub use epoch::epoch;
pub use spincal::spincal;
pub use tables::tables;
pub use temperature::temperature;
pub use week::week;

use super::data::InstData;
use super::draw::TimeAxis;
use super::{Figure, Kind, Panel, PlotRequest};
use crate::products::dynoff::IntervalRow;
use crate::time::Tt2000;
use std::path::PathBuf;

pub(super) const HOUR_NS: f64 = 3.6e12;
pub(super) const DAY_NS: f64 = 86_400e9;

/// `479–485` or `479, 481`.
pub(super) fn orbit_text(o: &[i64]) -> String {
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

pub(super) fn out_path(req: &PlotRequest, d: &InstData, kind: Kind, orbits: &[i64]) -> PathBuf {
    let (a, b) = (
        orbits.first().copied().unwrap_or(0),
        orbits.last().copied().unwrap_or(0),
    );
    req.out_dir
        .join(format!("{}_{}_{}_orbits{a}-{b}.png", d.sc, d.inst, kind))
}

pub(super) fn figure(kind: Kind, path: PathBuf, panels: Vec<Panel>, notes: Vec<String>) -> Figure {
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

pub(super) fn second_line(d: &InstData, notes: &[String]) -> String {
    let mut s = d.table_label();
    if !notes.is_empty() {
        s.push_str(&format!(" — {} note(s), see the report", notes.len()));
    }
    s
}

/// Whether a row is on the eclipse branch, as the fit classifies it.
pub(super) fn is_eclipse(r: &IntervalRow, d: &InstData) -> bool {
    let dtdt = if r.dtemp_dt.is_finite() {
        r.dtemp_dt
    } else {
        d.smoothed.dtdt_at(Tt2000(r.t_center))
    };
    dtdt < d.cfg.tempmodel.thermal.dtdt_threshold
}

pub(super) fn usable(r: &IntervalRow) -> bool {
    r.good && r.temp_sensor.is_finite()
}

/// Time spans as chart x spans.
pub(super) fn xspans(ax: &TimeAxis, s: &[(i64, i64)]) -> Vec<(f64, f64)> {
    s.iter().map(|&(a, b)| (ax.x(a), ax.x(b))).collect()
}
