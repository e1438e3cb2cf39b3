//! The task graph of a reprocessing (`fgmcal plan`, `fgmcal task`), for running it
//! on many nodes (docs/cluster.md).
//!
//! The plan is made on one machine: the archive is screened and each instrument's
//! orbits are found, exactly as `reprocess` does before its stages. The work is then
//! cut into tasks that run the stage functions of `reprocess` on blocks:
//!
//! - `offsets`: the dynamic offsets of a block of whole orbits of one instrument
//!   (`offsets_instrument::orbit_offsets_of`); each orbit is independent of the others;
//! - `fits`: the temperature model of one block of the final table of one instrument
//!   (or of `plan.fits_task_blocks` consecutive ones), fitted alone on its orbits and
//!   their context (`tables_instrument::fit_alone`), unless the block is taken as
//!   stored (`tables_instrument::plan_blocks`, the decision `reprocess` makes); what
//!   the block's compression takes goes to its fit file (`fit_file`);
//! - `tables`: one block of the tables of one instrument, the same blocks as the
//!   stored ones: its block of the preliminary table
//!   (`offsets_instrument::preliminary_block`) and of the final table, compressed
//!   with the pins its fit and its neighbours' give at its edges
//!   (`tables_instrument::compress_and_store`); it waits for the fits of the block
//!   and of its two neighbours;
//! - `products`: L2pre and L2 of a block of days of one instrument
//!   (`products_instrument::run_levels`); each day is independent of the others;
//! - `merge`: folds the tasks' catalogue fragments into `<out>/catalogue.sqlite`
//!   and writes the run report.
//!
//! A task never opens the catalogue; it writes its fragment (the catalogue entries
//! of its outputs and its part of the report) through temp-and-rename, and a task
//! whose fragment is present and whose outputs are unchanged does nothing.

use super::fit_file::{FitFile, FitOutcome, FIT_SCHEMA};
use super::offsets_instrument::{load_prior, orbit_offsets_of, preliminary_block, table_parents};
use super::plan::OrbitPlan;
use super::products_day::DayProduct;
use super::products_instrument::{run_levels, LevelJob};
use super::screen::{InputCheck, SampleAccounting};
use super::tables_instrument::{self as tables, BlockEdge};
use super::{Config, InstrumentJob, PipelineError};
use crate::catalogue::fragment::{self, FragmentEntry};
use crate::io::calstore::{self, TableSet};
use crate::l1::{Archive, DayFile};
use crate::orbit::Orbit;
use crate::products::dynoff::{self, OrbitOffsets};
use crate::products::Level;
use crate::provenance::{self, InputRef};
use crate::table::CalTable;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub const PLAN_SCHEMA: &str = "fgmcal/plan/2";
pub const FRAGMENT_SCHEMA: &str = "fgmcal/fragment/2";

/// The stages, in the order they run; each waits for the one before.
pub const STAGES: [&str; 5] = ["offsets", "fits", "tables", "products", "merge"];

/// An L1 file the plan relies on, with its stamp at planning time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedDay {
    pub date: NaiveDate,
    /// Relative to the L1 root.
    pub path: String,
    pub size: u64,
    pub mtime_ns: i64,
}

/// One instrument of the plan: what screening and orbit planning found.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct InstrumentPlan {
    pub spacecraft: Spacecraft,
    pub instrument: Instrument,
    /// The accepted L1 files (refused ones are gaps, listed in `input`).
    pub days: Vec<PlannedDay>,
    pub input: InputCheck,
    /// Whole orbits processed.
    pub orbits: Vec<Orbit>,
    /// Sample limit of the tables stage (a `--from/--to` run), as in `reprocess`.
    pub limit: Option<(i64, i64)>,
    /// Days products are made for.
    pub product_days: Vec<NaiveDate>,
    pub notes: Vec<String>,
    /// Why nothing can be done for this instrument (reported by the merge).
    pub error: Option<String>,
}

/// One task: what it reads, what it writes, what it waits for.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Task {
    pub stage: String,
    pub index: usize,
    pub id: String,
    /// Index into [`Plan::instruments`] (None: the merge).
    pub instrument: Option<usize>,
    /// Offsets: the orbits of the block.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub orbits: Vec<i64>,
    /// Products: the first and last day of the block, inclusive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub days: Option<(NaiveDate, NaiveDate)>,
    /// Fits and tables: the first days of the table blocks, in time order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blocks: Vec<NaiveDate>,
    /// Paths relative to the L1 root (`l1:`) or the output root (`out:`); patterns
    /// (`*` for a version) where the name is decided at run time.
    pub reads: Vec<String>,
    pub writes: Vec<String>,
    /// Task ids this one needs finished.
    pub waits_for: Vec<String>,
}

/// The task graph of one run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Plan {
    pub schema: String,
    /// SHA-256 (first 12 hex digits) of everything below: the same inputs,
    /// configuration and selection give the same id, so submitting again finds the
    /// tasks already done.
    pub run_id: String,
    pub l1_root: PathBuf,
    pub out: PathBuf,
    pub config: Config,
    /// The command line the products record (the equivalent `fgmcal reprocess`), so
    /// that a cluster run and `reprocess` write the same bytes (docs/cluster.md).
    pub recorded_command: Vec<String>,
    pub from: Option<NaiveDate>,
    pub to: Option<NaiveDate>,
    /// SOURCE_DATE_EPOCH at planning time: every task writes this generation time.
    pub source_date_epoch: Option<String>,
    pub instruments: Vec<InstrumentPlan>,
    pub tasks: Vec<Task>,
}

/// What `make_plan` needs besides the archive.
pub struct PlanOptions<'a> {
    pub select: &'a dyn Fn(Spacecraft, Instrument) -> bool,
    pub from: Option<NaiveDate>,
    pub to: Option<NaiveDate>,
    pub recorded_command: Vec<String>,
}

fn stamp_of(p: &Path) -> Result<(u64, i64), PipelineError> {
    let m = std::fs::metadata(p).map_err(|e| crate::io::IoError::io(p, e))?;
    Ok((m.len(), crate::catalogue::mtime_ns(&m)))
}

fn rel_l1(root: &Path, p: &Path) -> String {
    p.strip_prefix(root)
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

/// Screen the archive, plan each instrument's orbits and cut the work into tasks.
pub fn make_plan(
    archive: &Archive,
    out: &Path,
    cfg: &Config,
    opts: &PlanOptions,
) -> Result<Plan, PipelineError> {
    if let (Some(a), Some(b)) = (opts.from, opts.to) {
        if b < a {
            return Err(PipelineError::Plan(format!(
                "--from {a} is after --to {b}: give the first day first"
            )));
        }
    }
    if cfg.plan.offsets_block_orbits == 0
        || cfg.plan.fits_task_blocks == 0
        || cfg.plan.products_block_days == 0
    {
        return Err(PipelineError::Plan(
            "plan.offsets_block_orbits, plan.fits_task_blocks and plan.products_block_days must be at least 1".into(),
        ));
    }
    let abs = |p: &Path| std::path::absolute(p).map_err(|e| crate::io::IoError::io(p, e));
    let l1_root = abs(&archive.root)?;
    let out = abs(out)?;
    let mut instruments = Vec::new();
    // Screenings a `reprocess` of this tree kept (the plan writes nothing).
    let known = crate::catalogue::Known::read_only(&out);
    for &(sc, inst) in archive.days.keys() {
        if !(opts.select)(sc, inst) {
            continue;
        }
        let s = super::screen::screen(archive, sc, inst, Some(&known));
        let (screened, input) = (s.archive, s.check);
        let days = screened.days.get(&(sc, inst)).cloned().unwrap_or_default();
        let mut ip = InstrumentPlan {
            spacecraft: sc,
            instrument: inst,
            days: Vec::new(),
            input,
            orbits: Vec::new(),
            limit: None,
            product_days: Vec::new(),
            notes: Vec::new(),
            error: None,
        };
        for (d, f) in &days {
            let (size, mtime_ns) = stamp_of(&f.path)?;
            ip.days.push(PlannedDay {
                date: *d,
                path: rel_l1(&archive.root, &f.path),
                size,
                mtime_ns,
            });
        }
        let r = (|| -> Result<(), PipelineError> {
            if days.is_empty() {
                return Err(PipelineError::Plan(
                    "no L1 file passed validation: nothing to process".into(),
                ));
            }
            let plan = super::plan::plan_orbits(&days, cfg)?;
            ip.notes = plan.notes.clone();
            let ranged = opts.from.is_some() || opts.to.is_some();
            let (sel, limit) = if ranged {
                let data = super::reprocess::data_span(&days);
                let (f, l) = super::reprocess::select_orbits(&plan, data, opts.from, opts.to)?;
                (Some(f), Some(l))
            } else {
                (None, None)
            };
            ip.orbits = plan
                .orbits
                .iter()
                .filter(|o| sel.as_ref().is_none_or(|s| s.contains(&o.number)))
                .copied()
                .collect();
            ip.limit = limit;
            ip.product_days = days
                .keys()
                .copied()
                .filter(|d| opts.from.is_none_or(|a| *d >= a) && opts.to.is_none_or(|b| *d <= b))
                .collect();
            Ok(())
        })();
        if let Err(e) = r {
            ip.error = Some(e.to_string());
        }
        instruments.push(ip);
    }
    let mut plan = Plan {
        schema: PLAN_SCHEMA.into(),
        run_id: String::new(),
        l1_root,
        out,
        config: cfg.clone(),
        recorded_command: opts.recorded_command.clone(),
        from: opts.from,
        to: opts.to,
        source_date_epoch: std::env::var("SOURCE_DATE_EPOCH").ok(),
        instruments,
        tasks: Vec::new(),
    };
    plan.tasks = cut_tasks(&plan, archive)?;
    check_writes(&plan.tasks)?;
    let text =
        serde_json::to_string(&plan).map_err(|e| PipelineError::Plan(format!("plan: {e}")))?;
    plan.run_id = crate::io::hash::sha256_hex(text.as_bytes())[..12].to_string();
    Ok(plan)
}

fn pair(ip: &InstrumentPlan) -> String {
    format!("{}_{}", ip.spacecraft, ip.instrument)
}

/// The L1 files (relative paths) of the days from `a` to `b` with one day around.
fn l1_reads(ip: &InstrumentPlan, a: NaiveDate, b: NaiveDate) -> Vec<String> {
    let (a, b) = (a.pred_opt().unwrap_or(a), b.succ_opt().unwrap_or(b));
    ip.days
        .iter()
        .filter(|d| d.date >= a && d.date <= b)
        .map(|d| format!("l1:{}", d.path))
        .collect()
}

fn utc_day(t: i64) -> NaiveDate {
    crate::time::Tt2000(t).utc_date().unwrap_or(NaiveDate::MIN)
}

/// The orbits overlapping [a, b) and `ctx` more on each side.
fn fitted_on(orbits: &[Orbit], ctx: usize, a: i64, b: i64) -> &[Orbit] {
    let over: Vec<usize> = (0..orbits.len())
        .filter(|&i| orbits[i].start_tt2000_ns < b && orbits[i].end_tt2000_ns > a)
        .collect();
    match (over.first(), over.last()) {
        (Some(&i), Some(&j)) => &orbits[i.saturating_sub(ctx)..(j + ctx + 1).min(orbits.len())],
        _ => &[],
    }
}

fn cut_tasks(plan: &Plan, archive: &Archive) -> Result<Vec<Task>, PipelineError> {
    let cfg = &plan.config;
    let frag = |id: &str| format!("out:slurm/<run-id>/fragments/{id}.json");
    let ymd = |d: NaiveDate| d.format("%Y%m%d").to_string();
    let mut offsets = Vec::new();
    let mut fits = Vec::new();
    let mut tabs = Vec::new();
    let mut products = Vec::new();
    for (k, ip) in plan.instruments.iter().enumerate() {
        if ip.error.is_some() {
            continue;
        }
        let (sc, inst) = (ip.spacecraft, ip.instrument);
        let prior = archive
            .priors
            .get(&(sc, inst))
            .map(|p| format!("l1:{}", rel_l1(&archive.root, &p.path)))
            .unwrap_or_else(|| format!("l1:{sc}/{inst}/cal/<missing prior>"));
        let dyn_dir = format!("out:{sc}/{inst}/offsets");
        let dyn_of =
            |o: &Orbit| format!("{dyn_dir}/{}", dynoff::file_name(sc, inst, o.number, "*"));
        let cal_of =
            |d: NaiveDate| format!("out:{sc}/{inst}/cal/{sc}_{inst}_cal_{}_v*.csv", ymd(d));
        let fit_of = |d: NaiveDate| format!("out:slurm/<run-id>/fits/{}_{}.json", pair(ip), ymd(d));
        let mut off_ids = Vec::new();
        for block in ip.orbits.chunks(cfg.plan.offsets_block_orbits) {
            let id = format!("offsets-{}-{:04}", pair(ip), offsets.len());
            let (a, b) = (
                utc_day(block[0].start_tt2000_ns),
                utc_day(block[block.len() - 1].end_tt2000_ns),
            );
            let mut reads = l1_reads(ip, a, b);
            reads.push(prior.clone());
            let mut writes: Vec<String> = block.iter().map(dyn_of).collect();
            writes.push(frag(&id));
            off_ids.push(id.clone());
            offsets.push(Task {
                stage: "offsets".into(),
                index: offsets.len(),
                id,
                instrument: Some(k),
                orbits: block.iter().map(|o| o.number).collect(),
                days: None,
                blocks: Vec::new(),
                reads,
                writes,
                waits_for: Vec::new(),
            });
        }
        // The table blocks of the span's days, final and preliminary alike (a
        // `--from/--to` run stores no block outside them, as `reprocess`).
        let dates: Vec<NaiveDate> = ip.days.iter().map(|d| d.date).collect();
        let finals = tables::table_blocks(&dates, ip.limit, cfg)?;
        // The whole orbits a window of blocks is fitted on: those overlapping it and
        // the context on each side (the partial end orbits are found from L1).
        let ctx = tables::context_orbits(cfg);
        let fitted_on = |a: i64, b: i64| fitted_on(&ip.orbits, ctx, a, b);
        let edge_days: Vec<String> = [ip.days.first(), ip.days.last()]
            .into_iter()
            .flatten()
            .map(|d| format!("l1:{}", d.path))
            .collect();
        // The fits task of each final block.
        let mut fits_of: Vec<String> = Vec::with_capacity(finals.len());
        for (g, group) in finals.chunks(cfg.plan.fits_task_blocks).enumerate() {
            let first = g * cfg.plan.fits_task_blocks;
            let id = format!("fits-{}-{}", pair(ip), ymd(group[0].0));
            let fitted = fitted_on(group[0].1, group[group.len() - 1].2);
            let mut reads = match (fitted.first(), fitted.last()) {
                (Some(a), Some(b)) => {
                    l1_reads(ip, utc_day(a.start_tt2000_ns), utc_day(b.end_tt2000_ns))
                }
                _ => Vec::new(),
            };
            reads.extend(edge_days.iter().cloned());
            reads.push(prior.clone());
            // The reuse decision takes the stored blocks up to two away, and their
            // parents.
            let window =
                &finals[first.saturating_sub(2)..(first + group.len() + 2).min(finals.len())];
            reads.extend(
                fitted_on(window[0].1, window[window.len() - 1].2)
                    .iter()
                    .map(dyn_of),
            );
            reads.extend(window.iter().map(|b| cal_of(b.0)));
            reads.sort();
            reads.dedup();
            let mut writes: Vec<String> = group.iter().map(|b| fit_of(b.0)).collect();
            writes.push(frag(&id));
            fits_of.extend(group.iter().map(|_| id.clone()));
            fits.push(Task {
                stage: "fits".into(),
                index: fits.len(),
                id,
                instrument: Some(k),
                orbits: Vec::new(),
                days: None,
                blocks: group.iter().map(|b| b.0).collect(),
                reads,
                writes,
                waits_for: off_ids.clone(),
            });
        }
        // The tables task of each block.
        let mut tab_ids = Vec::with_capacity(finals.len());
        for (j, b) in finals.iter().enumerate() {
            let id = format!("tables-{}-{}", pair(ip), ymd(b.0));
            let mut reads = vec![prior.clone()];
            // The orbits in force in the block (and those before them back to the
            // last with a preliminary value of its own).
            reads.extend(
                ip.orbits
                    .iter()
                    .filter(|o| o.start_tt2000_ns < b.2 && o.end_tt2000_ns > b.1)
                    .map(dyn_of),
            );
            // Every block is a final and a preliminary one: it waits for its own and
            // its neighbours' fits.
            let near = j.saturating_sub(1)..(j + 2).min(finals.len());
            reads.extend(finals[near.clone()].iter().map(|f| fit_of(f.0)));
            let mut waits_for: Vec<String> = fits_of[near].to_vec();
            waits_for.dedup();
            let writes = vec![format!("{} (preliminary, final)", cal_of(b.0)), frag(&id)];
            tab_ids.push(id.clone());
            tabs.push(Task {
                stage: "tables".into(),
                index: tabs.len(),
                id,
                instrument: Some(k),
                orbits: Vec::new(),
                days: None,
                blocks: vec![b.0],
                reads,
                writes,
                waits_for,
            });
        }
        let levels: Vec<&str> = if inst == cfg.products.survey_instrument {
            vec!["l2pre", "l2"]
        } else {
            vec!["l2pre"]
        };
        let formats: Vec<&str> = cfg.products.formats.iter().map(|f| f.ext()).collect();
        for block in ip.product_days.chunks(cfg.plan.products_block_days) {
            let id = format!("products-{}-{:04}", pair(ip), products.len());
            let (a, b) = (block[0], block[block.len() - 1]);
            let mut reads = l1_reads(ip, a, b);
            reads.push(format!("out:{sc}/{inst}/cal/{sc}_{inst}_cal_*_v*.csv"));
            reads.extend(tab_ids.iter().map(|t| frag(t)));
            let mut writes = Vec::new();
            for d in block {
                for l in &levels {
                    let who = if *l == "l2" {
                        format!("{sc}_fgm")
                    } else {
                        format!("{sc}_{inst}")
                    };
                    writes.push(format!(
                        "out:{who}_{l}_{}_v*.{{{}}}",
                        d.format("%Y%m%d"),
                        formats.join(",")
                    ));
                }
            }
            writes.push(frag(&id));
            products.push(Task {
                stage: "products".into(),
                index: products.len(),
                id,
                instrument: Some(k),
                orbits: Vec::new(),
                days: Some((a, b)),
                blocks: Vec::new(),
                reads,
                writes,
                waits_for: tab_ids.clone(),
            });
        }
    }
    let mut all: Vec<Task> = offsets
        .into_iter()
        .chain(fits)
        .chain(tabs)
        .chain(products)
        .collect();
    let merge = Task {
        stage: "merge".into(),
        index: 0,
        id: "merge".into(),
        instrument: None,
        orbits: Vec::new(),
        days: None,
        blocks: Vec::new(),
        reads: all.iter().map(|t| frag(&t.id)).collect(),
        writes: vec![
            "out:catalogue.sqlite".into(),
            "out:slurm/<run-id>/report.json".into(),
        ],
        waits_for: all.iter().map(|t| t.id.clone()).collect(),
    };
    all.push(merge);
    Ok(all)
}

/// No two tasks write one file (or one product slot).
pub fn check_writes(tasks: &[Task]) -> Result<(), PipelineError> {
    let mut seen: BTreeMap<&str, &str> = BTreeMap::new();
    for t in tasks {
        for w in &t.writes {
            if let Some(other) = seen.insert(w, &t.id) {
                return Err(PipelineError::Plan(format!(
                    "plan: tasks {other} and {} both write {w}",
                    t.id
                )));
            }
        }
    }
    Ok(())
}

impl Plan {
    /// The tasks of a stage, by index.
    pub fn stage(&self, stage: &str) -> Vec<&Task> {
        self.tasks.iter().filter(|t| t.stage == stage).collect()
    }

    pub fn task(&self, stage: &str, index: usize) -> Result<&Task, PipelineError> {
        let v = self.stage(stage);
        if !STAGES.contains(&stage) {
            return Err(PipelineError::Plan(format!(
                "unknown stage `{stage}`: the stages are {}",
                STAGES.join(", ")
            )));
        }
        v.get(index).copied().ok_or_else(|| {
            PipelineError::Plan(format!(
                "stage {stage} has {} task(s): no index {index}",
                v.len()
            ))
        })
    }

    /// The run's directory: `<out>/slurm/<run-id>`.
    pub fn run_dir(&self) -> PathBuf {
        self.out.join("slurm").join(&self.run_id)
    }

    pub fn fragment_path(&self, task_id: &str) -> PathBuf {
        self.run_dir()
            .join("fragments")
            .join(format!("{task_id}.json"))
    }

    /// The fit file of the final table's block from `first_day` (a fits task's).
    pub fn fit_path(&self, sc: Spacecraft, inst: Instrument, first_day: NaiveDate) -> PathBuf {
        self.run_dir()
            .join("fits")
            .join(format!("{sc}_{inst}_{}.json", first_day.format("%Y%m%d")))
    }

    pub fn read(path: &Path) -> Result<Plan, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::io::IoError::io(path, e))?;
        let p: Plan = serde_json::from_str(&text).map_err(|e| {
            PipelineError::Plan(format!(
                "{}: not a plan of this fgmcal ({e}); fix: make it again with `fgmcal plan`",
                path.display()
            ))
        })?;
        if p.schema != PLAN_SCHEMA {
            return Err(PipelineError::Plan(format!(
                "{}: plan schema {}, this fgmcal reads {PLAN_SCHEMA}; fix: make it again with `fgmcal plan`",
                path.display(),
                p.schema
            )));
        }
        Ok(p)
    }
}

/// A task's part of the run report.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TaskReport {
    pub orbits: usize,
    pub intervals: usize,
    pub good: usize,
    pub offsets_written: usize,
    pub offsets_skipped: usize,
    /// Table blocks stored now (a tables task's preliminary and final block).
    pub tables_written: usize,
    /// Final blocks fitted, and taken as stored (a fits task's).
    pub blocks_fitted: usize,
    pub blocks_reused: usize,
    /// A tables task's block of the preliminary and of the final table.
    pub preliminary_tables: Vec<PathBuf>,
    pub final_tables: Vec<PathBuf>,
    /// The tables' parents (prior; for the final block, the dynamic offsets it is
    /// fitted on), for the products tasks.
    pub pre_parents: Vec<InputRef>,
    pub final_parents: Vec<InputRef>,
    /// Products by level (`l2pre`, `l2`), by day.
    pub products: BTreeMap<String, Vec<DayProduct>>,
    pub seconds: f64,
    /// Errors that leave the task done (the final table could not be made).
    pub errors: Vec<String>,
}

/// What a finished task leaves: the catalogue entries of its outputs and its part
/// of the report.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Fragment {
    pub schema: String,
    pub run_id: String,
    pub task: String,
    pub entries: Vec<FragmentEntry>,
    /// Files the task left in the run's directory for later tasks (a fits task's fit
    /// files): checked like the entries, never catalogued.
    pub run_files: Vec<RunFile>,
    pub report: TaskReport,
}

/// A file in the run's directory with its stamp, relative to the output root.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunFile {
    pub path: String,
    pub size: u64,
    pub mtime_ns: i64,
}

impl RunFile {
    fn of(out: &Path, p: &Path) -> Result<RunFile, PipelineError> {
        let (size, mtime_ns) = stamp_of(p)?;
        Ok(RunFile {
            path: p
                .strip_prefix(out)
                .unwrap_or(p)
                .to_string_lossy()
                .into_owned(),
            size,
            mtime_ns,
        })
    }
}

impl Fragment {
    pub fn read(path: &Path) -> Result<Fragment, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::io::IoError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| {
            PipelineError::Plan(format!(
                "{}: not a task fragment ({e}); fix: delete it and run the task again",
                path.display()
            ))
        })
    }

    /// Present for this run and every output as the task left it.
    fn up_to_date(path: &Path, plan: &Plan) -> Option<Fragment> {
        let f = Fragment::read(path).ok()?;
        if f.schema != FRAGMENT_SCHEMA || f.run_id != plan.run_id {
            return None;
        }
        let same = |p: &str, size: u64, mtime_ns: i64| {
            stamp_of(&plan.out.join(p)).is_ok_and(|s| s == (size, mtime_ns))
        };
        (f.entries.iter().all(|e| same(&e.path, e.size, e.mtime_ns))
            && f.run_files
                .iter()
                .all(|r| same(&r.path, r.size, r.mtime_ns)))
        .then_some(f)
    }
}

/// Whether a task is done: its fragment is present and its outputs are as it left
/// them; for the merge, the report is newer than every fragment.
pub fn task_done(plan: &Plan, t: &Task) -> bool {
    if t.stage != "merge" {
        return Fragment::up_to_date(&plan.fragment_path(&t.id), plan).is_some();
    }
    let mtime = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let Some(r) = mtime(&plan.run_dir().join("report.json")) else {
        return false;
    };
    plan.tasks
        .iter()
        .filter(|x| x.stage != "merge")
        .all(|x| mtime(&plan.fragment_path(&x.id)).is_some_and(|f| f <= r))
}

/// How a task ended.
pub enum TaskOutcome {
    /// Its fragment was present and its outputs unchanged: nothing was done.
    UpToDate,
    Done(Box<Fragment>),
    /// The merge: the run's report.
    Merged(Box<super::reprocess::Report>),
}

/// The archive as the plan saw it: the accepted days of each planned instrument,
/// every file's stamp checked against the plan.
fn planned_archive(plan: &Plan) -> Result<Archive, PipelineError> {
    let mut archive =
        Archive::scan(&plan.l1_root).map_err(|e| crate::io::IoError::io(&plan.l1_root, e))?;
    for ip in &plan.instruments {
        let key = (ip.spacecraft, ip.instrument);
        let found = archive.days.get(&key).cloned().unwrap_or_default();
        let mut days: BTreeMap<NaiveDate, DayFile> = BTreeMap::new();
        for d in &ip.days {
            let path = plan.l1_root.join(&d.path);
            let f = found.get(&d.date).filter(|f| f.path == path).ok_or_else(|| {
                PipelineError::Plan(format!(
                    "{}: planned L1 file is gone from the archive; fix: restore it, or plan again (`fgmcal slurm submit` plans anew)",
                    path.display()
                ))
            })?;
            let s = stamp_of(&path)?;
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
            days.insert(d.date, f.clone());
        }
        archive.days.insert(key, days);
    }
    Ok(archive)
}

fn orbits_of(ip: &InstrumentPlan, only: Option<&[i64]>) -> Vec<Orbit> {
    ip.orbits
        .iter()
        .filter(|o| only.is_none_or(|s| s.contains(&o.number)))
        .copied()
        .collect()
}

/// The stored tables at `paths`, in their order.
fn set_at(
    out: &Path,
    sc: Spacecraft,
    inst: Instrument,
    paths: &[PathBuf],
) -> Result<TableSet, PipelineError> {
    let all = calstore::list(&calstore::cal_dir(out, sc, inst), sc, inst)?;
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
fn read_offsets(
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
fn orbit_plan(ip: &InstrumentPlan) -> OrbitPlan {
    OrbitPlan {
        orbits: orbits_of(ip, None),
        perigees: Vec::new(),
        notes: ip.notes.clone(),
    }
}

/// Why a fits task leaves a block without a fit.
enum FitsError {
    /// What it reads is not in place (an offsets task has not run): the task fails.
    Task(PipelineError),
    /// The final table cannot be made, as `reprocess` finds (reported there, and
    /// L2pre made alone): the task is done, its fit files say why.
    Table(PipelineError),
}

/// A fits task: for each of its blocks, whether it is taken as stored or fitted
/// (`tables_instrument::plan_blocks`, as `reprocess` decides it), and the block's fit
/// file. Returns the fit files written.
fn fits_task(
    plan: &Plan,
    task: &Task,
    ip: &InstrumentPlan,
    job: &InstrumentJob,
    prior: &CalTable,
    prior_ref: &InputRef,
    rep: &mut TaskReport,
) -> Result<Vec<PathBuf>, PipelineError> {
    let (sc, inst, out) = (job.sc, job.inst, job.out);
    let file = |first_day: NaiveDate, key, parents, outcome| FitFile {
        schema: FIT_SCHEMA.into(),
        run_id: plan.run_id.clone(),
        spacecraft: sc,
        instrument: inst,
        first_day,
        key,
        parents,
        outcome,
    };
    let oplan = orbit_plan(ip);
    let made = (|| -> Result<Vec<FitFile>, FitsError> {
        let layout = tables::block_layout(job, &oplan, ip.limit, None).map_err(FitsError::Table)?;
        let ks: Vec<usize> = task
            .blocks
            .iter()
            .map(|d| {
                layout.index_of(*d).ok_or_else(|| {
                    FitsError::Task(PipelineError::Plan(format!(
                        "{sc} {inst}: the archive has no table block from {d} now; fix: plan again"
                    )))
                })
            })
            .collect::<Result<_, _>>()?;
        let (Some(&a), Some(&z)) = (ks.first(), ks.last()) else {
            return Ok(Vec::new());
        };
        if ks != (a..z + 1).collect::<Vec<_>>() {
            return Err(FitsError::Task(PipelineError::Plan(format!(
                "{}: its blocks are not consecutive; fix: plan again",
                task.id
            ))));
        }
        let in_plan = |numbers: Vec<i64>| -> Vec<i64> {
            oplan
                .orbits
                .iter()
                .map(|o| o.number)
                .filter(|n| numbers.contains(n))
                .collect()
        };
        // The decision takes the key lines of the blocks up to two away, so the
        // parents of the orbits they are fitted on.
        let near = in_plan(layout.fitted_orbits(a.saturating_sub(2)..z + 3));
        let parents = table_parents(out, sc, inst, prior_ref, near).map_err(FitsError::Task)?;
        let planned = tables::plan_blocks(job, &layout, &parents, true, a..z + 1)
            .map_err(FitsError::Table)?;
        let fit_ks: Vec<usize> = (a..=z)
            .filter(|&k| planned[k - a].stored.is_none())
            .collect();
        let mut fits = Vec::new();
        if !fit_ks.is_empty() {
            let mut need = Vec::new();
            for &k in &fit_ks {
                need.extend(layout.fitted_orbits(k..k + 1));
            }
            let offs = read_offsets(out, sc, inst, &in_plan(need)).map_err(FitsError::Task)?;
            fits = tables::fit_alone(job, &oplan, &offs, prior, &layout, &fit_ks)
                .map_err(FitsError::Table)?;
        }
        let mut fits = fits.into_iter();
        Ok(planned
            .into_iter()
            .zip(a..=z)
            .map(|(b, k)| {
                let outcome = match b.stored {
                    Some((t, e)) => FitOutcome::Reused {
                        path: t.path,
                        fit_edges: super::fit_file::Edges::of(&e),
                    },
                    None => match fits.next() {
                        Some((f, runs)) => {
                            FitOutcome::Fitted(Box::new(super::fit_file::Fit::of(&f, &runs)))
                        }
                        None => FitOutcome::Failed {
                            error: format!("block {k} was not fitted"),
                        },
                    },
                };
                file(
                    task.blocks[k - a],
                    b.key,
                    layout.own_parents(&parents, k),
                    outcome,
                )
            })
            .collect())
    })();
    let made = match made {
        Ok(v) => v,
        Err(FitsError::Task(e)) => return Err(e),
        Err(FitsError::Table(e)) => {
            rep.errors.push(format!(
                "{sc} {inst}: final table: {e} (L2pre is made; L2 is not)"
            ));
            let error = e.to_string();
            task.blocks
                .iter()
                .map(|&d| {
                    file(
                        d,
                        Vec::new(),
                        Vec::new(),
                        FitOutcome::Failed {
                            error: error.clone(),
                        },
                    )
                })
                .collect()
        }
    };
    let mut written = Vec::with_capacity(made.len());
    for f in &made {
        match f.outcome {
            FitOutcome::Reused { .. } => rep.blocks_reused += 1,
            FitOutcome::Fitted(_) => rep.blocks_fitted += 1,
            FitOutcome::Failed { .. } => {}
        }
        let path = plan.fit_path(sc, inst, f.first_day);
        f.write(&path)?;
        written.push(path);
    }
    Ok(written)
}

/// A tables task: its block of the preliminary table and, where the block is one
/// of the final table's, of the final table: as stored, or compressed from its fit
/// with the pins its fit and its neighbours' give at the shared edges (the fit
/// files), as `reprocess` stores it. Returns the tables it leaves.
fn tables_task(
    plan: &Plan,
    task: &Task,
    ip: &InstrumentPlan,
    job: &InstrumentJob,
    prior: &CalTable,
    prior_ref: &InputRef,
    rep: &mut TaskReport,
) -> Result<Vec<PathBuf>, PipelineError> {
    let (sc, inst, out, cfg) = (job.sc, job.inst, job.out, job.cfg);
    let day = *task
        .blocks
        .first()
        .ok_or_else(|| PipelineError::Plan(format!("{}: no table block in the plan", task.id)))?;
    let dates: Vec<NaiveDate> = ip.days.iter().map(|d| d.date).collect();
    let block = tables::table_blocks(&dates, ip.limit, cfg)?
        .into_iter()
        .find(|b| b.0 == day)
        .ok_or_else(|| {
            PipelineError::Plan(format!(
                "{sc} {inst}: the archive has no table block from {day}; fix: plan again"
            ))
        })?;
    let oplan = orbit_plan(ip);
    let offsets_of = |n: i64| -> Result<OrbitOffsets, PipelineError> {
        read_offsets(out, sc, inst, &[n])?
            .pop()
            .ok_or_else(|| PipelineError::Plan(format!("{sc} {inst} orbit {n}: no offsets")))
    };
    let (pre, new) = preliminary_block(job, &oplan, &offsets_of, prior, prior_ref, block)?;
    let mut files = vec![pre.path.clone()];
    rep.preliminary_tables = vec![pre.path];
    rep.tables_written = usize::from(new);
    rep.pre_parents = vec![prior_ref.clone()];
    let finals = tables::table_blocks(&dates, ip.limit, cfg)?;
    let Some(k) = finals.iter().position(|b| b.0 == day) else {
        return Ok(files);
    };
    let read = |j: usize| {
        FitFile::read(
            &plan.fit_path(sc, inst, finals[j].0),
            &plan.run_id,
            finals[j].0,
        )
    };
    let own = read(k)?;
    let left = k.checked_sub(1).map(read).transpose()?;
    let right = (k + 1 < finals.len()).then(|| read(k + 1)).transpose()?;
    match &own.outcome {
        // Its fits task reported why.
        FitOutcome::Failed { .. } => {}
        FitOutcome::Reused { path, .. } => {
            files.push(path.clone());
            rep.final_tables = vec![path.clone()];
            rep.final_parents = own.parents.clone();
        }
        FitOutcome::Fitted(fit) => {
            let (f, runs) = fit.get(day);
            // A neighbour whose fit failed leaves no pin here: no final block, as
            // `reprocess` stores none (the neighbour's fits task reported why).
            let side = |n: &Option<FitFile>| match n {
                None => Some(None),
                Some(x) => x.fit_edges().map(Some),
            };
            let (Some(l), Some(r)) = (side(&left), side(&right)) else {
                return Ok(files);
            };
            let cc = &cfg.compress;
            let edges = [
                l.map_or(BlockEdge::Open, |l| {
                    tables::join((finals[k - 1].2, &l), (f.span.start, &f.edges), cc)
                }),
                r.map_or(BlockEdge::Open, |r| {
                    tables::join((f.span.end, &f.edges), (finals[k + 1].1, &r), cc)
                }),
            ];
            match tables::compress_and_store(job, prior, &own.key, &f, &runs, edges) {
                Ok(b) => {
                    rep.tables_written += usize::from(b.new);
                    files.push(b.stored.path.clone());
                    rep.final_tables = vec![b.stored.path];
                    rep.final_parents = own.parents.clone();
                }
                Err(e) => rep.errors.push(format!(
                    "{sc} {inst}: final table: {e} (L2pre is made; L2 is not)"
                )),
            }
        }
    }
    Ok(files)
}

/// Run one task of `plan`. Every file goes through temp-and-rename; the catalogue
/// is not opened (the merge folds the fragments into it).
pub fn run_task(
    plan: &Plan,
    stage: &str,
    index: usize,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<TaskOutcome, PipelineError> {
    let task = plan.task(stage, index)?;
    let frag_path = plan.fragment_path(&task.id);
    if stage == "merge" {
        return merge(plan).map(|r| TaskOutcome::Merged(Box::new(r)));
    }
    if Fragment::up_to_date(&frag_path, plan).is_some() {
        return Ok(TaskOutcome::UpToDate);
    }
    provenance::set_recorded_command(Some(plan.recorded_command.clone()));
    let t0 = Instant::now();
    let cfg = &plan.config;
    let out = &plan.out;
    let ip = &plan.instruments[task.instrument.unwrap_or(0)];
    let (sc, inst) = (ip.spacecraft, ip.instrument);
    let archive = planned_archive(plan)?;
    let days = archive.days.get(&(sc, inst)).cloned().unwrap_or_default();
    let job = InstrumentJob {
        archive: &archive,
        days: &days,
        sc,
        inst,
        out,
        cfg,
        dry_run: None,
        known: None,
    };
    let (prior, prior_ref) = load_prior(&archive, sc, inst)?;
    let mut rep = TaskReport::default();
    let mut files: Vec<PathBuf> = Vec::new();
    let mut run_files: Vec<RunFile> = Vec::new();
    match stage {
        "offsets" => {
            let whole = orbits_of(ip, Some(&task.orbits));
            let (orbits, _, skipped) =
                orbit_offsets_of(&job, &whole, &[], &prior, &prior_ref, progress)?;
            rep.orbits = orbits.len();
            rep.intervals = orbits.iter().map(|o| o.rows.len()).sum();
            rep.good = orbits
                .iter()
                .flat_map(|o| &o.rows)
                .filter(|r| r.good)
                .count();
            rep.offsets_skipped = skipped;
            rep.offsets_written = orbits.len() - skipped;
            files.extend(
                orbits
                    .iter()
                    .filter_map(|o| dynoff::live_path(out, sc, inst, o.orbit)),
            );
        }
        "fits" => {
            let written = fits_task(plan, task, ip, &job, &prior, &prior_ref, &mut rep)?;
            run_files = written
                .iter()
                .map(|p| RunFile::of(out, p))
                .collect::<Result<_, _>>()?;
        }
        "tables" => files = tables_task(plan, task, ip, &job, &prior, &prior_ref, &mut rep)?,
        "products" => {
            // The tables of the instrument's days, from its tables tasks, in time order.
            let frags: Vec<Fragment> = plan
                .stage("tables")
                .into_iter()
                .filter(|t| t.instrument == task.instrument)
                .map(|t| Fragment::read(&plan.fragment_path(&t.id)))
                .collect::<Result<_, _>>()?;
            let pre_paths: Vec<PathBuf> = frags
                .iter()
                .flat_map(|f| f.report.preliminary_tables.iter().cloned())
                .collect();
            if pre_paths.is_empty() {
                return Err(PipelineError::Plan(format!(
                    "{}: no preliminary table in its tables tasks' fragments",
                    pair(ip)
                )));
            }
            let pre = set_at(out, sc, inst, &pre_paths)?;
            let pre_parents = frags
                .first()
                .map_or(Vec::new(), |f| f.report.pre_parents.clone());
            // L2 takes the final table only whole, as `reprocess` makes it or none.
            let final_blocks: usize = plan
                .stage("fits")
                .iter()
                .filter(|t| t.instrument == task.instrument)
                .map(|t| t.blocks.len())
                .sum();
            let fin_paths: Vec<PathBuf> = frags
                .iter()
                .flat_map(|f| f.report.final_tables.iter().cloned())
                .collect();
            let mut fin_parents: Vec<InputRef> = Vec::new();
            for p in frags.iter().flat_map(|f| &f.report.final_parents) {
                if !fin_parents.contains(p) {
                    fin_parents.push(p.clone());
                }
            }
            let fin = if inst == cfg.products.survey_instrument
                && final_blocks > 0
                && fin_paths.len() == final_blocks
            {
                Some(set_at(out, sc, inst, &fin_paths)?)
            } else {
                None
            };
            let mut jobs = vec![LevelJob {
                level: Level::L2pre,
                table: &pre,
                table_parents: &pre_parents,
            }];
            if let Some(t) = &fin {
                jobs.push(LevelJob {
                    level: Level::L2,
                    table: t,
                    table_parents: &fin_parents,
                });
            }
            let per_level = run_levels(&job, &jobs, &ip.orbits, task.days, progress)?;
            for (lj, v) in jobs.iter().zip(per_level) {
                files.extend(v.iter().flat_map(|p| p.files.iter().cloned()));
                rep.products.insert(lj.level.as_str().to_string(), v);
            }
        }
        s => {
            return Err(PipelineError::Plan(format!("unknown stage `{s}`")));
        }
    }
    rep.seconds = t0.elapsed().as_secs_f64();
    let entries = fragment::entries_of(out, &files)?;
    let frag = Fragment {
        schema: FRAGMENT_SCHEMA.into(),
        run_id: plan.run_id.clone(),
        task: task.id.clone(),
        entries,
        run_files,
        report: rep,
    };
    let text = serde_json::to_vec_pretty(&frag)
        .map_err(|e| PipelineError::Plan(format!("fragment: {e}")))?;
    if let Some(d) = frag_path.parent() {
        std::fs::create_dir_all(d).map_err(|e| crate::io::IoError::io(d, e))?;
    }
    crate::io::atomic::write_bytes(&frag_path, &text)?;
    Ok(TaskOutcome::Done(Box::new(frag)))
}

/// The merge: every task's fragment folded into the catalogue, the run report
/// (the same as `reprocess`'s), temporary files of killed tasks removed.
pub fn merge(plan: &Plan) -> Result<super::reprocess::Report, PipelineError> {
    let t0 = Instant::now();
    let _lock = crate::io::lock::OutLock::take(&plan.out)?;
    // Every task has finished (the merge waits for all): a temporary file left in
    // the tree is a killed task's.
    let removed = super::reprocess::sweep_temp_files(&plan.out)?;
    let mut frags: BTreeMap<String, Fragment> = BTreeMap::new();
    let mut missing = Vec::new();
    for t in plan.tasks.iter().filter(|t| t.stage != "merge") {
        match Fragment::up_to_date(&plan.fragment_path(&t.id), plan) {
            Some(f) => {
                frags.insert(t.id.clone(), f);
            }
            None => missing.push(t.id.clone()),
        }
    }
    if !missing.is_empty() {
        return Err(PipelineError::Plan(format!(
            "merge: {} task(s) not done or their outputs changed since: {}; fix: submit again (only these run)",
            missing.len(),
            missing.join(", ")
        )));
    }
    // A fragment older than the last report was counted by that merge: its files
    // were up to date for this one.
    let mtime = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    if let Some(last) = mtime(&plan.run_dir().join("report.json")) {
        for (id, f) in frags.iter_mut() {
            if mtime(&plan.fragment_path(id)).is_some_and(|t| t <= last) {
                let x = &mut f.report;
                x.offsets_skipped += x.offsets_written;
                x.offsets_written = 0;
                x.tables_written = 0;
                for p in x.products.values_mut().flatten() {
                    p.skipped = true;
                }
            }
        }
    }
    let mut entries = Vec::new();
    for t in &plan.tasks {
        if let Some(f) = frags.get(&t.id) {
            entries.extend(f.entries.iter().cloned());
        }
    }
    let params = plan.config.recorded_parameters();
    fragment::fold(
        &plan.out,
        Some(&plan.l1_root),
        Some(&params),
        "cluster",
        &entries,
    )?;
    let mut report = super::reprocess::Report {
        from: plan.from,
        to: plan.to,
        removed_temp_files: removed,
        threads: rayon::current_num_threads(),
        ..Default::default()
    };
    for (k, ip) in plan.instruments.iter().enumerate() {
        let (sc, inst) = (ip.spacecraft, ip.instrument);
        for f in &ip.input.rejected {
            report
                .errors
                .extend(f.errors.iter().map(|e| format!("{sc} {inst}: {e}")));
        }
        let mut r = super::reprocess::InstrumentReport {
            spacecraft: sc.to_string(),
            instrument: inst.to_string(),
            notes: ip.notes.clone(),
            ..Default::default()
        };
        let mut input = ip.input.clone();
        if let Some(e) = &ip.error {
            report.errors.push(format!("{sc} {inst}: {e}"));
            r.inputs = input;
            report.instruments.push(r);
            continue;
        }
        let mine: Vec<(&Task, &Fragment)> = plan
            .tasks
            .iter()
            .filter(|t| t.instrument == Some(k))
            .filter_map(|t| frags.get(&t.id).map(|f| (t, f)))
            .collect();
        let mut levels: BTreeMap<String, Vec<DayProduct>> = BTreeMap::new();
        // The blocks of the tables in time order (the tables tasks are), and whether
        // the final table failed.
        let (mut pre_tables, mut final_tables) = (Vec::new(), Vec::new());
        let mut table_failed = false;
        for (t, f) in &mine {
            let x = &f.report;
            match t.stage.as_str() {
                "offsets" => {
                    r.orbits += x.orbits;
                    r.intervals += x.intervals;
                    r.good_fraction += x.good as f64;
                    r.offsets_written += x.offsets_written;
                    r.offsets_skipped += x.offsets_skipped;
                    r.times.offsets_s += x.seconds;
                }
                "fits" => {
                    r.blocks_fitted += x.blocks_fitted;
                    r.blocks_reused += x.blocks_reused;
                    table_failed |= !x.errors.is_empty();
                    r.times.tables_s += x.seconds;
                    report.errors.extend(x.errors.iter().cloned());
                }
                "tables" => {
                    r.tables_written += x.tables_written;
                    pre_tables.extend(x.preliminary_tables.iter().cloned());
                    final_tables.extend(x.final_tables.iter().cloned());
                    table_failed |= !x.errors.is_empty();
                    r.times.tables_s += x.seconds;
                    report.errors.extend(x.errors.iter().cloned());
                }
                _ => {
                    for (l, v) in &x.products {
                        levels
                            .entry(l.clone())
                            .or_default()
                            .extend(v.iter().cloned());
                    }
                    r.times.products_s += x.seconds;
                }
            }
        }
        r.good_fraction /= r.intervals.max(1) as f64;
        let text =
            |v: &[PathBuf]| -> Vec<String> { v.iter().map(|p| p.display().to_string()).collect() };
        r.preliminary_tables = text(&pre_tables);
        if table_failed {
            // As `reprocess` reports a final table it could not make.
            r.blocks_fitted = 0;
            r.blocks_reused = 0;
        } else {
            r.tables_reused = r.blocks_fitted == 0;
            r.final_tables = text(&final_tables);
            // The eclipses, jumps and rows per orbit, as reprocess reports them, from
            // the blocks' headers.
            match set_at(&plan.out, sc, inst, &final_tables) {
                Ok(set) => {
                    r.eclipses = tables::eclipses_of_set(&set);
                    let (jumps, per_orbit) = tables::summary_of_set(&set);
                    r.jumps = jumps;
                    let rows: Vec<usize> = per_orbit.iter().map(|o| o.rows).collect();
                    r.rows_per_orbit_mean =
                        rows.iter().sum::<usize>() as f64 / rows.len().max(1) as f64;
                    r.rows_per_orbit_max = rows.iter().copied().max().unwrap_or(0);
                }
                Err(e) => report.errors.push(format!("{sc} {inst}: {e}")),
            }
        }
        for level in ["l2pre", "l2"] {
            let Some(v) = levels.get_mut(level) else {
                continue;
            };
            v.sort_by_key(|p| p.date);
            for p in v.iter() {
                if p.skipped {
                    r.products_skipped += p.files.len();
                } else {
                    r.products_written += p.files.len();
                }
            }
            if level == "l2pre" {
                r.days = v.len();
                r.vectors = v.iter().map(|p| p.samples).sum();
                input.add_span_warnings(v);
            }
            r.accounting.push(SampleAccounting::of(level, &input, v));
        }
        r.inputs = input;
        report.instruments.push(r);
    }
    report.nothing_to_do = report.errors.is_empty()
        && report.removed_temp_files.is_empty()
        && report.instruments.iter().all(|i| i.written() == 0);
    report.total_s = t0.elapsed().as_secs_f64();
    let text = serde_json::to_vec_pretty(&report)
        .map_err(|e| PipelineError::Plan(format!("report: {e}")))?;
    std::fs::create_dir_all(plan.run_dir())
        .map_err(|e| crate::io::IoError::io(&plan.run_dir(), e))?;
    crate::io::atomic::write_bytes(&plan.run_dir().join("report.json"), &text)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(id: &str, writes: &[&str]) -> Task {
        Task {
            stage: "products".into(),
            index: 0,
            id: id.into(),
            instrument: Some(0),
            orbits: Vec::new(),
            days: None,
            blocks: Vec::new(),
            reads: Vec::new(),
            writes: writes.iter().map(|s| s.to_string()).collect(),
            waits_for: Vec::new(),
        }
    }

    #[test]
    fn two_tasks_writing_one_file_are_refused() {
        let ok = [task("a", &["out:x", "out:y"]), task("b", &["out:z"])];
        assert!(check_writes(&ok).is_ok());
        let bad = [task("a", &["out:x", "out:y"]), task("b", &["out:y"])];
        let e = check_writes(&bad).unwrap_err().to_string();
        assert!(e.contains("tasks a and b both write out:y"), "{e}");
    }
}
