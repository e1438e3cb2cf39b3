//! A fitted block stored: its header over its rows and the prior's high range.

use super::fit::BlockFit;
use super::header::{
    edges_text, in_flight_text, jumps_text, merge_parts, method_text, parameters_text, sigma_text,
    PartStats, ECLIPSES_KEY, EDGES_KEY, FIT_EDGES_KEY, IN_FLIGHT_KEY, ORBIT_STATS_KEY,
    PARAMETERS_KEY, RESPONSE_KEY, SIGMA_KEY,
};
use super::seam::{compress_block, BlockPart};
use super::{BlockEdge, BlockTable, EclipseReport};
use crate::io::calstore::{self, StoredTable};
use crate::pipeline::{InstrumentJob, PipelineError};
use crate::table::coverage::SampleRun;
use crate::table::CalTable;
use crate::tempmodel::{self, Jump};
use crate::time::Tt2000;
use crate::types::FieldRange;

/// A fitted block as stored ([`store_block`]).
pub(crate) struct StoredBlock {
    pub(crate) stored: StoredTable,
    /// Written now (no stored version had its rows).
    pub(crate) new: bool,
    pub(crate) table: BlockTable,
    /// The model's eclipses starting in the block's days.
    pub(crate) eclipses: Vec<tempmodel::ModelEclipse>,
}

/// Store a fitted block compressed as `p` with `edges`: its header (the key lines,
/// how it meets its neighbours, its fit's edges, figures, jumps and eclipses in its
/// days) over its rows and the prior's high range, as the block's next version
/// unless a stored one has the same rows.
pub(super) fn store_block(
    job: &InstrumentJob,
    prior: &CalTable,
    key: &[(String, String)],
    f: &BlockFit,
    p: BlockPart,
    block_edges: [BlockEdge; 2],
) -> Result<StoredBlock, PipelineError> {
    let (sc, inst, cfg) = (job.sc, job.inst, job.cfg);
    let ctx = || format!("{sc} {inst} temperature model");
    let s = &f.span;
    let own = |t: i64| t >= s.start && t < s.end;
    let jumps: Vec<Jump> = f.jumps.iter().filter(|j| own(j.t)).cloned().collect();
    let eclipses: Vec<tempmodel::ModelEclipse> = f
        .eclipses
        .iter()
        .filter(|e| own(e.shadow.start))
        .cloned()
        .collect();
    let part_stats: Vec<PartStats> = p
        .orbit_acc
        .iter()
        .map(|x| PartStats {
            orbit: x.orbit,
            from: x.from,
            to: x.to,
            rows: x.rows,
            max_deviation_nt: x.dev,
            jumps: jumps.iter().filter(|j| j.t >= x.from && j.t < x.to).count(),
            samples: x.samples,
            eclipse_samples: x.eclipse_samples,
        })
        .collect();
    let ecl: Vec<EclipseReport> = eclipses.iter().map(EclipseReport::of).collect();
    let json = |v: serde_json::Result<String>, what: &str| {
        v.map_err(|e| PipelineError::Plan(format!("{}: {what}: {e}", ctx())))
    };
    let mut key = key.to_vec();
    if key.is_empty() {
        return Err(PipelineError::Plan(format!(
            "{}: block from {}: no key lines",
            ctx(),
            s.first_day
        )));
    }
    let parents_line = key.remove(0);
    let range = calstore::format_range(s.start, s.end)
        .map_err(|e| PipelineError::Plan(format!("{}: block range: {e}", ctx())))?;
    let mut header: Vec<(String, String)> = vec![
        ("sc".into(), sc.to_string()),
        ("inst".into(), inst.to_string()),
        (
            "kind".into(),
            crate::types::TableKind::Final.as_str().into(),
        ),
        ("offset_interpolation".into(), "linear".into()),
        parents_line,
        ("method".into(), method_text(cfg)),
        (PARAMETERS_KEY.into(), parameters_text(cfg)),
        (
            IN_FLIGHT_KEY.into(),
            json(
                in_flight_text(&f.in_flight, s.start, s.end),
                "in-flight values",
            )?,
        ),
        (calstore::RANGE_KEY.into(), range),
        ("orbits".into(), crate::orbit::orbit_list(&f.orbit_numbers)),
        ("jumps".into(), jumps_text(&jumps)),
        ("max_deviation_nt".into(), format!("{:.6}", p.max_dev)),
        (
            ORBIT_STATS_KEY.into(),
            json(serde_json::to_string(&part_stats), "per-orbit figures")?,
        ),
        (
            ECLIPSES_KEY.into(),
            json(serde_json::to_string(&ecl), "eclipse list")?,
        ),
        (EDGES_KEY.into(), edges_text(&block_edges)),
        (FIT_EDGES_KEY.into(), f.edges.text()),
        (
            RESPONSE_KEY.into(),
            format!(
                "tau_s {} {}; coupling {} {} ± {} {}",
                f.tau_s[0],
                f.tau_s[1],
                f.coupling[0],
                f.coupling[1],
                f.coupling_sigma[0],
                f.coupling_sigma[1]
            ),
        ),
        (SIGMA_KEY.into(), sigma_text(cfg, &p.rows)),
    ];
    header.extend(key);
    let mut rows = p.rows.clone();
    rows.extend(prior.block_rows(FieldRange::High, Tt2000(s.start), Tt2000(s.end)));
    let (stored, new) =
        crate::pipeline::dryrun::store_table(job, s.first_day, CalTable { header, rows })?;
    let table = BlockTable {
        first_day: s.first_day,
        days: s.days,
        start: s.start,
        end: s.end,
        orbits: f.orbit_numbers.clone(),
        rows: p.rows,
        per_orbit: merge_parts(&part_stats),
        max_deviation_nt: p.max_dev,
        jumps,
        tau_s: f.tau_s,
        coupling: f.coupling,
        coupling_sigma: f.coupling_sigma,
        edges: block_edges,
    };
    Ok(StoredBlock {
        stored,
        new,
        table,
        eclipses,
    })
}

/// A fitted block compressed with `edges` and stored ([`compress_block`],
/// [`store_block`]): a tables task of the cluster.
pub(crate) fn compress_and_store(
    job: &InstrumentJob,
    prior: &CalTable,
    key: &[(String, String)],
    f: &BlockFit,
    runs: &[SampleRun],
    edges: [BlockEdge; 2],
) -> Result<StoredBlock, PipelineError> {
    let (sc, inst) = (job.sc, job.inst);
    let ctx = || format!("{sc} {inst} temperature model");
    let p = compress_block(f, edges, runs, prior, job.cfg, &ctx)?;
    store_block(job, prior, key, f, p, edges)
}
