//! Planning: which orbits an instrument's archive covers, from the ephemeris of
//! every day (read alone, without the field data).

use super::{Config, PipelineError};
use crate::l1::{read_state, AuxFilter, DayFile};
use crate::orbit::{self, Orbit, Perigee};
use chrono::NaiveDate;
use std::collections::BTreeMap;

/// The orbits of one instrument's archive, with a note where numbering needed help.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct OrbitPlan {
    pub orbits: Vec<Orbit>,
    pub perigees: Vec<Perigee>,
    pub notes: Vec<String>,
}

/// The state vectors (TT2000, `pos_gse` km) of the days in `dates` (inclusive; all days
/// if None), sorted, one per time: each day's own samples, and margins only where a
/// neighbour has no file (as load_span takes them); samples beyond the 10 min margin
/// are ignored.
pub fn read_ephemeris(
    days: &BTreeMap<NaiveDate, DayFile>,
    dates: Option<(NaiveDate, NaiveDate)>,
) -> Result<(Vec<i64>, Vec<[f64; 3]>), PipelineError> {
    let mut t = Vec::new();
    let mut p = Vec::new();
    for (date, f) in days {
        if dates.is_some_and(|(a, b)| *date < a || *date > b) {
            continue;
        }
        let (te, pe) = read_state(&f.path)?;
        let keep = AuxFilter::new(days, *date, 600_000_000_000);
        for (x, q) in te.into_iter().zip(pe) {
            if keep.keep(x) {
                t.push(x);
                p.push(q);
            }
        }
    }
    // Days overlap by their margins: sort and keep one state per time.
    let mut idx: Vec<usize> = (0..t.len()).collect();
    idx.sort_by_key(|&i| t[i]);
    idx.dedup_by_key(|i| t[*i]);
    let t: Vec<i64> = idx.iter().map(|&i| t[i]).collect();
    let p: Vec<[f64; 3]> = idx.iter().map(|&i| p[i]).collect();
    Ok((t, p))
}

/// What decides an orbit plan, hashed: the days and their files' SHA-256 (from the
/// process's hash cache, filled by the screening), the orbit settings and the software.
fn plan_key(days: &BTreeMap<NaiveDate, DayFile>, cfg: &Config) -> Option<String> {
    let files: Vec<(String, String)> = days
        .iter()
        .map(|(d, f)| {
            Some((
                d.to_string(),
                crate::provenance::hash_input(&f.path).ok()?.0,
            ))
        })
        .collect::<Option<_>>()?;
    let s = crate::provenance::Software::this();
    let key = serde_json::json!({
        "software": [s.version, s.revision],
        "orbit": cfg.orbit,
        "anchor": cfg.anchor,
        "files": files,
    });
    Some(crate::io::hash::sha256_hex(key.to_string().as_bytes()))
}

/// [`plan_orbits`], taken from `known` where an earlier run planned the same files
/// with the same settings (`who` names the instrument). Else planned from the
/// ephemeris, with the (key, plan) row to keep where it can be keyed.
pub fn plan_orbits_known(
    days: &BTreeMap<NaiveDate, DayFile>,
    cfg: &Config,
    known: Option<&crate::catalogue::Known>,
    who: &str,
) -> Result<(OrbitPlan, Option<(String, String)>), PipelineError> {
    let key = plan_key(days, cfg);
    if let (Some(k), Some(key)) = (known, &key) {
        if let Some(p) = k
            .orbit_plan(who, key)
            .and_then(|t| serde_json::from_str(t).ok())
        {
            return Ok((p, None));
        }
    }
    let plan = plan_orbits(days, cfg)?;
    let row = key.and_then(|k| Some((k, serde_json::to_string(&plan).ok()?)));
    Ok((plan, row))
}

pub fn plan_orbits(
    days: &BTreeMap<NaiveDate, DayFile>,
    cfg: &Config,
) -> Result<OrbitPlan, PipelineError> {
    let (t, p) = read_ephemeris(days, None)?;
    let ctx = || "orbit planning".to_string();
    let perigees = orbit::find_perigees(&t, &p, &cfg.orbit).map_err(|e| PipelineError::Orbit {
        context: ctx(),
        source: e,
    })?;
    let mut notes = Vec::new();
    let orbits = match orbit::number_orbits(&perigees, &cfg.anchor) {
        Ok(o) => o,
        Err(orbit::OrbitError::AnchorNotCovered { .. }) if perigees.len() >= 2 => {
            // The anchor lies outside this archive: count orbits from it with the
            // mean period of the archive's own perigees.
            let first = perigees[0].tt2000_ns;
            let last = perigees[perigees.len() - 1].tt2000_ns;
            let period = (last - first) as f64 / (perigees.len() - 1) as f64;
            let k = ((first - cfg.anchor.tt2000_ns) as f64 / period).round() as i64;
            notes.push(format!(
                "the orbit anchor (orbit {} at TT2000 {}) is outside the archive; orbits are \
                 numbered from it with the archive's mean period {:.1} h",
                cfg.anchor.number,
                cfg.anchor.tt2000_ns,
                period / 3.6e12
            ));
            let shifted = orbit::OrbitAnchor {
                tt2000_ns: first,
                number: cfg.anchor.number + k,
            };
            orbit::number_orbits(&perigees, &shifted).map_err(|e| PipelineError::Orbit {
                context: ctx(),
                source: e,
            })?
        }
        Err(e) => {
            return Err(PipelineError::Orbit {
                context: ctx(),
                source: e,
            })
        }
    };
    Ok(OrbitPlan {
        orbits,
        perigees,
        notes,
    })
}
