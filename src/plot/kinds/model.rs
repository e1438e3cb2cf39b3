//! The fitted temperature model as the figures draw it: the window of an orbit,
//! its rows, levels, curves and transients.

use crate::pipeline::ModelFit;
use crate::plot::data::InstData;
use crate::products::dynoff::IntervalRow;
use crate::tempmodel::{TempModel, WindowFit};
use crate::time::Tt2000;

/// The window whose centre lies in the middle orbit of `orbits` (else the nearest).
pub(super) fn window_for<'m>(fit: &'m ModelFit, orbits: &[i64]) -> Option<&'m WindowFit> {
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
pub(super) fn window_rows<'r>(
    d: &'r InstData,
    fit: &'r ModelFit,
    w: &WindowFit,
) -> Vec<&'r IntervalRow> {
    d.offsets
        .iter()
        .chain(fit.extra.iter())
        .filter(|o| o.orbit >= w.first_orbit && o.orbit <= w.last_orbit)
        .flat_map(|o| o.rows.iter())
        .collect()
}

/// The window's level and drift at t (what the normalisation removes).
pub(super) fn level_at(m: &TempModel, w: &WindowFit, axis: usize, t: i64) -> f64 {
    w.level(axis, t, m.segment_at(Tt2000(t)))
}

/// Temperature grid over [a, b].
pub(super) fn tgrid(a: f64, b: f64) -> Vec<f64> {
    if !(a.is_finite() && b.is_finite()) || b < a {
        return Vec::new();
    }
    let n = 200;
    (0..=n).map(|k| a + (b - a) * k as f64 / n as f64).collect()
}

pub(super) fn minmax(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        })
}

/// o^A(T) + `shift` over the temperatures of `pts` (the eclipse branch adds the
/// time-dependent response H(t), which is no curve in T).
pub(super) fn curve(w: &WindowFit, axis: usize, temps: &[f64], shift: f64) -> Vec<(f64, f64)> {
    let (a, b) = minmax(temps.iter().copied());
    tgrid(a, b)
        .into_iter()
        .map(|t| (t, w.a[axis].eval(t) + shift))
        .collect()
}

/// The window's eclipse response H at a sample (what the model adds to o^A there).
pub(super) fn transient(m: &TempModel, w: &WindowFit, axis: usize, r: &IntervalRow) -> f64 {
    let (x, s) = m.drive_at(axis, Tt2000(r.t_center));
    let v = w.response(axis, r.t_center, &x, s);
    if v.is_finite() {
        v
    } else {
        0.0
    }
}
