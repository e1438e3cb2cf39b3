//! What the figures read: the products of one instrument on disk, the L1
//! housekeeping and ephemeris, the refitted temperature models of the final table's
//! blocks and the simulator truth where given.

use super::{PlotError, PlotRequest};
use crate::io::calstore::TableSet;
use crate::l1::{read_epoch_range, read_hk, read_state, DayFile};
use crate::pipeline::{
    fit_blocks, latest_table, plan_orbits, read_offsets, BlockModels, Config, InstrumentJob,
    ModelFit, TablesOptions,
};
use crate::products::dynoff::{IntervalRow, OrbitOffsets};
use crate::table::CalTable;
use crate::table::TableEval;
use crate::tempmodel::{thermal, Smoothed};
use crate::time::Tt2000;
use crate::types::{FieldRange, Instrument, Spacecraft, TableKind};
use chrono::NaiveDate;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One instrument's products and inputs.
pub struct InstData<'a> {
    pub sc: Spacecraft,
    pub inst: Instrument,
    pub days: &'a BTreeMap<NaiveDate, DayFile>,
    /// The parameters the products were made with (from the offsets' provenance).
    pub cfg: Config,
    /// Every orbit's dynamic offsets on disk, by orbit.
    pub offsets: Vec<OrbitOffsets>,
    pub prelim: Option<TableView>,
    pub final_table: Option<TableView>,
    /// L1 housekeeping T_S of the whole archive, sorted, one sample per time.
    pub hk_t: Vec<i64>,
    pub hk_v: Vec<f32>,
    /// T_S smoothed as the pipeline does; its `stretches` are the eclipse branch.
    pub smoothed: Smoothed,
    /// Region-of-interest spans [start, end) from the L1 ephemeris.
    pub roi: Vec<(i64, i64)>,
    pub notes: Vec<String>,
    /// |B| of the L2pre days read so far ([`InstData::day_bmag`]): several figures
    /// of one load read each day once.
    bmag: std::sync::Mutex<BTreeMap<NaiveDate, std::sync::Arc<DayBmag>>>,
}

/// |B| of an L2pre day as min/max per 10-s bin and range: the `week` figure's
/// envelope ([`crate::products::quicklook::BEnvelope`]).
pub type DayBmag = crate::products::quicklook::BEnvelope;

fn day_bmag_of(f: &DayField) -> DayBmag {
    let mut b = DayBmag::of(
        &f.epoch,
        f.b_dmpa.iter().map(|v| v[3]),
        &f.hirange,
        &f.flag,
        // Bit 8: an invalid L1 sample (docs/products.md).
        1 << 8,
    );
    b.table_version = f.table_version.clone();
    b
}

/// Block models borrowed from the run that fitted them, or fitted for the figure.
pub enum Models<'m> {
    Given(&'m BlockModels),
    Fitted(BlockModels),
}

impl std::ops::Deref for Models<'_> {
    type Target = BlockModels;
    fn deref(&self) -> &BlockModels {
        match self {
            Models::Given(m) => m,
            Models::Fitted(m) => m,
        }
    }
}

/// Sort by time and keep one sample per time (days overlap by their margins).
fn sort_dedup<T: Copy>(t: Vec<i64>, v: Vec<T>) -> (Vec<i64>, Vec<T>) {
    let mut idx: Vec<usize> = (0..t.len()).collect();
    idx.sort_by_key(|&i| t[i]);
    idx.dedup_by_key(|i| t[*i]);
    (
        idx.iter().map(|&i| t[i]).collect(),
        idx.iter().map(|&i| v[i]).collect(),
    )
}

impl<'a> InstData<'a> {
    pub fn load(
        req: &PlotRequest<'a>,
        sc: Spacecraft,
        inst: Instrument,
    ) -> Result<Self, PlotError> {
        let days = req
            .archive
            .days
            .get(&(sc, inst))
            .ok_or_else(|| PlotError::NoData(format!("no L1 files for {sc} {inst}")))?;
        let (offsets, _) = read_offsets(req.products, sc, inst)?;
        if offsets.is_empty() {
            return Err(PlotError::NoData(format!(
                "no dynamic-offset products for {sc} {inst} under {}",
                req.products.display()
            )));
        }
        let mut notes = Vec::new();
        let mut cfg = offsets
            .iter()
            .find_map(|o| {
                let v: serde_json::Value = serde_json::from_str(&o.provenance).ok()?;
                serde_json::from_value::<Config>(v.get("parameters")?.clone()).ok()
            })
            .unwrap_or_else(|| {
                notes.push("no parameters in the offsets' provenance: defaults used".into());
                Config::default()
            });
        let prelim =
            latest_table(req.products, sc, inst, TableKind::Preliminary)?.map(TableView::of);
        let final_table =
            latest_table(req.products, sc, inst, TableKind::Final)?.map(TableView::of);
        // The temperature model's parameters and the blocks as the final table records
        // them.
        let recorded = final_table
            .as_ref()
            .and_then(|t| t.table.header_value("parameters"))
            .and_then(|p| serde_json::from_str::<serde_json::Value>(p).ok());
        if let Some(v) = &recorded {
            if let Some(tm) = v
                .get("tempmodel")
                .and_then(|x| serde_json::from_value(x.clone()).ok())
            {
                cfg.tempmodel = tm;
            }
            if let Some(tb) = v
                .get("tables")
                .and_then(|x| serde_json::from_value(x.clone()).ok())
            {
                cfg.tables = tb;
            }
        }
        let (mut ht, mut hv) = (Vec::new(), Vec::new());
        let (mut st, mut sp) = (Vec::new(), Vec::new());
        for f in days.values() {
            let (t, v) = read_hk(&f.path).map_err(crate::pipeline::PipelineError::from)?;
            ht.extend(t);
            hv.extend(v);
            let (t, p) = read_state(&f.path).map_err(crate::pipeline::PipelineError::from)?;
            st.extend(t);
            sp.extend(p);
        }
        let (hk_t, hk_v) = sort_dedup(ht, hv);
        let (st, sp) = sort_dedup(st, sp);
        let smoothed = thermal::smooth(&hk_t, &hk_v, &cfg.tempmodel.thermal).map_err(|e| {
            crate::pipeline::PipelineError::Thermal {
                context: format!("{sc} {inst} housekeeping"),
                source: e,
            }
        })?;
        let inroi = crate::orbit::roi_mask(&crate::orbit::radius_re(&sp), cfg.orbit.roi_min_re);
        let roi = spans(&st, &inroi, 600_000_000_000);
        Ok(InstData {
            sc,
            inst,
            days,
            cfg,
            offsets,
            prelim,
            final_table,
            hk_t,
            hk_v,
            smoothed,
            roi,
            notes,
            bmag: Default::default(),
        })
    }

    /// Take the |B| of the days a run has in memory (its products pass) instead of
    /// reading them.
    pub fn prefill_bmag(&self, days: &BTreeMap<NaiveDate, std::sync::Arc<DayBmag>>) {
        let mut cache = self.bmag.lock().unwrap_or_else(|p| p.into_inner());
        for (d, b) in days {
            cache.insert(*d, b.clone());
        }
    }

    /// |B| of the L2pre day in `path`, read once per load.
    pub fn day_bmag(
        &self,
        date: NaiveDate,
        path: &Path,
    ) -> Result<std::sync::Arc<DayBmag>, PlotError> {
        // Read holding the cache: libnetcdf serialises the reads anyway, and one
        // file open twice at once in a process can crash HDF5 (seen in a vlen fill
        // value conversion, with two figures of one day drawn in parallel).
        let mut cache = self.bmag.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(b) = cache.get(&date) {
            return Ok(b.clone());
        }
        let f = read_field(path, &format!("{}_{}", self.sc, self.inst), "l2pre")?;
        let b = std::sync::Arc::new(day_bmag_of(&f));
        cache.insert(date, b.clone());
        Ok(b)
    }

    /// The orbits on disk, or those of `want` among them (error if none).
    pub fn orbit_numbers(&self, want: Option<&[i64]>) -> Result<Vec<i64>, PlotError> {
        let all: Vec<i64> = self.offsets.iter().map(|o| o.orbit).collect();
        let v: Vec<i64> = match want {
            Some(w) => all.iter().copied().filter(|o| w.contains(o)).collect(),
            None => all,
        };
        if v.is_empty() {
            return Err(PlotError::NoData(format!(
                "{} {}: none of the requested orbits has a dynamic-offset product",
                self.sc, self.inst
            )));
        }
        Ok(v)
    }

    /// [start, end) of the orbits listed (the first start, the last end).
    pub fn span_of(&self, orbits: &[i64]) -> (i64, i64) {
        let mut a = i64::MAX;
        let mut b = i64::MIN;
        for o in self.offsets.iter().filter(|o| orbits.contains(&o.orbit)) {
            a = a.min(o.orbit_start);
            b = b.max(o.orbit_end);
        }
        (a, b)
    }

    /// The interval rows of the listed orbits.
    pub fn rows(&self, orbits: &[i64]) -> impl Iterator<Item = &IntervalRow> {
        let o: Vec<i64> = orbits.to_vec();
        self.offsets
            .iter()
            .filter(move |x| o.contains(&x.orbit))
            .flat_map(|x| x.rows.iter())
    }

    /// Refit the models of the final table's blocks as the tables stage does, and how
    /// far their o(t) lies from the final table on disk (nT; NaN without a final table).
    pub fn fit(
        &self,
        archive: &crate::l1::Archive,
        products: &std::path::Path,
    ) -> Result<(BlockModels, f64), PlotError> {
        let (prior, _) = crate::pipeline::load_prior(archive, self.sc, self.inst)?;
        let plan = plan_orbits(self.days, &self.cfg)?;
        let planned: Vec<i64> = plan.orbits.iter().map(|o| o.number).collect();
        let offs: Vec<OrbitOffsets> = self
            .offsets
            .iter()
            .filter(|o| planned.contains(&o.orbit))
            .cloned()
            .collect();
        let job = InstrumentJob {
            days: self.days,
            ..InstrumentJob::new(archive, self.sc, self.inst, products, &self.cfg)
        };
        let opts = TablesOptions::default();
        let models = fit_blocks(&job, &plan, &offs, &prior, &opts)?;
        let dev = match &self.final_table {
            Some(t) => table_deviation(t, &models, self.days)?,
            None => f64::NAN,
        };
        Ok((models, dev))
    }

    /// The block model the final table was made from at the middle of `orbits` (the
    /// first block's if those orbits have no products).
    pub fn model_for<'m>(
        &self,
        models: &'m BlockModels,
        orbits: &[i64],
    ) -> Result<&'m ModelFit, PlotError> {
        let mid = orbits.get(orbits.len() / 2).copied();
        let (a, b) = self.span_of(&mid.into_iter().collect::<Vec<_>>());
        let t = if a <= b { a / 2 + b / 2 } else { i64::MIN };
        let none = || PlotError::NoData(format!("{} {}: no fitted block", self.sc, self.inst));
        let b = models.block_at(t).ok_or_else(none)?;
        // Between two blocks of a partial set (a run's fitted ones): not this one's.
        let inside = b.start <= t && t < b.end;
        let outside_all = models.0.first().is_some_and(|f| t < f.start)
            || models.0.last().is_some_and(|l| t >= l.end);
        if !inside && !outside_all {
            return Err(none());
        }
        Ok(&b.fit)
    }

    /// The block models of `req` where given (the run that fitted them), else
    /// refitted ([`InstData::fit_with_notes`]); with the figure's notes.
    pub fn models_with_notes<'m>(
        &self,
        req: &PlotRequest<'m>,
    ) -> Result<(Models<'m>, Vec<String>), PlotError> {
        match req.models {
            Some(m) => Ok((Models::Given(m), self.notes.clone())),
            None => {
                let (m, notes) = self.fit_with_notes(req.archive, req.products)?;
                Ok((Models::Fitted(m), notes))
            }
        }
    }

    /// A note when the refitted model is not the one the final table was made from.
    /// [`InstData::fit`] for a figure: the refit and the figure's notes (this
    /// instrument's, plus the check of the refit against the table on disk).
    pub fn fit_with_notes(
        &self,
        archive: &crate::l1::Archive,
        products: &std::path::Path,
    ) -> Result<(BlockModels, Vec<String>), PlotError> {
        let (models, dev) = self.fit(archive, products)?;
        let mut notes = self.notes.clone();
        self.check_fit(dev, &mut notes);
        Ok((models, notes))
    }

    pub fn check_fit(&self, dev: f64, notes: &mut Vec<String>) {
        let tol = self.cfg.compress.tolerance_nt;
        if dev.is_finite() && dev > 1.5 * tol {
            let msg = format!(
                "{} {}: the refitted model lies up to {:.1} pT from the final table (tolerance {:.1} pT): the products may come from other inputs or parameters",
                self.sc,
                self.inst,
                dev * 1e3,
                tol * 1e3
            );
            tracing::warn!("{msg}");
            notes.push(msg);
        }
    }

    /// Table versions for titles: "prelim v1.1.0, final v1.2.0".
    pub fn table_label(&self) -> String {
        let v = |t: &Option<TableView>| {
            t.as_ref()
                .map_or("none".to_string(), |t| format!("v{}", t.version))
        };
        format!(
            "preliminary table {}, final table {}",
            v(&self.prelim),
            v(&self.final_table)
        )
    }
}

/// Largest |final table − model| over the low-range samples, nT (each sample against
/// its block's model).
fn table_deviation(
    t: &TableView,
    models: &BlockModels,
    days: &BTreeMap<NaiveDate, DayFile>,
) -> Result<f64, PlotError> {
    let Ok(eval) = TableEval::new(&t.table) else {
        return Ok(f64::NAN);
    };
    let mut epoch = Vec::new();
    for f in days.values() {
        let (e, r) = read_epoch_range(&f.path).map_err(crate::pipeline::PipelineError::from)?;
        epoch.extend(e.into_iter().zip(r).filter(|x| x.1 == 0).map(|x| x.0));
    }
    epoch.sort_unstable();
    epoch.dedup();
    let [o1, o2] = models.eval(&epoch);
    let mut m: f64 = 0.0;
    for (k, &x) in epoch.iter().enumerate() {
        if let (Some(c), true) = (eval.at(FieldRange::Low, Tt2000(x)), o1[k].is_finite()) {
            m = m.max((c.o[0] - o1[k]).abs()).max((c.o[1] - o2[k]).abs());
        }
    }
    Ok(m)
}

/// Runs of `mask` as [start, end) spans, split at gaps longer than `max_gap`.
pub fn spans(t: &[i64], mask: &[bool], max_gap: i64) -> Vec<(i64, i64)> {
    let mut out = Vec::new();
    let mut cur: Option<(i64, i64)> = None;
    for (k, (&x, &m)) in t.iter().zip(mask).enumerate() {
        let gap = k > 0 && x.saturating_sub(t[k - 1]) > max_gap;
        match (&mut cur, m && !gap) {
            (Some(c), true) => c.1 = x,
            (Some(_), false) => {
                out.extend(cur.take());
                if m {
                    cur = Some((x, x));
                }
            }
            (None, true) => cur = Some((x, x)),
            (None, false) => {}
        }
    }
    out.extend(cur);
    out.retain(|s| s.1 > s.0);
    out
}

/// A table's blocks as one, for the figures: their rows, and their versions.
pub struct TableView {
    pub table: CalTable,
    /// `1.2.0`, or `1.1.0–1.3.0 (14 blocks)` where the blocks' versions differ.
    pub version: String,
    /// The blocks' `in_flight` header entries in time order, each orbit once (a
    /// block whose line does not parse is left out, with a warning).
    pub in_flight: Vec<crate::pipeline::InFlightEntry>,
}

impl TableView {
    pub fn of(set: TableSet) -> TableView {
        let lo = set.tables.iter().map(|t| t.version).min();
        let hi = set.tables.iter().map(|t| t.version).max();
        let version = match (lo, hi) {
            (Some(a), Some(b)) if a == b => a.to_string(),
            (Some(a), Some(b)) => format!("{a}–{b} ({} blocks)", set.tables.len()),
            _ => "none".into(),
        };
        let (in_flight, errors) = crate::pipeline::in_flight_of_set(&set);
        for e in errors {
            tracing::warn!("{e}");
        }
        TableView {
            table: set.assembled(),
            version,
            in_flight,
        }
    }
}

/// The low-range rows of a table as (t, O1, O2).
pub fn low_rows(t: &TableView) -> Vec<(i64, f64, f64)> {
    t.table
        .rows_of(FieldRange::Low)
        .map(|r| (r.valid_from.0, r.params.o[0], r.params.o[1]))
        .collect()
}

/// The simulator's truth directory of (sc, inst), given the simulator output root
/// (holding `truth/`) or `truth/` itself.
pub fn truth_dir(root: &Path, sc: Spacecraft, inst: Instrument) -> PathBuf {
    let base = if root.join("truth").is_dir() {
        root.join("truth")
    } else {
        root.to_path_buf()
    };
    base.join(sc.to_string()).join(inst.as_str())
}

/// The truth file of one day, if present.
pub fn truth_day(
    root: &Path,
    sc: Spacecraft,
    inst: Instrument,
    date: NaiveDate,
) -> Option<crate::io::truth::TruthDay> {
    let p =
        truth_dir(root, sc, inst).join(format!("{sc}_{inst}_truth_{}.nc", date.format("%Y%m%d")));
    if !p.is_file() {
        return None;
    }
    match crate::io::truth::read_truth_day(&p) {
        Ok(d) => Some(d),
        Err(e) => {
            tracing::warn!("{}: {e}", p.display());
            None
        }
    }
}

/// True low-range O1, O2 at the truth's hk times over [t0, t1).
pub fn truth_offsets(
    root: &Path,
    sc: Spacecraft,
    inst: Instrument,
    t0: i64,
    t1: i64,
) -> Vec<(i64, [f64; 2])> {
    let (Ok(d0), Ok(d1)) = (Tt2000(t0).utc_date(), Tt2000(t1).utc_date()) else {
        return Vec::new();
    };
    let mut v = Vec::new();
    let mut d = d0;
    while d <= d1 {
        if let Some(t) = truth_day(root, sc, inst, d) {
            v.extend(
                t.hk_epoch
                    .iter()
                    .zip(&t.o12_low)
                    .filter(|(&x, _)| x >= t0 && x < t1)
                    .map(|(&x, o)| (x, *o)),
            );
        }
        match d.succ_opt() {
            Some(n) => d = n,
            None => break,
        }
    }
    v.sort_by_key(|x| x.0);
    v.dedup_by_key(|x| x.0);
    v
}

/// The calibrated field of one product day, as far as the figures need it.
pub struct DayField {
    pub epoch: Vec<i64>,
    /// DMPA Bx, By, Bz, Bt, nT (FILLVAL where not computed).
    pub b_dmpa: Vec<[f32; 4]>,
    pub hirange: Vec<u8>,
    pub flag: Vec<u32>,
    pub epoch_state: Vec<i64>,
    /// GSE X, Y, Z, R, km.
    pub r_gse: Vec<[f32; 4]>,
    /// Version of the table the product was calibrated with (its provenance).
    pub table_version: Option<String>,
    /// The L1 inputs named in the provenance.
    pub inputs: Vec<String>,
}

/// The NetCDF product files of a level: (date, path), by date. `dir_inst` is the
/// instrument directory (`afg`, `dfg`, or `fgm` for L2).
pub fn product_files(
    products: &Path,
    sc: Spacecraft,
    dir_inst: &str,
    level: crate::products::Level,
) -> Vec<(NaiveDate, PathBuf)> {
    let base = products
        .join(sc.to_string())
        .join(dir_inst)
        .join("srvy")
        .join(level.as_str());
    let prefix = format!("{sc}_{dir_inst}_srvy_{}_", level.as_str());
    let mut out = Vec::new();
    let mut stack = vec![base];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(rest) = name.strip_prefix(&prefix) else {
                continue;
            };
            if !name.ends_with(".nc") || rest.len() < 8 {
                continue;
            }
            if let Ok(date) = NaiveDate::parse_from_str(&rest[..8], "%Y%m%d") {
                out.push((date, p));
            }
        }
    }
    out.sort();
    out
}

/// Read the variables of a product day the figures use.
pub fn read_field(path: &Path, prefix: &str, level: &str) -> Result<DayField, PlotError> {
    use crate::io::dataset::PData;
    let name = |v: &str| format!("{prefix}_{v}_srvy_{level}");
    // Only what a figure draws: the other frames are three quarters of the bytes.
    let wanted = [
        "Epoch".to_string(),
        "Epoch_state".to_string(),
        name("b_dmpa"),
        name("r_gse"),
        name("hirange"),
        name("flag"),
    ];
    let p = crate::io::dataset::read_nc_vars(path, &|v| wanted.iter().any(|w| w == v))?;
    let bad = |v: &str| {
        PlotError::NoData(format!(
            "{}: variable {v} missing or mistyped",
            path.display()
        ))
    };
    let quad = |x: &[f32]| -> Vec<[f32; 4]> {
        x.chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect()
    };
    let epoch = match p.var("Epoch").map(|v| &v.data) {
        Some(PData::Tt2000(x)) | Some(PData::I64(x)) => x.clone(),
        _ => return Err(bad("Epoch")),
    };
    let epoch_state = match p.var("Epoch_state").map(|v| &v.data) {
        Some(PData::Tt2000(x)) | Some(PData::I64(x)) => x.clone(),
        _ => return Err(bad("Epoch_state")),
    };
    let b_dmpa = match p.var(&name("b_dmpa")).map(|v| &v.data) {
        Some(PData::F32(x)) if x.len() == 4 * epoch.len() => quad(x),
        _ => return Err(bad(&name("b_dmpa"))),
    };
    let r_gse = match p.var(&name("r_gse")).map(|v| &v.data) {
        Some(PData::F32(x)) if x.len() == 4 * epoch_state.len() => quad(x),
        _ => return Err(bad(&name("r_gse"))),
    };
    let hirange = match p.var(&name("hirange")).map(|v| &v.data) {
        Some(PData::U8(x)) if x.len() == epoch.len() => x.clone(),
        _ => return Err(bad(&name("hirange"))),
    };
    let flag = match p.var(&name("flag")).map(|v| &v.data) {
        Some(PData::U32(x)) if x.len() == epoch.len() => x.clone(),
        _ => return Err(bad(&name("flag"))),
    };
    let rec: Option<serde_json::Value> = p
        .global_text("fgmcal_provenance")
        .and_then(|s| serde_json::from_str(&s).ok());
    let table_version = rec
        .as_ref()
        .and_then(|r| r["tables"][0]["version"].as_str().map(str::to_string));
    let inputs = rec
        .as_ref()
        .and_then(|r| r["inputs"].as_array().cloned())
        .unwrap_or_default()
        .iter()
        .filter_map(|i| i["path"].as_str().map(str::to_string))
        .collect();
    Ok(DayField {
        epoch,
        b_dmpa,
        hirange,
        flag,
        epoch_state,
        r_gse,
        table_version,
        inputs,
    })
}

/// The true umbra intervals of the simulator (events file), empty without one.
pub fn truth_eclipses(root: &Path, sc: Spacecraft, inst: Instrument) -> Vec<(i64, i64)> {
    let p = truth_dir(root, sc, inst).join(format!("{sc}_{inst}_truth_events.json"));
    if !p.is_file() {
        return Vec::new();
    }
    crate::io::truth::read_eclipses(&p).unwrap_or_else(|e| {
        tracing::warn!("{e}");
        Vec::new()
    })
}
