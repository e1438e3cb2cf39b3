//! The files of an instrument written once per run: the prior calibration and the
//! truth events.

use super::config::SimError;
use super::context::Run;
use super::events::{
    self, ActiveEvent, Interval, JumpEvent, ManoeuvreEvent, PerigeeEvent, SimParameters,
    TruthEvents,
};
use super::geo;
use super::inst_plan::InstPlan;
use super::orbit;
use super::sc_plan::ScPlan;
use super::thermal::Shade;
use super::truth;
use super::VERSION;
use crate::io::{atomic, calcsv};
use crate::table::{CalRow, CalTable};
use crate::time::Tt2000;
use crate::types::{FieldRange, Instrument, Spacecraft};
use std::path::{Path, PathBuf};

pub(super) fn prior_path(root: &Path, sc: Spacecraft, inst: Instrument) -> PathBuf {
    root.join(sc.to_string())
        .join(inst.as_str())
        .join("cal")
        .join(format!("{sc}_{inst}_prior_cal_v{VERSION}.csv"))
}

pub(super) fn write_inst_files(
    run: &Run,
    p: &ScPlan,
    ip: &InstPlan,
    jump_range: &[u8],
) -> Result<(PathBuf, PathBuf), SimError> {
    let m = &ip.model;
    let (sc, inst) = (p.sc, m.instrument);
    // Prior calibration.
    let valid_from = Tt2000(run.t_start);
    let table = CalTable {
        header: vec![
            ("sc".into(), sc.to_string()),
            ("inst".into(), inst.to_string()),
            ("version".into(), VERSION.to_string()),
            ("kind".into(), "prior".into()),
            (
                "software".into(),
                format!(
                    "fgmcal simulator {} seed {}",
                    env!("CARGO_PKG_VERSION"),
                    run.cfg.seed
                ),
            ),
        ],
        rows: vec![
            CalRow {
                valid_from,
                range: FieldRange::Low,
                params: m.prior_params(false),
                sigma: None,
            },
            CalRow {
                valid_from,
                range: FieldRange::High,
                params: m.prior_params(true),
                sigma: None,
            },
        ],
    };
    let csv = calcsv::format(&table)?;
    let pp = prior_path(&run.l1_root, sc, inst);
    atomic::write_bytes(&pp, csv.as_bytes())?;
    // Events.
    let (lo, hi) = (run.t_start, run.t_end);
    let overl = |a: i64, b: i64| b > lo && a < hi;
    let ev = TruthEvents {
        schema: events::EVENTS_SCHEMA.into(),
        version: events::EVENTS_VERSION.into(),
        spacecraft: sc.to_string(),
        instrument: inst.to_string(),
        phase: run.cfg.phase.to_string(),
        seed: run.cfg.seed,
        parameters: SimParameters {
            seed: run.cfg.seed,
            phase: run.cfg.phase.to_string(),
            start: run.cfg.start.format("%Y-%m-%d").to_string(),
            days: run.cfg.days,
            rate_slow: run.cfg.rate_slow,
            rate_fast: run.cfg.rate_fast,
            deflate: run.cfg.deflate,
            realism: run.cfg.realism,
            software: format!("fgmcal {}", env!("CARGO_PKG_VERSION")),
            orbit: run.design,
            tetra: orbit::tetra(sc.number()),
            attitude: p.attitude.clone(),
            field: run.field.clone(),
        },
        instrument_model: m.clone(),
        jumps: ip
            .jumps
            .iter()
            .zip(jump_range)
            .map(|(j, &r)| JumpEvent {
                time: Tt2000(j.tt2000).to_string(),
                tt2000: j.tt2000,
                d_o1: j.d_o[0],
                d_o2: j.d_o[1],
                cause: j.cause,
                orbit: j.orbit,
                range: r,
            })
            .collect(),
        eclipses: p
            .eclipses
            .iter()
            .filter(|e| overl(e.0, e.1))
            .map(|e| Interval::new(e.0, e.1))
            .collect(),
        umbrae: match &p.shade {
            Shade::Sharp(v) => v
                .iter()
                .filter(|e| overl(e.0, e.1))
                .map(|e| Some(Interval::new(e.0, e.1)))
                .collect(),
            Shade::Cone(v) => v
                .iter()
                .filter(|e| overl(e.start, e.end))
                .map(|e| e.umbra.map(|u| Interval::new(u.0, u.1)))
                .collect(),
        },
        manoeuvres: p
            .manoeuvres
            .iter()
            .map(|(k, mv)| ManoeuvreEvent {
                interval: Interval::new(mv.start_tt2000, mv.end_tt2000),
                orbit: *k,
                spin_period_step_s: mv.spin_period_step_s,
                axis_change_deg: geo::norm(mv.axis_rotation_rad).to_degrees(),
            })
            .collect(),
        perigees: (p.orbit.orbit_number(lo)..=p.orbit.orbit_number(hi))
            .map(|k| (k, p.orbit.perigee_time(k)))
            .filter(|&(_, t)| t >= lo && t < hi)
            .map(|(k, t)| PerigeeEvent {
                time: Tt2000(t).to_string(),
                tt2000: t,
                orbit: k,
            })
            .collect(),
        active_periods: run
            .actives
            .iter()
            .filter(|a| overl(a.start_tt2000, a.end_tt2000))
            .map(|a| ActiveEvent {
                interval: Interval::new(a.start_tt2000, a.end_tt2000),
                intensity: a.intensity,
            })
            .collect(),
        gaps: ip.gaps.iter().map(|g| Interval::new(g.0, g.1)).collect(),
        roi: p
            .roi
            .iter()
            .filter(|r| overl(r.0, r.1))
            .map(|r| Interval::new(r.0, r.1))
            .collect(),
        missing_pulses: p
            .missing_pulses
            .iter()
            .copied()
            .filter(|&t| t >= lo && t < hi)
            .collect(),
        waves: run
            .waves
            .iter()
            .filter(|w| overl(w.start(), w.end()))
            .copied()
            .collect(),
    };
    let json = serde_json::to_vec_pretty(&ev).map_err(|e| SimError::Invalid(e.to_string()))?;
    let evp = truth::events_path(&run.truth_root, sc, inst);
    atomic::write_bytes(&evp, &json)?;
    Ok((pp, evp))
}
