//! Stages 3–4 for one instrument: the temperature model fitted to the dynamic
//! offsets, mapped to every low-range sample, compressed into the final table.

use super::offsets_stage::orbit_offsets;
use super::plan::OrbitPlan;
use super::{Config, PipelineError};
use crate::io::calstore::{self, StoredTable};
use crate::l1::{load_span, read_epoch_range, read_hk, AuxFilter, DayFile};
use crate::orbit::Orbit;
use crate::products::dynoff::OrbitOffsets;
use crate::provenance::InputRef;
use crate::table::compress::{self, Knot};
use crate::table::{CalRow, CalTable};
use crate::tempmodel::{self, Jump, OffsetSample};
use crate::time::Tt2000;
use crate::types::{FieldRange, Instrument, Spacecraft};
use chrono::NaiveDate;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Debug, Serialize)]
pub struct OrbitTableStats {
    pub orbit: i64,
    pub rows: usize,
    /// Largest |table − o(t)| over the orbit's low-range samples, nT.
    pub max_deviation_nt: f64,
    pub jumps: usize,
    /// Fraction of low-range samples mapped through the eclipse branch.
    pub eclipse_fraction: f64,
}

pub struct TablesRun {
    pub table: StoredTable,
    pub model: tempmodel::TempModel,
    pub knots: Vec<Knot>,
    pub per_orbit: Vec<OrbitTableStats>,
    pub max_deviation_nt: f64,
}

fn jumps_text(j: &[Jump]) -> String {
    let v: Vec<String> = j
        .iter()
        .map(|x| {
            format!(
                "{} orbit {}->{} dO1 {:+.4}±{:.4} dO2 {:+.4}±{:.4} nT",
                Tt2000(x.t),
                x.orbit_before,
                x.orbit_after,
                x.d[0],
                x.sigma[0],
                x.d[1],
                x.sigma[1]
            )
        })
        .collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join("; ")
    }
}

#[allow(clippy::too_many_arguments)]
pub fn run_tables(
    days: &BTreeMap<NaiveDate, DayFile>,
    sc: Spacecraft,
    inst: Instrument,
    out: &Path,
    plan: &OrbitPlan,
    offsets: &[OrbitOffsets],
    prior: &CalTable,
    parents: &[InputRef],
    cfg: &Config,
) -> Result<TablesRun, PipelineError> {
    let ctx = || format!("{sc} {inst} temperature model");
    // The archive's span (all ranges).
    let (mut t_first, mut t_last) = (i64::MAX, i64::MIN);
    for f in days.values() {
        let (e, _) = read_epoch_range(&f.path)?;
        if let (Some(a), Some(b)) = (e.first(), e.last()) {
            t_first = t_first.min(*a);
            t_last = t_last.max(*b);
        }
    }
    // The partial orbits before the first and after the last perigee get their
    // dynamic offsets here, so the model (and its jumps) covers the whole archive.
    let mut all_orbits: Vec<Orbit> = plan.orbits.clone();
    let mut extra: Vec<OrbitOffsets> = Vec::new();
    const MIN_PARTIAL_NS: i64 = 3_600_000_000_000;
    if let (Some(first), Some(last)) = (plan.orbits.first().cloned(), plan.orbits.last().cloned()) {
        let mut parts = Vec::new();
        if first.start_tt2000_ns - t_first > MIN_PARTIAL_NS {
            parts.push(Orbit {
                number: first.number - 1,
                start_tt2000_ns: t_first,
                end_tt2000_ns: first.start_tt2000_ns,
            });
        }
        if t_last - last.end_tt2000_ns > MIN_PARTIAL_NS {
            parts.push(Orbit {
                number: last.number + 1,
                start_tt2000_ns: last.end_tt2000_ns,
                end_tt2000_ns: t_last + 1,
            });
        }
        for o in parts {
            if let Ok(run) = orbit_offsets(days, prior, &o, cfg) {
                extra.push(run.offsets);
                all_orbits.push(o);
            }
        }
    }
    all_orbits.sort_by_key(|o| o.start_tt2000_ns);
    // Candidate jump times inside orbits: steps of the spin period in the sun pulses.
    let mut candidates = Vec::new();
    for o in &all_orbits {
        let span = load_span(
            days,
            Tt2000(o.start_tt2000_ns),
            Tt2000(o.end_tt2000_ns),
            0.0,
        )?;
        let sun: Vec<i64> = span
            .sun_epoch
            .iter()
            .copied()
            .filter(|&t| t >= o.start_tt2000_ns && t < o.end_tt2000_ns)
            .collect();
        candidates.extend(
            tempmodel::spin::spin_period_steps(
                &sun,
                cfg.tempmodel.spin_step_half,
                cfg.tempmodel.spin_step_min_rel,
            )
            .into_iter()
            .filter(|&t| t > o.start_tt2000_ns && t < o.end_tt2000_ns),
        );
    }
    let samples: Vec<OffsetSample> = offsets
        .iter()
        .chain(extra.iter())
        .flat_map(|o| o.rows.iter())
        .map(|r| OffsetSample {
            t: r.t_center,
            orbit: r.orbit,
            o: r.o,
            sigma: r.sigma,
            temp: r.temp_sensor,
            dtdt: r.dtemp_dt,
            good: r.good,
            roi: r.roi,
        })
        .collect();
    // Housekeeping of the whole span, one sample per time.
    let (mut hk_t, mut hk_v) = (Vec::new(), Vec::new());
    let mut epoch = Vec::new();
    for (date, f) in days {
        let (t, v) = read_hk(&f.path)?;
        // As load_span takes them: a neighbour's margin never interleaves a day's own.
        let keep = AuxFilter::new(days, *date, 600_000_000_000);
        for (x, y) in t.into_iter().zip(v) {
            if keep.keep(x) {
                hk_t.push(x);
                hk_v.push(y);
            }
        }
        let (e, r) = read_epoch_range(&f.path)?;
        epoch.extend(
            e.into_iter()
                .zip(r)
                .filter(|(_, r)| *r == 0)
                .map(|(t, _)| t),
        );
    }
    let mut idx: Vec<usize> = (0..hk_t.len()).collect();
    idx.sort_by_key(|&i| hk_t[i]);
    idx.dedup_by_key(|i| hk_t[*i]);
    let hk_t: Vec<i64> = idx.iter().map(|&i| hk_t[i]).collect();
    let hk_v: Vec<f32> = idx.iter().map(|&i| hk_v[i]).collect();
    epoch.sort_unstable();
    epoch.dedup();
    let orbits: Vec<(i64, i64, i64)> = all_orbits
        .iter()
        .map(|o| (o.number, o.start_tt2000_ns, o.end_tt2000_ns))
        .collect();
    let model = tempmodel::fit_with_candidates(
        &samples,
        &hk_t,
        &hk_v,
        &orbits,
        &candidates,
        &cfg.tempmodel,
    )
    .map_err(|e| PipelineError::TempModel {
        context: ctx(),
        source: e,
    })?;
    let [o1, o2] = model.eval(&epoch);
    // Forced breaks: every jump; a branch switch only where o(t) really steps there
    // (the onset and recovery terms make it nearly continuous; a step the tolerance
    // can absorb costs fewer rows than a break's two).
    let jt: Vec<i64> = model.jumps.iter().map(|j| j.t).collect();
    let breaks: Vec<i64> = model
        .breaks()
        .into_iter()
        .filter(|&tb| {
            if jt.contains(&tb) {
                return true;
            }
            let [a, b] = model.eval(&[tb - 1, tb]);
            let step = (a[1] - a[0]).abs().max((b[1] - b[0]).abs());
            step.is_nan() || step > 0.5 * cfg.compress.tolerance_nt
        })
        .collect();
    let c = compress::compress(&epoch, &o1, &o2, &breaks, &cfg.compress).map_err(|e| {
        PipelineError::Compress {
            context: ctx(),
            source: e,
        }
    })?;
    let base = |t: i64| {
        prior
            .row_at(FieldRange::Low, Tt2000(t))
            .or_else(|| prior.rows_of(FieldRange::Low).next())
            .map(|r| r.params)
            .unwrap_or(crate::sensor::CalParams::IDENTITY)
    };
    let mut rows: Vec<CalRow> = c
        .knots
        .iter()
        .map(|k| {
            let mut p = base(k.t);
            p.o[0] = k.o[0];
            p.o[1] = k.o[1];
            CalRow {
                valid_from: Tt2000(k.t),
                range: FieldRange::Low,
                params: p,
            }
        })
        .collect();
    rows.extend(prior.rows_of(FieldRange::High).cloned());
    let parents_text: Vec<String> = parents
        .iter()
        .map(|p| format!("{} sha256:{}", p.path, p.sha256))
        .collect();
    let first = orbits.first().map_or(0, |o| o.0);
    let last = orbits.last().map_or(0, |o| o.0);
    let header = vec![
        ("sc".into(), sc.to_string()),
        ("inst".into(), inst.to_string()),
        ("kind".into(), "final".into()),
        ("offset_interpolation".into(), "linear".into()),
        ("parents".into(), parents_text.join(" ")),
        (
            "method".into(),
            "temperature model: adiabatic (1 degC bins) and eclipse (adaptive bins >= 15 points) branches on 7-orbit windows, jumps normalised, mapped through T_S(t), compressed to connected linear segments".into(),
        ),
        (
            "parameters".into(),
            serde_json::json!({"tempmodel": cfg.tempmodel, "compress": cfg.compress}).to_string(),
        ),
        ("orbits".into(), format!("{first}-{last}")),
        ("jumps".into(), jumps_text(&model.jumps)),
        ("max_deviation_nt".into(), format!("{:.6}", c.max_deviation)),
        (
            "software".into(),
            format!("fgmcal {} {}", env!("CARGO_PKG_VERSION"), env!("FGMCAL_SOURCE_REVISION")),
        ),
    ];
    let (stored, _) = calstore::store(
        &calstore::cal_dir(out, sc, inst),
        sc,
        inst,
        CalTable { header, rows },
    )?;
    // Per-orbit figures: rows starting in the orbit, the deviation at its samples.
    let per_orbit = orbits
        .iter()
        .map(|&(n, a, b)| {
            let i0 = epoch.partition_point(|&t| t < a);
            let i1 = epoch.partition_point(|&t| t < b);
            let ks: Vec<Knot> = c
                .knots
                .iter()
                .copied()
                .filter(|k| k.t >= a && k.t < b)
                .collect();
            let dev = if i1 > i0 {
                compress::max_deviation(&c.knots, &epoch[i0..i1], &o1[i0..i1], &o2[i0..i1])
            } else {
                0.0
            };
            let ecl = if i1 > i0 {
                epoch[i0..i1]
                    .iter()
                    .filter(|&&t| model.is_eclipse(t))
                    .count() as f64
                    / (i1 - i0) as f64
            } else {
                0.0
            };
            OrbitTableStats {
                orbit: n,
                rows: ks.len(),
                max_deviation_nt: dev,
                jumps: model.jumps.iter().filter(|j| j.t >= a && j.t < b).count(),
                eclipse_fraction: ecl,
            }
        })
        .collect();
    Ok(TablesRun {
        table: stored,
        model,
        knots: c.knots,
        per_orbit,
        max_deviation_nt: c.max_deviation,
    })
}
