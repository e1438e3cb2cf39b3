//! What the tables stage reads for the temperature model's edges: the eclipses from
//! the L1 ephemeris (`shadow`), and jump times placed to a spin from the spin tone in
//! the L1 field (`offsets::spintone`). The science is in those modules; this is the
//! reading.

use super::{Config, PipelineError};
use crate::calibrate::{calibrate_sample, is_fill};
use crate::l1::{load_span, DayFile};
use crate::offsets::spintone::{locate_step, per_spin_tones, refine_step};
use crate::sensor::mat_vec;
use crate::shadow::{self, Eclipse};
use crate::table::{CalTable, TableEval};
use crate::tempmodel::TempModel;
use crate::time::Tt2000;
use crate::types::{FieldRange, Orbit};
use chrono::NaiveDate;
use std::collections::BTreeMap;

const NS: i64 = 1_000_000_000;

/// The eclipses along the ephemeris of the days that reach [a, b) (a day's margin
/// either side, so an eclipse at the ends is whole), from the L1 `pos_gse`.
pub fn eclipses_in(
    days: &BTreeMap<NaiveDate, DayFile>,
    a: i64,
    b: i64,
    cfg: &Config,
) -> Result<Vec<Eclipse>, PipelineError> {
    const DAY: i64 = 86_400 * NS;
    let d0 = Tt2000(a.saturating_sub(DAY))
        .utc_date()
        .unwrap_or(NaiveDate::MIN);
    let d1 = Tt2000(b.saturating_add(DAY))
        .utc_date()
        .unwrap_or(NaiveDate::MAX);
    let (t, p) = super::plan::read_ephemeris(days, Some((d0, d1)))?;
    shadow::eclipses(&t, &p, &cfg.tempmodel.shadow)
        .map_err(|e| PipelineError::Plan(format!("eclipses from the ephemeris: {e}")))
}

/// Half width of the span read around a jump the model placed between two
/// dynamic-offset intervals, s ...
const PLACE_HALF_S: f64 = 1_800.0;
/// ... and of the span the step is sought in (the model's jump lies between two
/// interval centres, ~900 s apart), s.
const SEARCH_HALF_S: f64 = 1_000.0;

/// A jump placed to a spin: its time, and the span [lo, hi) the spin tone leaves
/// for it (the splits it cannot tell from the best, and a spin on each side).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placed {
    pub t: i64,
    pub span: (i64, i64),
}

/// Each jump of `model` that lies inside an orbit (not at an orbit boundary), moved to
/// the spin boundary where the spin tone of the L1 field steps, when that step is
/// significant (≥ `jump_nsigma`) and points the way of the jump. Returns the placed
/// jumps (sorted); jumps it cannot place are left out.
pub fn place_jumps(
    days: &BTreeMap<NaiveDate, DayFile>,
    prior: &CalTable,
    model: &TempModel,
    orbits: &[Orbit],
    cfg: &Config,
) -> Result<Vec<Placed>, PipelineError> {
    let eval = TableEval::new(prior).map_err(|e| PipelineError::Table {
        context: "jump placement".into(),
        source: e,
    })?;
    let mut out = Vec::new();
    for j in &model.jumps {
        let at_boundary = orbits
            .iter()
            .any(|o| o.start_tt2000_ns == j.t || o.end_tt2000_ns == j.t);
        let Some(o) = orbits
            .iter()
            .find(|o| j.t > o.start_tt2000_ns && j.t < o.end_tt2000_ns)
        else {
            continue;
        };
        if at_boundary {
            continue;
        }
        let half = (PLACE_HALF_S * 1e9) as i64;
        let (a, b) = (
            (j.t - half).max(o.start_tt2000_ns),
            (j.t + half).min(o.end_tt2000_ns),
        );
        let span = load_span(days, Tt2000(a), Tt2000(b), 60.0)?;
        let b_omb: Vec<[f64; 3]> = span
            .epoch
            .iter()
            .zip(&span.b_123)
            .zip(&span.range)
            .map(|((&t, v), &r)| prior_omb_low(&eval, t, v, r).unwrap_or([f64::NAN; 3]))
            .collect();
        let sec = |t: i64| (t - a) as f64 * 1e-9;
        let times: Vec<f64> = span.epoch.iter().map(|&t| sec(t)).collect();
        let sun: Vec<f64> = span.sun_epoch.iter().map(|&t| sec(t)).collect();
        let tones = per_spin_tones(&times, &b_omb, &sun);
        let (s0, s1) = (sec(j.t) - SEARCH_HALF_S, sec(j.t) + SEARCH_HALF_S);
        let Some(step) = locate_step(&tones, s0, s1, 5) else {
            continue;
        };
        // The step in OMB that the fitted jump makes (sensor frame → OMB: the
        // spin-plane block of M⁻¹), to check the direction.
        let dir = eval.at(FieldRange::Low, Tt2000(j.t)).map(|c| {
            let v = mat_vec(&c.minv, [j.d[0], j.d[1], 0.0]);
            [v[0], v[1]]
        });
        let agrees = dir.is_some_and(|v| {
            let n = v[0].hypot(v[1]) * step.d[0].hypot(step.d[1]);
            n > 0.0 && (v[0] * step.d[0] + v[1] * step.d[1]) / n > 0.7
        });
        tracing::debug!(
            "place {}: step at {:+.0} s, d {:?}, significance {:.1}, jump dir {:?}, tones {}",
            Tt2000(j.t),
            step.t_s - sec(j.t),
            step.d,
            step.significance,
            dir,
            tones.len()
        );
        if step.significance >= cfg.tempmodel.jump_nsigma && agrees {
            let ts = refine_step(&times, &b_omb, &sun, &step);
            let mut periods: Vec<f64> = sun.windows(2).map(|w| w[1] - w[0]).collect();
            periods.sort_by(f64::total_cmp);
            let spin = periods.get(periods.len() / 2).copied().unwrap_or(20.0);
            let ns = |x: f64| a + (x * 1e9).round() as i64;
            let (lo, hi) = (step.span_s.0.min(ts) - spin, step.span_s.1.max(ts) + spin);
            out.push(Placed {
                t: ns(ts),
                span: (ns(lo), ns(hi)),
            });
        }
    }
    out.sort_unstable_by_key(|p| p.t);
    Ok(out)
}

/// A low-range, valid sample in OMB with the prior calibration (None otherwise).
fn prior_omb_low(eval: &TableEval, t: i64, b: &[f32; 3], range: u8) -> Option<[f64; 3]> {
    if range != 0 || is_fill(b) {
        return None;
    }
    let c = eval.at(FieldRange::Low, Tt2000(t))?;
    Some(calibrate_sample(&c, b.map(f64::from)))
}

/// Fills each sample's mean spin-axis field `bz` (OMB z with the prior calibration,
/// low-range valid samples of its interval), a day of L1 at a time; a sample without
/// any such sample keeps NaN.
pub fn fill_bz(
    days: &BTreeMap<NaiveDate, DayFile>,
    prior: &CalTable,
    samples: &mut [crate::tempmodel::OffsetSample],
) -> Result<(), PipelineError> {
    let eval = TableEval::new(prior).map_err(|e| PipelineError::Table {
        context: "spin-axis field".into(),
        source: e,
    })?;
    let (Some(t0), Some(t1)) = (
        samples.iter().map(|s| s.t_start.min(s.t)).min(),
        samples.iter().map(|s| s.t_end.max(s.t)).max(),
    ) else {
        return Ok(());
    };
    let mut acc = vec![(0.0f64, 0usize); samples.len()];
    let d0 = Tt2000(t0).utc_date().ok();
    let d1 = Tt2000(t1).utc_date().ok();
    for (d, f) in days {
        if d0.is_some_and(|x| *d < x) || d1.is_some_and(|x| *d > x) {
            continue;
        }
        let (ep, b, r) = crate::l1::read_field(&f.path)?;
        // Prefix sums of the calibrated z of low-range valid samples.
        let mut cum = Vec::with_capacity(ep.len() + 1);
        let mut cnt = Vec::with_capacity(ep.len() + 1);
        let (mut s, mut c) = (0.0, 0usize);
        cum.push(s);
        cnt.push(c);
        for k in 0..ep.len() {
            if let Some(v) = prior_omb_low(&eval, ep[k], &b[k], r[k]) {
                s += v[2];
                c += 1;
            }
            cum.push(s);
            cnt.push(c);
        }
        for (smp, a) in samples.iter().zip(acc.iter_mut()) {
            let (x0, x1) = if smp.t_end > smp.t_start {
                (smp.t_start, smp.t_end)
            } else {
                (smp.t - 1, smp.t + 1)
            };
            let i0 = ep.partition_point(|&x| x < x0);
            let i1 = ep.partition_point(|&x| x < x1);
            if i1 > i0 {
                a.0 += cum[i1] - cum[i0];
                a.1 += cnt[i1] - cnt[i0];
            }
        }
    }
    for (smp, (s, c)) in samples.iter_mut().zip(acc) {
        if c > 0 {
            smp.bz = s / c as f64;
        }
    }
    Ok(())
}
