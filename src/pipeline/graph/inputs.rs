//! What tasks read back: the archive as planned, the orbits, stored tables and
//! dynamic offsets.

use super::{stamp_of, InstrumentPlan, Plan};
use crate::io::calstore::{self, TableSet};
use crate::l1::{Archive, DayFile};
use crate::orbit::Orbit;
use crate::pipeline::plan::OrbitPlan;
use crate::pipeline::PipelineError;
use crate::products::dynoff::{self, OrbitOffsets};
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The archive of instrument `ip` as the plan saw it: its accepted days and its
/// prior, from the plan (the archive is not scanned again). Each L1 file of the
/// days in `spans` (the task's) is checked against its planned stamp.
pub(super) fn planned_archive(
    plan: &Plan,
    ip: &InstrumentPlan,
    spans: &[(NaiveDate, NaiveDate)],
) -> Result<Archive, PipelineError> {
    let root = &plan.l1_root;
    let mut days: BTreeMap<NaiveDate, DayFile> = BTreeMap::new();
    for d in &ip.days {
        let path = root.join(&d.path);
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let version = crate::l1::parse_l1_name(&name)
            .map(|n| n.version)
            .ok_or_else(|| {
                PipelineError::Plan(format!(
                    "{}: not an L1 file name; fix: plan again",
                    path.display()
                ))
            })?;
        if spans.iter().any(|(a, b)| d.date >= *a && d.date <= *b) {
            let s = stamp_of(&path).map_err(|_| {
                PipelineError::Plan(format!(
                    "{}: planned L1 file is gone from the archive; fix: restore it, or plan again (`fgmcal slurm submit` plans anew)",
                    path.display()
                ))
            })?;
            if s != (d.size, d.mtime_ns) {
                return Err(PipelineError::Plan(format!(
                    "{}: L1 file changed since the plan (size {} mtime {} ns, planned {} and {}); fix: restore it, or submit again to plan with the new file",
                    path.display(),
                    s.0,
                    s.1,
                    d.size,
                    d.mtime_ns
                )));
            }
        }
        days.insert(d.date, DayFile { path, version });
    }
    let key = (ip.spacecraft, ip.instrument);
    let mut archive = Archive {
        root: root.clone(),
        ..Default::default()
    };
    archive.days.insert(key, days);
    if let Some(p) = &ip.prior {
        let path = root.join(p);
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if let Some((_, _, version)) = crate::l1::parse_prior_name(&name) {
            archive.priors.insert(key, DayFile { path, version });
        }
    }
    Ok(archive)
}

pub(super) fn orbits_of(ip: &InstrumentPlan, only: Option<&[i64]>) -> Vec<Orbit> {
    ip.orbits
        .iter()
        .filter(|o| only.is_none_or(|s| s.contains(&o.number)))
        .copied()
        .collect()
}

/// The stored tables at `paths`, in their order. Only the table files of those
/// blocks are read, not the whole directory's.
pub(super) fn set_at(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    paths: &[PathBuf],
) -> Result<TableSet, PipelineError> {
    let blocks: BTreeSet<Option<NaiveDate>> = paths
        .iter()
        .filter_map(|p| p.file_name())
        .filter_map(|n| calstore::parse_name(&n.to_string_lossy(), sc, inst))
        .map(|(b, _)| b)
        .collect();
    let all = calstore::list_where(&calstore::cal_dir(out, sc, inst), sc, inst, |b| {
        blocks.contains(&b)
    })?;
    let tables = paths
        .iter()
        .map(|path| {
            all.iter()
                .find(|t| &t.path == path)
                .cloned()
                .ok_or_else(|| {
                    PipelineError::Plan(format!(
                        "{}: table named by the tables task is missing; fix: run the tables task again",
                        path.display()
                    ))
                })
        })
        .collect::<Result<_, _>>()?;
    Ok(TableSet { tables })
}

/// The dynamic offsets of `orbits` from their products.
pub(super) fn read_offsets(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    orbits: &[i64],
) -> Result<Vec<OrbitOffsets>, PipelineError> {
    orbits
        .iter()
        .map(|&n| {
            let p = dynoff::live_path(out, sc, inst, n).ok_or_else(|| {
                PipelineError::Plan(format!(
                    "{sc} {inst} orbit {n}: no dynamic-offsets product under {}; its offsets task has not run",
                    dynoff::dir(out, sc, inst).display()
                ))
            })?;
            Ok(dynoff::read(&p)?)
        })
        .collect()
}

/// The orbits of the plan the tables stage works on, as `reprocess` plans them.
pub(super) fn orbit_plan(ip: &InstrumentPlan) -> OrbitPlan {
    OrbitPlan {
        orbits: orbits_of(ip, None),
        perigees: Vec::new(),
        notes: ip.notes.clone(),
    }
}
