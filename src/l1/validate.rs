//! The value rules of a day (contract §3): lengths, times, field, temperatures,
//! ephemeris and attitude, sun pulses. Every violation is collected.

use super::decoded::{Ctx, Part};
use super::error::{L1Error, L1Rule, L1Warning, WarnRule};
use super::{L1Day, B123_FILL};
use crate::schema::{self, FileSchema};
use crate::time::Tt2000;
use std::path::Path;

/// Check the value rules of a day (also used on in-memory days, e.g. from the simulator).
/// Returns the warnings and the number of filled `b_123` samples.
pub fn validate_day(file: &Path, day: &L1Day) -> Result<(Vec<L1Warning>, usize), Vec<L1Error>> {
    validate(file, day, Part::All)
}

pub(super) fn validate(
    file: &Path,
    day: &L1Day,
    part: Part,
) -> Result<(Vec<L1Warning>, usize), Vec<L1Error>> {
    let field = part == Part::All;
    let schema = schema::l1();
    let mut cx = Ctx::new(file);
    let fill_thr = schema.limit("fill_threshold");
    let Some(bounds) = day_bounds(&mut cx, day) else {
        return Err(cx.errors);
    };
    let margin = (schema.limit("aux_margin_s") * 1e9) as i64;
    check_lengths(&mut cx, day, field);
    for (name, t) in [
        ("epoch", &day.epoch),
        ("hk_epoch", &day.hk_epoch),
        ("sun_epoch", &day.sun_epoch),
        ("state_epoch", &day.state_epoch),
    ] {
        if field || name != "epoch" {
            check_times(&mut cx, day, name, t, bounds, margin);
        }
    }
    if field && day.epoch.is_empty() {
        cx.warn(
            "epoch",
            WarnRule::NoSamples,
            "the file holds no field samples",
        );
    }
    let n_fill = check_field(&mut cx, day, fill_thr);
    check_temperatures(&mut cx, day, schema, fill_thr);
    check_position(&mut cx, day, schema, fill_thr);
    check_spin_axis(&mut cx, day, schema, fill_thr);
    check_sun_pulses(&mut cx, &day.sun_epoch, schema);
    if cx.errors.is_empty() {
        Ok((cx.warnings, n_fill))
    } else {
        Err(cx.errors)
    }
}

/// The day's [start, end) in TT2000 ns; None (reported) for a date outside the time table.
fn day_bounds(cx: &mut Ctx, day: &L1Day) -> Option<(i64, i64)> {
    match (
        Tt2000::from_date(day.date),
        day.date.succ_opt().map(Tt2000::from_date),
    ) {
        (Ok(a), Some(Ok(b))) => Some((a.0, b.0)),
        _ => {
            cx.err(
                "epoch",
                L1Rule::OutsideDay,
                format!("date {} is outside the time table", day.date),
            );
            None
        }
    }
}

/// Lengths of companion series.
fn check_lengths(cx: &mut Ctx, day: &L1Day, field: bool) {
    let (n, nh, ns) = (day.epoch.len(), day.hk_epoch.len(), day.state_epoch.len());
    let checks = [
        (
            field && (day.b_123.len() != n || day.range.len() != n),
            "b_123",
            "b_123, range and epoch differ in length",
        ),
        (
            day.temp_sensor.len() != nh || day.temp_electronics.len() != nh,
            "temp_sensor",
            "hk series differ in length",
        ),
        (
            day.pos_gse.len() != ns || day.spin_axis_gse.len() != ns,
            "pos_gse",
            "state series differ in length",
        ),
    ];
    for (differ, var, what) in checks {
        if differ {
            cx.err(var, L1Rule::VariableDims, what);
        }
    }
}

/// One time series: no fill, strictly increasing; the field inside its day, an
/// aux series within the margins and covering the field samples.
fn check_times(
    cx: &mut Ctx,
    day: &L1Day,
    name: &str,
    t: &[i64],
    (day0, day1): (i64, i64),
    margin: i64,
) {
    let int_fill = i64::MIN;
    if let Some(i) = t.iter().position(|&x| x == int_fill) {
        cx.err(name, L1Rule::FillValue, format!("fill value at index {i}"));
        return;
    }
    if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
        let what = if t[i + 1] == t[i] {
            "duplicate"
        } else {
            "decreasing"
        };
        cx.err(
            name,
            L1Rule::NotIncreasing,
            format!(
                "{what} time at index {}: {} after {}",
                i + 1,
                Tt2000(t[i + 1]),
                Tt2000(t[i])
            ),
        );
        return;
    }
    if name == "epoch" {
        if let Some(i) = t.iter().position(|&x| x < day0 || x >= day1) {
            cx.err(
                name,
                L1Rule::OutsideDay,
                format!("sample {i} at {} is outside {}", Tt2000(t[i]), day.date),
            );
        }
        return;
    }
    if t.is_empty() {
        cx.err(name, L1Rule::EmptySeries, "no samples");
        return;
    }
    let beyond = t
        .iter()
        .filter(|&&x| x < day0 - margin || x >= day1 + margin)
        .count();
    // Time tags of another day: nothing of the series is usable for this day.
    if beyond == t.len() {
        cx.err(
            name,
            L1Rule::OutsideDay,
            format!(
                "all {} samples ({} to {}) lie more than 10 min outside {}",
                t.len(),
                Tt2000(t[0]),
                Tt2000(t[t.len() - 1]),
                day.date
            ),
        );
        return;
    }
    if beyond > 0 {
        cx.warn(
            name,
            WarnRule::AuxBeyondMargin,
            format!("{beyond} samples more than 10 min outside the day are ignored"),
        );
    }
    if let (Some(&e0), Some(&e1)) = (day.epoch.first(), day.epoch.last()) {
        if t[0] > e0 || *t.last().unwrap_or(&0) < e1 {
            cx.warn(
                name,
                WarnRule::AuxCoverage,
                format!(
                    "covers {} to {}, the samples run {} to {}; samples outside are flagged",
                    Tt2000(t[0]),
                    Tt2000(*t.last().unwrap_or(&0)),
                    Tt2000(e0),
                    Tt2000(e1)
                ),
            );
        }
    }
}

/// Field: NaN is an error, the fill value marks an invalid sample; range codes 0/1.
/// Returns the number of filled samples.
fn check_field(cx: &mut Ctx, day: &L1Day, fill_thr: f64) -> usize {
    let mut n_fill = 0;
    for (i, b) in day.b_123.iter().enumerate() {
        if let Some(x) = b.iter().find(|x| !x.is_finite()) {
            cx.err(
                "b_123",
                L1Rule::NotANumber,
                format!("{x} at sample {i} (use the fill value -1e31)"),
            );
            break;
        }
        if b.iter().any(|&x| (x as f64) <= fill_thr) {
            n_fill += 1;
        }
    }
    if n_fill > 0 {
        cx.warn(
            "b_123",
            WarnRule::FilledSamples,
            format!("{n_fill} samples carry the fill value {B123_FILL:e}; they are flagged"),
        );
    }
    if let Some(i) = day.range.iter().position(|&r| r > 1) {
        cx.err(
            "range",
            L1Rule::RangeCode,
            format!("value {} at sample {i}", day.range[i]),
        );
    }
    n_fill
}

/// Temperatures: finite, no fill, within the limits; a stuck reading is a warning.
fn check_temperatures(cx: &mut Ctx, day: &L1Day, schema: &FileSchema, fill_thr: f64) {
    let (tmin, tmax) = (
        schema.limit("temperature_min_degC"),
        schema.limit("temperature_max_degC"),
    );
    for (name, v) in [
        ("temp_sensor", &day.temp_sensor),
        ("temp_electronics", &day.temp_electronics),
    ] {
        check_floats(
            cx,
            name,
            v.iter().map(|&x| x as f64),
            fill_thr,
            tmin,
            tmax,
            "degC",
        );
        if v.len() == day.hk_epoch.len() {
            check_stuck(cx, name, &day.hk_epoch, v, schema.limit("stuck_run_s"));
        }
    }
}

/// Ephemeris: finite, no fill, |r| within the position limits.
fn check_position(cx: &mut Ctx, day: &L1Day, schema: &FileSchema, fill_thr: f64) {
    let (rmin, rmax) = (
        schema.limit("position_min_km"),
        schema.limit("position_max_km"),
    );
    check_floats(
        cx,
        "pos_gse",
        day.pos_gse.iter().flat_map(|p| p.iter().copied()),
        fill_thr,
        f64::NEG_INFINITY,
        f64::INFINITY,
        "km",
    );
    if let Some((i, r)) = first_bad_norm(&day.pos_gse, |r| !(rmin..=rmax).contains(&r)) {
        cx.err(
            "pos_gse",
            L1Rule::OutOfBounds,
            format!("|r| = {r:.1} km at index {i}, outside [{rmin}, {rmax}] km"),
        );
    }
}

/// The first vector of `v` with a finite norm that `bad` rejects: its index and norm.
fn first_bad_norm(v: &[[f64; 3]], bad: impl Fn(f64) -> bool) -> Option<(usize, f64)> {
    v.iter()
        .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
        .enumerate()
        .find(|&(_, n)| n.is_finite() && bad(n))
}

/// Attitude: finite, no fill, a unit vector within the tolerance.
fn check_spin_axis(cx: &mut Ctx, day: &L1Day, schema: &FileSchema, fill_thr: f64) {
    check_floats(
        cx,
        "spin_axis_gse",
        day.spin_axis_gse.iter().flat_map(|p| p.iter().copied()),
        fill_thr,
        f64::NEG_INFINITY,
        f64::INFINITY,
        "",
    );
    let tol = schema.limit("unit_vector_tolerance");
    if let Some((i, n)) = first_bad_norm(&day.spin_axis_gse, |n| (n - 1.0).abs() > tol) {
        cx.err(
            "spin_axis_gse",
            L1Rule::SpinAxisNotUnit,
            format!("|axis| = {n:.6} at index {i}"),
        );
    }
}

fn check_floats(
    cx: &mut Ctx,
    name: &str,
    values: impl Iterator<Item = f64>,
    fill_thr: f64,
    lo: f64,
    hi: f64,
    unit: &str,
) {
    for (i, x) in values.enumerate() {
        if !x.is_finite() {
            cx.err(name, L1Rule::NotANumber, format!("{x} at element {i}"));
            return;
        }
        if x <= fill_thr {
            cx.err(
                name,
                L1Rule::FillValue,
                format!("fill value {x:e} at element {i}"),
            );
            return;
        }
        if !(lo..=hi).contains(&x) {
            cx.err(
                name,
                L1Rule::OutOfBounds,
                format!("{x} {unit} at element {i}, outside [{lo}, {hi}]"),
            );
            return;
        }
    }
}

/// A pulse gap of at least this many spins is a gap, not a count of missing pulses:
/// over many spins the spacing drifts off a whole number of periods.
const LONG_GAP_SPINS: f64 = 10.0;

/// A quantised, noisy temperature that keeps one value for hours is a stuck
/// reading: usable, but the temperature model sees no variation there.
fn check_stuck(cx: &mut Ctx, name: &str, t: &[i64], v: &[f32], max_run_s: f64) {
    // Times may hold fill values or be unsorted here (reported elsewhere): no overflow.
    let span = |a: usize, b: usize| t[b].saturating_sub(t[a]);
    let (mut start, mut longest) = (0usize, (0usize, 0usize));
    for i in 1..=v.len() {
        if i == v.len() || v[i] != v[start] {
            if span(start, i - 1) > span(longest.0, longest.1) {
                longest = (start, i - 1);
            }
            start = i;
        }
    }
    if v.is_empty() {
        return;
    }
    let run_s = span(longest.0, longest.1) as f64 * 1e-9;
    if run_s >= max_run_s {
        cx.warn(
            name,
            WarnRule::StuckValues,
            format!(
                "{} degC without change for {:.1} h from {} (a stuck sensor reading?)",
                v[longest.0],
                run_s / 3600.0,
                Tt2000(t[longest.0])
            ),
        );
    }
}

/// Spacings must be one spin of the local spin period (the median of the seven
/// spacings around, as the spin phase uses it), so that a spin-rate step within
/// the period limits is accepted; a spacing of k local spins (k ≥ 2) is k−1
/// missing pulses, and a gap longer than `LONG_GAP_SPINS` is a gap in the pulses
/// whatever its length (its phase is never used).
fn check_sun_pulses(cx: &mut Ctx, t: &[i64], schema: &FileSchema) {
    if t.len() < 3 || t.windows(2).any(|w| w[1] <= w[0]) {
        if t.len() < 3 && !t.is_empty() {
            cx.err(
                "sun_epoch",
                L1Rule::SunPulseSpacing,
                format!("only {} sun pulses", t.len()),
            );
        }
        return;
    }
    let raw: Vec<f64> = t
        .windows(2)
        .map(|w| (w[1] as i128 - w[0] as i128) as f64 * 1e-9)
        .collect();
    let (pmin, pmax) = (
        schema.limit("spin_period_min_s"),
        schema.limit("spin_period_max_s"),
    );
    let tol = schema.limit("missing_pulse_tolerance");
    // The local period: median of the spacings around that are one spin long by
    // the period limits (missing pulses and long gaps left out).
    let single: Vec<(usize, f64)> = raw
        .iter()
        .copied()
        .enumerate()
        .filter(|&(_, s)| s >= pmin * (1.0 - tol) && s <= pmax * (1.0 + tol))
        .collect();
    if single.len() * 2 < raw.len() {
        let mut d = raw.clone();
        d.sort_by(|a, b| a.total_cmp(b));
        let med = d[d.len() / 2];
        cx.err(
            "sun_epoch",
            L1Rule::SunPulseSpacing,
            format!(
                "median spacing {med:.3} s, outside [{pmin}, {pmax}] s of the nominal 20 s spin"
            ),
        );
        return;
    }
    let local = |i: usize| -> f64 {
        let k = single.partition_point(|&(j, _)| j < i);
        let lo = k.saturating_sub(3);
        let hi = (k + 4).min(single.len());
        let mut w: Vec<f64> = single[lo..hi].iter().map(|&(_, s)| s).collect();
        w.sort_by(|a, b| a.total_cmp(b));
        w[w.len() / 2]
    };
    let mut missing = 0usize;
    for (i, &s) in raw.iter().enumerate() {
        let p = local(i);
        if !(pmin..=pmax).contains(&p) {
            cx.err(
                "sun_epoch",
                L1Rule::SunPulseSpacing,
                format!(
                    "spin period {p:.3} s around pulse {i} at {}, outside [{pmin}, {pmax}] s of the nominal 20 s spin",
                    Tt2000(t[i])
                ),
            );
            return;
        }
        if (s - p).abs() <= tol * p {
            continue;
        }
        let k = (s / p).round();
        if k >= LONG_GAP_SPINS || (k >= 2.0 && (s - k * p).abs() <= tol * p) {
            missing += k as usize - 1;
            continue;
        }
        cx.err(
            "sun_epoch",
            L1Rule::SunPulseSpacing,
            format!(
                "spacing {s:.3} s after pulse {i} at {} (local spin period {p:.3} s)",
                Tt2000(t[i])
            ),
        );
        return;
    }
    if missing > 0 {
        cx.warn(
            "sun_epoch",
            WarnRule::MissingSunPulses,
            format!(
                "{missing} sun pulses missing; the spin phase there is interpolated and flagged"
            ),
        );
    }
}
