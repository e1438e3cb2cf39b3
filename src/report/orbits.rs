//! One row per orbit of an instrument, from the products on disk: the dynamic
//! offsets, the final table's blocks (rows, σ, jumps, eclipses) and the flags of the
//! day products. Marks against the documented thresholds (docs/products.md, "Run
//! report").

use super::ReportError;
use crate::io::calstore::TableSet;
use crate::io::dataset::PData;
use crate::pipeline::{summary_of_set, EclipseReport};
use crate::pipeline::{Config, DayOrbitFlags};
use crate::products::dynoff::OrbitOffsets;
use crate::products::Level;
use crate::table::TableEval;
use crate::time::Tt2000;
use crate::types::{FieldRange, Instrument, Spacecraft, TableKind};
use chrono::NaiveDate;
use serde::Serialize;
use std::path::Path;

/// What marks an orbit's row (docs/products.md, "Run report").
#[derive(Clone, Debug, Serialize)]
pub struct Thresholds {
    /// Fewer good intervals than this fraction of the orbit's.
    pub min_good_fraction: f64,
    /// Fewer good intervals than this (`tempmodel.sigma.unverified_min_intervals`).
    pub min_good_intervals: usize,
    /// rms of the good dynamic offsets about the final table above this many times
    /// the median of the instrument's orbits, and above `residual_floor_pt`.
    pub residual_rel: f64,
    pub residual_floor_pt: f64,
    /// Largest 1σ of the final table above this, pT (`calibrate.sigma_flag_nt`).
    pub sigma_pt: f64,
    /// Largest |table − model| above this, pT (the widened compression tolerance).
    pub deviation_pt: f64,
}

impl Thresholds {
    pub fn of(cfg: &Config) -> Thresholds {
        let c = &cfg.compress;
        Thresholds {
            min_good_fraction: 0.5,
            min_good_intervals: cfg.tempmodel.sigma.unverified_min_intervals,
            residual_rel: 2.0,
            residual_floor_pt: 10.0,
            sigma_pt: cfg.calibrate.sigma_flag_nt * 1e3,
            deviation_pt: (c.tolerance_nt + c.sigma.widen_max * c.tolerance_nt) * 1e3 + 0.05,
        }
    }
}

/// An eclipse of the orbit.
#[derive(Clone, Debug, Serialize)]
pub struct EclipseCell {
    pub start_utc: String,
    pub duration_s: f64,
}

/// A jump of the final table inside the orbit.
#[derive(Clone, Debug, Serialize)]
pub struct JumpCell {
    pub utc: String,
    /// |(dO1, dO2)|, pT.
    pub amplitude_pt: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct OrbitRow {
    pub orbit: i64,
    pub start: i64,
    pub end: i64,
    pub intervals: usize,
    pub good: usize,
    /// Rows of the final table in the orbit (None without a final table).
    pub rows: Option<usize>,
    /// rms over both axes of the good low-range dynamic offsets about the final
    /// table, pT.
    pub residual_pt: Option<f64>,
    pub sigma_max_pt: Option<f64>,
    pub deviation_pt: Option<f64>,
    pub eclipses: Vec<EclipseCell>,
    pub jumps: Vec<JumpCell>,
    /// Samples of the day products in the orbit, flagged (any bit), uncertain (bit 12).
    pub samples: usize,
    pub flagged: usize,
    pub uncertain: usize,
    /// Why the row is marked (empty: under every threshold).
    pub marks: Vec<String>,
}

/// The final table's block: its file, span and orbits.
#[derive(Clone, Debug, Serialize)]
pub struct BlockInfo {
    pub first_day: Option<NaiveDate>,
    /// Relative to the output root.
    pub path: String,
    pub version: String,
    pub sha256: String,
    pub start: i64,
    pub end: i64,
    /// The orbits overlapping the block's days (its rows), and those it is fitted on.
    pub own_orbits: Vec<i64>,
    pub fitted_orbits: String,
}

/// One instrument's orbits and blocks.
#[derive(Clone, Debug, Serialize)]
pub struct InstrumentOrbits {
    pub sc: Spacecraft,
    pub inst: Instrument,
    /// The level whose flags are counted: L2 for the survey instrument, else L2pre.
    pub level: Level,
    pub orbits: Vec<OrbitRow>,
    pub blocks: Vec<BlockInfo>,
    pub preliminary: Vec<BlockInfo>,
    /// The in-flight parameters' change from the prior (the final table's headers).
    pub in_flight: Vec<crate::pipeline::ParamChange>,
    pub notes: Vec<String>,
}

/// Collect the rows of (sc, inst) from the tree under `out`.
pub fn collect(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    cfg: &Config,
    record: Option<&super::RunRecord>,
) -> Result<InstrumentOrbits, ReportError> {
    collect_with(out, sc, inst, cfg, record, true)
}

/// [`collect`], with the flags of the day products counted or not (the figures
/// need the blocks only).
pub fn collect_with(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    cfg: &Config,
    record: Option<&super::RunRecord>,
    count_flags: bool,
) -> Result<InstrumentOrbits, ReportError> {
    let (offsets, _) = crate::pipeline::read_offsets(out, sc, inst)?;
    let fin = crate::pipeline::latest_table(out, sc, inst, TableKind::Final)?;
    let pre = crate::pipeline::latest_table(out, sc, inst, TableKind::Preliminary)?;
    let level = if inst == cfg.products.survey_instrument && fin.is_some() {
        Level::L2
    } else {
        Level::L2pre
    };
    let mut notes = Vec::new();
    let mut rows: Vec<OrbitRow> = offsets.iter().map(base_row).collect();
    if let Some(set) = &fin {
        table_columns(set, &offsets, &mut rows, &mut notes);
    } else {
        notes.push("no final table: rows, residual and σ are not given".into());
    }
    if count_flags {
        // The counts the run took of the days it wrote; the others are read.
        let counted: &[DayOrbitFlags] = record
            .and_then(|r| {
                r.report
                    .instruments
                    .iter()
                    .find(|i| i.spacecraft == sc.to_string() && i.instrument == inst.as_str())
            })
            .map_or(&[], |i| i.orbit_flags.as_slice());
        flag_columns(out, (sc, inst), level, counted, &mut rows, &mut notes)?;
    }
    let th = Thresholds::of(cfg);
    let typical = median(rows.iter().filter_map(|r| r.residual_pt).collect());
    for r in &mut rows {
        r.marks = marks(r, &th, typical);
    }
    Ok(InstrumentOrbits {
        sc,
        inst,
        level,
        orbits: rows,
        blocks: fin.as_ref().map(|s| blocks_of(out, s)).unwrap_or_default(),
        preliminary: pre.as_ref().map(|s| blocks_of(out, s)).unwrap_or_default(),
        in_flight: fin
            .as_ref()
            .map(crate::pipeline::in_flight_summary_of_set)
            .unwrap_or_default(),
        notes,
    })
}

fn base_row(o: &OrbitOffsets) -> OrbitRow {
    OrbitRow {
        orbit: o.orbit,
        start: o.orbit_start,
        end: o.orbit_end,
        intervals: o.rows.len(),
        good: o.rows.iter().filter(|r| r.good).count(),
        rows: None,
        residual_pt: None,
        sigma_max_pt: None,
        deviation_pt: None,
        eclipses: Vec::new(),
        jumps: Vec::new(),
        samples: 0,
        flagged: 0,
        uncertain: 0,
        marks: Vec::new(),
    }
}

/// Rows, deviation, residual, σ, eclipses and jumps from the final table's blocks.
fn table_columns(
    set: &TableSet,
    offsets: &[OrbitOffsets],
    rows: &mut [OrbitRow],
    notes: &mut Vec<String>,
) {
    let (_, per_orbit) = summary_of_set(set);
    let assembled = set.assembled();
    let eval = TableEval::new(&assembled).ok();
    if eval.is_none() {
        notes.push("the final table cannot be evaluated: no residual".into());
    }
    let eclipses: Vec<EclipseReport> = set
        .tables
        .iter()
        .filter_map(|t| t.table.header_value("eclipses"))
        .filter_map(|v| serde_json::from_str::<Vec<EclipseReport>>(v).ok())
        .flatten()
        .collect();
    let jumps: Vec<(i64, f64)> = set
        .tables
        .iter()
        .filter_map(|t| t.table.header_value("jumps"))
        .flat_map(parse_jumps)
        .collect();
    for (r, o) in rows.iter_mut().zip(offsets) {
        let inside = |t: i64| t >= r.start && t < r.end;
        if let Some(s) = per_orbit.iter().find(|s| s.orbit == r.orbit) {
            r.rows = Some(s.rows);
            r.deviation_pt = Some(s.max_deviation_nt * 1e3);
        }
        if let Some(e) = &eval {
            let mut ss = 0.0;
            let mut n = 0usize;
            for x in o.rows.iter().filter(|x| x.good && x.range == 0) {
                if let Some(c) = e.at(FieldRange::Low, Tt2000(x.t_center)) {
                    for k in 0..2 {
                        ss += (x.o[k] - c.o[k]).powi(2);
                        n += 1;
                    }
                }
            }
            r.residual_pt = (n > 0).then(|| (ss / n as f64).sqrt() * 1e3);
        }
        let sig = assembled
            .rows_of(FieldRange::Low)
            .filter(|x| inside(x.valid_from.0))
            .filter_map(|x| x.sigma)
            .flat_map(|s| s.into_iter())
            .filter(|s| s.is_finite())
            .fold(f64::NAN, f64::max);
        r.sigma_max_pt = sig.is_finite().then_some(sig * 1e3);
        let mut seen: Vec<i64> = Vec::new();
        for e in eclipses.iter().filter(|e| inside(e.start_tt2000)) {
            // Neighbouring blocks repeat the eclipses of their context.
            if !seen.contains(&e.start_tt2000) {
                seen.push(e.start_tt2000);
                r.eclipses.push(EclipseCell {
                    start_utc: e.start.clone(),
                    duration_s: e.duration_s,
                });
            }
        }
        r.jumps = jumps
            .iter()
            .filter(|j| inside(j.0))
            .map(|&(t, a)| JumpCell {
                utc: Tt2000(t).to_string(),
                amplitude_pt: a,
            })
            .collect();
    }
}

/// The jumps of a `jumps` header line: `<utc> orbit a->b dO1 x±s dO2 y±s nT; …`.
pub fn parse_jumps(v: &str) -> Vec<(i64, f64)> {
    if v == "none" {
        return Vec::new();
    }
    v.split("; ")
        .filter_map(|j| {
            let w: Vec<&str> = j.split_whitespace().collect();
            let t = Tt2000::parse_utc(w.first()?).ok()?.0;
            let val = |key: &str| -> Option<f64> {
                let i = w.iter().position(|x| *x == key)?;
                w.get(i + 1)?.split('±').next()?.parse().ok()
            };
            let (a, b) = (val("dO1")?, val("dO2")?);
            Some((t, a.hypot(b) * 1e3))
        })
        .collect()
}

/// Samples, flagged and uncertain per orbit from the NetCDF day products of `level`.
fn flag_columns(
    out: &Path,
    (sc, inst): (Spacecraft, Instrument),
    level: Level,
    counted: &[DayOrbitFlags],
    rows: &mut [OrbitRow],
    notes: &mut Vec<String>,
) -> Result<(), ReportError> {
    let dir_inst = if level == Level::L2 {
        "fgm".to_string()
    } else {
        inst.to_string()
    };
    let files = crate::plot::data::product_files(out, sc, &dir_inst, level);
    if files.is_empty() {
        notes.push(format!(
            "no NetCDF {} products: flags not counted",
            level.as_str()
        ));
        return Ok(());
    }
    let flag_name = format!("{sc}_{dir_inst}_flag_srvy_{}", level.as_str());
    for (date, path) in &files {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let known = counted.iter().find(|c| {
            c.level == level.as_str()
                && c.date == *date
                && name.as_ref().is_some_and(|n| c.files.contains(n))
        });
        if let Some(c) = known {
            for f in &c.orbits {
                if let Some(r) = rows.iter_mut().find(|r| r.orbit == f.orbit) {
                    r.samples += f.samples;
                    r.flagged += f.flagged;
                    r.uncertain += f.uncertain;
                }
            }
            continue;
        }
        let (epoch, flag) = read_flags(path, &flag_name)?;
        for (t, f) in epoch.iter().zip(&flag) {
            let k = rows.partition_point(|r| r.end <= *t);
            if let Some(r) = rows.get_mut(k).filter(|r| r.start <= *t) {
                r.samples += 1;
                r.flagged += usize::from(*f != 0);
                r.uncertain += usize::from(f & crate::calibrate::flag::UNCERTAIN != 0);
            }
        }
    }
    Ok(())
}

fn read_flags(path: &Path, flag_name: &str) -> Result<(Vec<i64>, Vec<u32>), ReportError> {
    let p = crate::io::dataset::read_nc_vars(path, &|v| v == "Epoch" || v == flag_name)?;
    let bad = |v: &str| {
        ReportError::Product(format!(
            "{}: variable {v} missing or mistyped (a product of another version? run `fgmcal reprocess` again)",
            path.display()
        ))
    };
    let epoch = match p.var("Epoch").map(|v| &v.data) {
        Some(PData::Tt2000(x)) | Some(PData::I64(x)) => x.clone(),
        _ => return Err(bad("Epoch")),
    };
    let flag = match p.var(flag_name).map(|v| &v.data) {
        Some(PData::U32(x)) if x.len() == epoch.len() => x.clone(),
        _ => return Err(bad(flag_name)),
    };
    Ok((epoch, flag))
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    let n = v.len();
    (n > 0).then(|| 0.5 * (v[(n - 1) / 2] + v[n / 2]))
}

fn marks(r: &OrbitRow, th: &Thresholds, typical_residual: Option<f64>) -> Vec<String> {
    let mut m = Vec::new();
    let frac = r.good as f64 / r.intervals.max(1) as f64;
    if r.good < th.min_good_intervals {
        m.push(format!(
            "{} good intervals (fewer than {})",
            r.good, th.min_good_intervals
        ));
    } else if frac < th.min_good_fraction {
        m.push(format!(
            "{:.0} % of intervals good (under {:.0} %)",
            100.0 * frac,
            100.0 * th.min_good_fraction
        ));
    }
    let limit = typical_residual.map_or(th.residual_floor_pt, |t| {
        (th.residual_rel * t).max(th.residual_floor_pt)
    });
    if let Some(x) = r.residual_pt.filter(|&x| x > limit) {
        m.push(format!(
            "residual {x:.1} pT (over {limit:.1} pT: {:.0} × the median orbit's)",
            th.residual_rel
        ));
    }
    if let Some(x) = r.sigma_max_pt.filter(|&x| x > th.sigma_pt) {
        m.push(format!("σ {x:.1} pT (over {:.0} pT)", th.sigma_pt));
    }
    if let Some(x) = r.deviation_pt.filter(|&x| x > th.deviation_pt) {
        m.push(format!(
            "table off its model by {x:.1} pT (over {:.1} pT)",
            th.deviation_pt
        ));
    }
    if r.uncertain > 0 {
        m.push(format!(
            "{} samples flagged uncertain (bit 12)",
            r.uncertain
        ));
    }
    m
}

/// The blocks of a table set, in time order.
fn blocks_of(out: &Path, set: &TableSet) -> Vec<BlockInfo> {
    set.tables
        .iter()
        .map(|t| {
            let (start, end) = t.range();
            let own = t
                .table
                .header_value(crate::pipeline::ORBIT_STATS_KEY)
                .and_then(|v| serde_json::from_str::<Vec<serde_json::Value>>(v).ok())
                .map(|v| v.iter().filter_map(|o| o["orbit"].as_i64()).collect())
                // A table without the line: every orbit of the set.
                .unwrap_or_else(|| summary_of_set(set).1.iter().map(|o| o.orbit).collect());
            BlockInfo {
                first_day: t.block,
                path: t
                    .path
                    .strip_prefix(out)
                    .unwrap_or(&t.path)
                    .display()
                    .to_string(),
                version: t.version.to_string(),
                sha256: t.sha256.clone(),
                start,
                end,
                own_orbits: own,
                fitted_orbits: t.table.header_value("orbits").unwrap_or("").to_string(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jumps_line_parses_to_amplitudes() {
        let v = "2016-07-02T17:57:14.124373360Z orbit 479->480 dO1 -0.0300±0.0015 dO2 +0.0400±0.0015 nT; 2016-07-03T23:25:01.941406250Z orbit 481->481 dO1 -0.1840±0.0025 dO2 +0.0480±0.0026 nT";
        let j = parse_jumps(v);
        assert_eq!(j.len(), 2);
        assert!((j[0].1 - 50.0).abs() < 1e-9, "{j:?}");
        assert!((j[1].1 - 190.158).abs() < 1e-2, "{j:?}");
        assert!(j[0].0 < j[1].0);
        assert!(parse_jumps("none").is_empty());
    }
}
