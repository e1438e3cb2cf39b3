//! Product runs over an archive: every day of an instrument with one table, days
//! in parallel; and the look-ups the CLI needs (latest table, offsets on disk).

use super::products_day::{day_products, DayProduct, ProductInputs};
use super::{InstrumentJob, PipelineError};
use crate::io::calstore::{self, StoredTable, TableSet};
use crate::orbit::Orbit;
use crate::products::dynoff::{self, OrbitOffsets};
use crate::products::Level;
use crate::provenance::{self, InputRef};
use crate::time::Tt2000;
use crate::types::{Instrument, Spacecraft, TableKind};
use chrono::NaiveDate;
use rayon::prelude::*;
use std::path::Path;

/// The newest table of a kind (`preliminary` or `final`) in `<out>/<sc>/<inst>/cal`:
/// each block's newest version of that kind. None where there is none.
pub fn latest_table(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    kind: TableKind,
) -> Result<Option<TableSet>, PipelineError> {
    let set = TableSet::newest(&calstore::cal_dir(out, sc, inst), sc, inst, kind)?;
    Ok((!set.is_empty()).then_some(set))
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
        let v = dynoff::version_of(&f).unwrap_or(super::offsets_instrument::OFFSETS_VERSION);
        refs.push(
            provenance::input_ref(root, &f, &v.to_string())
                .map_err(|e| crate::io::IoError::io(&f, e))?,
        );
    }
    out.sort_by_key(|o| o.orbit);
    Ok((out, refs))
}

/// Write the products of every day of (sc, inst) with `table`.
pub fn run_products(
    job: &InstrumentJob,
    level: &LevelJob,
    orbits: &[Orbit],
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<DayProduct>, PipelineError> {
    run_products_in(job, level, orbits, None, progress)
}

/// [`run_products`] for the days in `dates` (inclusive) only; the neighbouring days
/// still lend their aux margins.
pub fn run_products_in(
    job: &InstrumentJob,
    level: &LevelJob,
    orbits: &[Orbit],
    dates: Option<(NaiveDate, NaiveDate)>,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<DayProduct>, PipelineError> {
    let mut v = run_levels(job, std::slice::from_ref(level), orbits, dates, progress)?;
    Ok(v.pop().unwrap_or_default())
}

/// One product level of a products pass, with its table.
#[derive(Clone, Copy)]
pub struct LevelJob<'a> {
    pub level: Level,
    /// The table's blocks; each day takes the one covering it.
    pub table: &'a TableSet,
    /// References of the tables' parents (the prior, the dynamic-offset products)
    /// where the caller has them; a block's own are those its header names.
    pub table_parents: &'a [InputRef],
}

/// The parents a block's header names, as references: from `known` where it has
/// the file with that hash, else from the header (the size from the file where it
/// is still in the output tree, live or superseded).
pub fn parents_of(table: &StoredTable, known: &[InputRef], out: &Path) -> Vec<InputRef> {
    let named = table
        .table
        .header_value("parents")
        .and_then(|v| provenance::table_parents(v).ok())
        .unwrap_or_default();
    named
        .into_iter()
        .map(|(path, sha256)| {
            if let Some(k) = known.iter().find(|k| k.path == path && k.sha256 == sha256) {
                return k.clone();
            }
            let size = [out.join(&path), out.join("superseded").join(&path)]
                .iter()
                .find_map(|p| std::fs::metadata(p).ok())
                .map_or(0, |m| m.len());
            let data_version = dynoff::version_of(Path::new(&path))
                .map(|v| v.to_string())
                .unwrap_or_default();
            InputRef {
                path,
                size,
                sha256,
                data_version,
            }
        })
        .collect()
}

/// The products of every day of (sc, inst) in `dates` at each level of `jobs`, in
/// one pass: each day's L1 is read and despun once for all levels
/// (`products_day::day_products`). The products of each level, by day.
pub fn run_levels(
    job: &InstrumentJob,
    jobs: &[LevelJob],
    orbits: &[Orbit],
    dates: Option<(NaiveDate, NaiveDate)>,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<Vec<DayProduct>>, PipelineError> {
    let (archive, days, sc, inst) = (job.archive, job.days, job.sc, job.inst);
    if !archive.days.contains_key(&(sc, inst)) {
        return Err(PipelineError::Plan(format!("no L1 files for {sc} {inst}")));
    }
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
            let day_spans: Vec<(i64, i64, i64)> = orbits
                .iter()
                .filter(|o| o.start_tt2000_ns < t1 && o.end_tt2000_ns > t0)
                .map(|o| (o.number, o.start_tt2000_ns, o.end_tt2000_ns))
                .collect();
            let day_orbits: Vec<i64> = day_spans.iter().map(|o| o.0).collect();
            let inputs: Vec<ProductInputs> = jobs
                .iter()
                .map(|j| {
                    let table = j.table.covering(Tt2000(t0), Tt2000(t1)).ok_or_else(|| {
                        PipelineError::Plan(format!(
                            "{sc} {inst} {d}: no {} table block covers the day under {}; fix: run the tables stage (`fgmcal reprocess`) for it",
                            j.level.as_str(),
                            calstore::cal_dir(job.out, sc, inst).display()
                        ))
                    })?;
                    Ok(ProductInputs {
                        l1_root: &archive.root,
                        table,
                        table_parents: parents_of(table, j.table_parents, job.out),
                        orbits: day_orbits.clone(),
                        orbit_spans: day_spans.clone(),
                    })
                })
                .collect::<Result<_, PipelineError>>()?;
            let levels: Vec<(Level, &ProductInputs)> =
                jobs.iter().map(|j| j.level).zip(inputs.iter()).collect();
            let r = day_products(job, d, &levels);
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
