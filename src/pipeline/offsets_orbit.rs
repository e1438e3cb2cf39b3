//! Stage 1: dynamic spin-plane offsets of one orbit of one instrument.

use super::spincal_orbit::OrbitInFlight;
use super::{Config, PipelineError};
use crate::calibrate::{calibrate_sample, is_fill};
use crate::l1::{load_span_cached, DayCache, DayFile, L1Span};
use crate::offsets::{self, RejectReason};
use crate::orbit::{self, Orbit};
use crate::products::dynoff::{IntervalRow, OrbitOffsets};
use crate::table::{CalTable, TableEval};
use crate::tempmodel::thermal;
use crate::time::Tt2000;
use crate::types::FieldRange;
use chrono::NaiveDate;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Rejection reason codes of the dynamic-offset product (0 = accepted).
pub const REASON_CODES: &[(u8, &str)] = &[
    (1, "data_gap"),
    (2, "range_change"),
    (3, "wrong_range"),
    (4, "too_many_invalid"),
    (5, "spin_period_off_nominal"),
    (6, "too_short"),
    (7, "too_few_spins"),
    (8, "weak_spin_plane_field"),
    (9, "not_converged"),
    (10, "degenerate_geometry"),
    (11, "insufficient_spectrum"),
    (12, "sigma_too_large"),
    (13, "no_temperature"),
    (14, "no_calibration"),
    (15, "spin_line_not_offset"),
];

pub fn reason_code(r: &RejectReason) -> u8 {
    match r {
        RejectReason::DataGap { .. } => 1,
        RejectReason::RangeChange => 2,
        RejectReason::WrongRange { .. } => 3,
        RejectReason::TooManyInvalid { .. } => 4,
        RejectReason::SpinPeriodOffNominal { .. } => 5,
        RejectReason::TooShort { .. } => 6,
        RejectReason::TooFewSpins { .. } => 7,
        RejectReason::WeakSpinPlaneField { .. } => 8,
        RejectReason::NotConverged { .. } => 9,
        RejectReason::DegenerateGeometry => 10,
        RejectReason::InsufficientSpectrum => 11,
        RejectReason::SigmaTooLarge { .. } => 12,
        RejectReason::SpinLineNotOffset { .. } => 15,
    }
}

pub fn reason_name(code: u8) -> &'static str {
    REASON_CODES
        .iter()
        .find(|(c, _)| *c == code)
        .map_or("none", |(_, n)| n)
}

/// The `reason_codes` attribute text.
pub fn reason_codes_text() -> String {
    REASON_CODES
        .iter()
        .map(|(c, n)| format!("{c}={n}"))
        .collect::<Vec<_>>()
        .join(";")
}

/// What the stage read, for provenance.
pub struct OrbitOffsetsRun {
    pub offsets: OrbitOffsets,
    pub sources: Vec<PathBuf>,
    /// The orbit's in-flight parameters (docs/spin-harmonics.md).
    pub in_flight: OrbitInFlight,
}

/// Estimate the dynamic offsets of every interval of `orbit`; whole L1 days come
/// from `cache` where it holds them.
pub fn orbit_offsets(
    days: &BTreeMap<NaiveDate, DayFile>,
    prior: &CalTable,
    orbit: &Orbit,
    cfg: &Config,
    cache: Option<&DayCache>,
) -> Result<OrbitOffsetsRun, PipelineError> {
    let ctx = || format!("orbit {}", orbit.number);
    let span = load_span_cached(
        days,
        Tt2000(orbit.start_tt2000_ns),
        Tt2000(orbit.end_tt2000_ns),
        600.0,
        cache,
    )?;
    let (Some(sc), Some(inst)) = (span.spacecraft, span.instrument) else {
        return Err(PipelineError::Plan(format!("{}: no L1 data", ctx())));
    };
    let eval = TableEval::new(prior).map_err(|e| PipelineError::Table {
        context: ctx(),
        source: e,
    })?;
    // Spin-plane field in OMB with the prior calibration; NaN where unusable.
    let b_omb = calibrate_span(&span, &eval);
    let t0 = orbit.start_tt2000_ns;
    let times = offsets::tt2000_to_seconds(&span.epoch, t0);
    let valid: Vec<bool> = b_omb.iter().map(|b| b[0].is_finite()).collect();
    let sun = offsets::tt2000_to_seconds(&span.sun_epoch, t0);
    let off_err = |e| PipelineError::Offsets {
        context: ctx(),
        source: e,
    };
    let intervals = offsets::make_intervals(&times, &valid, &span.range, &sun, &cfg.intervals)
        .map_err(off_err)?;
    let therm = thermal::smooth(&span.hk_epoch, &span.temp_sensor, &cfg.tempmodel.thermal)
        .map_err(|e| PipelineError::Thermal {
            context: ctx(),
            source: e,
        })?;
    let to_ns = |s: f64| t0 + (s * 1e9).round() as i64;
    let centres: Vec<i64> = intervals.iter().map(|iv| to_ns(iv.centre_s)).collect();
    let info = orbit::orbit_info(
        &centres,
        &span.state_epoch,
        &span.pos_gse,
        std::slice::from_ref(orbit),
        &cfg.orbit,
    )
    .map_err(|e| PipelineError::Orbit {
        context: ctx(),
        source: e,
    })?;
    // The intervals, with their spin harmonics measured with the prior.
    let mut rows = Vec::with_capacity(intervals.len());
    for (k, iv) in intervals.iter().enumerate() {
        let (ts, te) = (to_ns(iv.start_s), to_ns(iv.end_s));
        let s = iv.samples.clone();
        let harmonics = match (&iv.reason, cfg.spincal.enabled) {
            (None, true) => offsets::interval_harmonics(
                &times[s.clone()],
                &b_omb[s.clone()],
                &iv.spin_boundaries,
                &cfg.spincal.harmonics,
            )
            .map_err(off_err)?,
            _ => None,
        };
        rows.push(IntervalRow {
            t_center: centres[k],
            t_start: ts,
            t_end: te,
            o: [f64::NAN; 2],
            sigma: [f64::NAN; 2],
            good: false,
            reason: iv.reason.as_ref().map_or(0, reason_code),
            temp_sensor: mean_temp(&therm, ts, te),
            dtemp_dt: therm.dtdt_at(Tt2000(centres[k])),
            orbit: orbit.number,
            roi: info[k].in_roi,
            range: span.range.get(s.start).copied().unwrap_or(0),
            n_samples: s.len() as u32,
            n_spins: iv.n_spins() as u32,
            harmonics,
        });
    }
    // The orbit's in-flight parameters; the offsets are estimated with them.
    let mid = Tt2000(orbit.start_tt2000_ns / 2 + orbit.end_tt2000_ns / 2);
    let in_flight = OrbitInFlight::from_rows(&rows, prior, mid, &cfg.spincal);
    let (eval, b_omb) = match in_flight.calibration(prior) {
        Some(cal) => {
            let e = TableEval::new(&cal).map_err(|e| PipelineError::Table {
                context: ctx(),
                source: e,
            })?;
            let b = calibrate_span(&span, &e);
            (e, b)
        }
        None => (eval, b_omb),
    };
    for (iv, row) in intervals.iter().zip(rows.iter_mut()) {
        if row.reason != 0 {
            continue;
        }
        let s = iv.samples.clone();
        let est = offsets::estimate_interval(
            &times[s.clone()],
            &b_omb[s],
            &iv.spin_boundaries,
            &cfg.estimator,
        )
        .map_err(off_err)?;
        match (&est.reason, &est.fit) {
            (Some(r), _) => row.reason = reason_code(r),
            (None, Some(fit)) => {
                let r = FieldRange::from_code(row.range).unwrap_or(FieldRange::Low);
                match eval.row_params(r, Tt2000(row.t_center)) {
                    Some(p) => {
                        let so = offsets::to_sensor_offsets(fit, &p.matrix(), p.o[0], p.o[1])
                            .map_err(off_err)?;
                        row.o = [so.o1_nt, so.o2_nt];
                        row.sigma = [so.sigma_o1_nt, so.sigma_o2_nt];
                        row.good = true;
                    }
                    None => row.reason = 14,
                }
            }
            (None, None) => row.reason = 9,
        }
        if row.good && !(row.temp_sensor.is_finite() && row.dtemp_dt.is_finite()) {
            row.good = false;
            row.reason = 13;
        }
    }
    Ok(OrbitOffsetsRun {
        offsets: OrbitOffsets {
            spacecraft: sc,
            instrument: inst,
            orbit: orbit.number,
            orbit_start: orbit.start_tt2000_ns,
            orbit_end: orbit.end_tt2000_ns,
            reason_codes: reason_codes_text(),
            provenance: String::new(),
            rows,
            low_runs: Some(crate::table::coverage::sample_runs(
                &span.epoch,
                &span.range,
                0,
            )),
        },
        sources: span.sources,
        in_flight,
    })
}

/// Every sample of `span` in OMB with `eval`'s calibration; NaN where unusable.
fn calibrate_span(span: &L1Span, eval: &TableEval) -> Vec<[f64; 3]> {
    span.epoch
        .iter()
        .zip(&span.b_123)
        .zip(&span.range)
        .map(|((&t, b), &r)| {
            let range = FieldRange::from_code(r).unwrap_or(FieldRange::High);
            match eval.at(range, Tt2000(t)) {
                Some(c) if !is_fill(b) => calibrate_sample(&c, b.map(f64::from)),
                _ => [f64::NAN; 3],
            }
        })
        .collect()
}

/// Mean smoothed T_S over [t0, t1): the housekeeping points inside, or the value
/// at the centre where there are none.
fn mean_temp(th: &thermal::Smoothed, t0: i64, t1: i64) -> f64 {
    let a = th.t.partition_point(|&t| t < t0);
    let b = th.t.partition_point(|&t| t < t1);
    let v: Vec<f64> = th.t_s[a..b]
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    if v.is_empty() {
        th.temp_at(Tt2000(t0 / 2 + t1 / 2))
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}
