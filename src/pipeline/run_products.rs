//! Product runs over an archive: every day of an instrument with one table, days
//! in parallel; and the look-ups the CLI needs (latest table, offsets on disk).

use super::products_stage::{day_products, DayProduct, ProductInputs};
use super::{Config, PipelineError};
use crate::io::calstore::{self, StoredTable};
use crate::l1::Archive;
use crate::products::dynoff::{self, OrbitOffsets};
use crate::products::Level;
use crate::provenance::{self, InputRef};
use crate::time::Tt2000;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use rayon::prelude::*;
use std::path::Path;

/// The newest table of a kind (`preliminary` or `final`) in `<out>/<sc>/<inst>/cal`.
pub fn latest_table(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    kind: &str,
) -> Result<Option<StoredTable>, PipelineError> {
    let all = calstore::list(&calstore::cal_dir(out, sc, inst), sc, inst)?;
    Ok(all
        .into_iter()
        .rfind(|t| t.table.header_value("kind") == Some(kind)))
}

/// Every dynamic-offset product of (sc, inst) under `root`, by orbit, and their
/// references for provenance.
pub fn read_offsets(
    root: &Path,
    sc: Spacecraft,
    inst: Instrument,
) -> Result<(Vec<OrbitOffsets>, Vec<InputRef>), PipelineError> {
    let dir = dynoff::dir(root, sc, inst);
    let mut files: Vec<_> = match std::fs::read_dir(&dir) {
        Ok(rd) => rd
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "nc"))
            .collect(),
        Err(e) => return Err(crate::io::IoError::io(&dir, e).into()),
    };
    files.sort();
    let mut out = Vec::new();
    let mut refs = Vec::new();
    for f in files {
        out.push(dynoff::read(&f)?);
        refs.push(
            provenance::input_ref(root, &f, super::run_offsets::OFFSETS_VERSION)
                .map_err(|e| crate::io::IoError::io(&f, e))?,
        );
    }
    out.sort_by_key(|o| o.orbit);
    Ok((out, refs))
}

/// Write the products of every day of (sc, inst) with `table`.
#[allow(clippy::too_many_arguments)]
pub fn run_products(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
    level: Level,
    table: &StoredTable,
    table_parents: &[InputRef],
    orbits: &[(i64, i64, i64)],
    out: &Path,
    cfg: &Config,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<DayProduct>, PipelineError> {
    run_products_in(
        archive,
        sc,
        inst,
        level,
        table,
        table_parents,
        orbits,
        None,
        out,
        cfg,
        progress,
    )
}

/// [`run_products`] for the days in `dates` (inclusive) only; the neighbouring days
/// still lend their aux margins.
#[allow(clippy::too_many_arguments)]
pub fn run_products_in(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
    level: Level,
    table: &StoredTable,
    table_parents: &[InputRef],
    orbits: &[(i64, i64, i64)],
    dates: Option<(NaiveDate, NaiveDate)>,
    out: &Path,
    cfg: &Config,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<DayProduct>, PipelineError> {
    let job = LevelJob {
        level,
        table,
        table_parents,
    };
    let mut v = run_levels(archive, sc, inst, &[job], orbits, dates, out, cfg, progress)?;
    Ok(v.pop().unwrap_or_default())
}

/// One product level of a products pass, with its table.
#[derive(Clone, Copy)]
pub struct LevelJob<'a> {
    pub level: Level,
    pub table: &'a StoredTable,
    /// The table's own parents (the prior, the dynamic-offset products).
    pub table_parents: &'a [InputRef],
}

/// The products of every day of (sc, inst) in `dates` at each level of `jobs`, in
/// one pass: each day's L1 is read and despun once for all levels
/// (`products_stage::day_products`). The products of each level, by day.
#[allow(clippy::too_many_arguments)]
pub fn run_levels(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
    jobs: &[LevelJob],
    orbits: &[(i64, i64, i64)],
    dates: Option<(NaiveDate, NaiveDate)>,
    out: &Path,
    cfg: &Config,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<Vec<DayProduct>>, PipelineError> {
    let days = archive
        .days
        .get(&(sc, inst))
        .ok_or_else(|| PipelineError::Plan(format!("no L1 files for {sc} {inst}")))?;
    let dates: Vec<_> = days
        .keys()
        .copied()
        .filter(|d| dates.is_none_or(|(a, b)| *d >= a && *d <= b))
        .collect();
    let n = dates.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    let r: Vec<Result<Vec<Option<DayProduct>>, PipelineError>> = dates
        .par_iter()
        .map(|&d| {
            let t0 = Tt2000::from_date(d).map(|t| t.0).unwrap_or(i64::MIN);
            let t1 = d
                .succ_opt()
                .and_then(|x| Tt2000::from_date(x).ok())
                .map_or(i64::MAX, |t| t.0);
            let day_orbits: Vec<i64> = orbits
                .iter()
                .filter(|o| o.1 < t1 && o.2 > t0)
                .map(|o| o.0)
                .collect();
            let inputs: Vec<ProductInputs> = jobs
                .iter()
                .map(|j| ProductInputs {
                    l1_root: &archive.root,
                    table: j.table,
                    table_parents: j.table_parents.to_vec(),
                    orbits: day_orbits.clone(),
                })
                .collect();
            let levels: Vec<(Level, &ProductInputs)> =
                jobs.iter().map(|j| j.level).zip(inputs.iter()).collect();
            let r = day_products(days, d, sc, inst, &levels, out, cfg);
            progress(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                n,
            );
            r
        })
        .collect();
    let mut v: Vec<Vec<DayProduct>> = jobs.iter().map(|_| Vec::new()).collect();
    for x in r {
        for (k, p) in x?.into_iter().enumerate() {
            if let Some(p) = p {
                v[k].push(p);
            }
        }
    }
    Ok(v)
}
