//! The task graph of a reprocessing (`fgmcal plan`, `fgmcal task`), for running it
//! on many nodes (docs/cluster.md).
//!
//! The plan is made on one machine: the archive is screened (or the results of its
//! screening tasks are read, [`screening`]) and each instrument's orbits are found,
//! exactly as `reprocess` does before its stages. The work is then cut into tasks
//! that run the stage functions of `reprocess` on blocks ([`Stage`]):
//!
//! - `offsets`: the dynamic offsets of a block of whole orbits of one instrument
//!   (`offsets_instrument::orbit_offsets_of`); each orbit is independent of the others;
//! - `fits`: the temperature model of one block of the final table of one instrument
//!   (or of `plan.fits_task_blocks` consecutive ones), fitted alone on its orbits and
//!   their context (`tables::fit_alone`), unless the block is taken as
//!   stored (`tables::plan_blocks`, the decision `reprocess` makes); what
//!   the block's compression takes goes to its fit file (`fit_file`);
//! - `tables`: one block of the tables of one instrument, the same blocks as the
//!   stored ones: its block of the preliminary table
//!   (`offsets_instrument::preliminary_block`) and of the final table, compressed
//!   with the pins its fit and its neighbours' give at its edges
//!   (`tables::compress_and_store`); it waits for the fits of the block
//!   and of its two neighbours;
//! - `products`: L2pre and L2 of a block of days of one instrument
//!   (`products_instrument::run_levels`); each day is independent of the others;
//! - `merge`: the fragments of at most `plan.merge_task_fragments` tasks of one stage
//!   and one instrument folded into a shard of the catalogue, as that stage ends;
//! - `reconcile`: one directory of the output tree (`<sc>/<inst>`) listed against the
//!   shards and the catalogue (what no fragment names: older versions moved to
//!   `superseded/`); the instrument's part of the run report;
//! - `fold`: the shards attached to `<out>/catalogue.sqlite` in one transaction
//!   (SQL over the shards, no file of the tree read or listed), the run report.
//!
//! A task never opens the catalogue for writing; it writes its fragment (the
//! catalogue entries of its outputs and its part of the report) through
//! temp-and-rename, and a task whose fragment is present and whose outputs are
//! unchanged does nothing.

mod cut;
mod fragments;
mod inputs;
pub mod jobs;
pub mod merge;
mod run;
pub mod screening;
mod stages;

pub use cut::{end_tasks, tree_dirs};
pub use fragments::{task_done, Fragment, RunFile, TaskReport};
pub use jobs::{Job, JobLimits};
pub use run::{run_task, TaskOutcome, TaskRun};

use super::screen::InputCheck;
use super::{Config, PipelineError};
use crate::l1::Archive;
use crate::orbit::Orbit;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const PLAN_SCHEMA: &str = "fgmcal/plan/3";
pub const FRAGMENT_SCHEMA: &str = "fgmcal/fragment/3";

/// The stages, in the order they run ([`Stage::ALL`]). Each stage of the work waits
/// for the one before; a stage's merge tasks wait for that stage only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    Offsets,
    Fits,
    Tables,
    Products,
    Merge,
    Reconcile,
    Fold,
}

impl Stage {
    pub const ALL: [Stage; 7] = [
        Stage::Offsets,
        Stage::Fits,
        Stage::Tables,
        Stage::Products,
        Stage::Merge,
        Stage::Reconcile,
        Stage::Fold,
    ];
    /// The stages that run the science and write fragments.
    pub const WORK: [Stage; 4] = [Stage::Offsets, Stage::Fits, Stage::Tables, Stage::Products];

    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Offsets => "offsets",
            Stage::Fits => "fits",
            Stage::Tables => "tables",
            Stage::Products => "products",
            Stage::Merge => "merge",
            Stage::Reconcile => "reconcile",
            Stage::Fold => "fold",
        }
    }

    /// A stage of the work (its tasks write fragments).
    pub fn is_work(self) -> bool {
        Stage::WORK.contains(&self)
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

impl std::str::FromStr for Stage {
    type Err = PipelineError;
    fn from_str(s: &str) -> Result<Stage, PipelineError> {
        Stage::ALL
            .into_iter()
            .find(|x| x.as_str() == s)
            .ok_or_else(|| {
                let all: Vec<&str> = Stage::ALL.iter().map(|x| x.as_str()).collect();
                PipelineError::Plan(format!(
                    "unknown stage `{s}`: the stages are {}",
                    all.join(", ")
                ))
            })
    }
}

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
    /// The prior calibration, relative to the L1 root (None: the archive has none;
    /// every task of the instrument then fails and says so).
    #[serde(default)]
    pub prior: Option<String>,
    pub input: InputCheck,
    /// Whole orbits processed.
    pub orbits: Vec<Orbit>,
    /// Sample limit of the tables stage (a `--from/--to` run), as in `reprocess`.
    pub limit: Option<(i64, i64)>,
    /// Days products are made for.
    pub product_days: Vec<NaiveDate>,
    pub notes: Vec<String>,
    /// Why nothing can be done for this instrument (reported by its reconcile task).
    pub error: Option<String>,
}

/// The cost model's estimate of one task (docs/cluster.md, `plan.cost`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskCost {
    /// CPU-seconds on one thread.
    pub cpu_s: f64,
    /// L1 vectors it reads (offsets, products).
    pub vectors: u64,
    /// Most vectors one thread holds at once (a day, an orbit).
    pub unit_vectors: u64,
    /// Catalogue entries it writes (work stages) or folds (merge, reconcile, fold).
    pub entries: u64,
}

/// One task: what it reads, what it writes, what it waits for.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Task {
    pub index: usize,
    pub id: String,
    /// Index into [`Plan::instruments`] (None: the fold, and reconcile tasks of
    /// directories no planned instrument owns).
    pub instrument: Option<usize>,
    /// Its stage (`stage` in the JSON) and what only that stage's tasks have.
    #[serde(flatten)]
    pub kind: TaskKind,
    /// The L1 days it reads, as spans (first, last day, inclusive): each planned
    /// file in them is checked against its planned stamp before the task runs.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub l1_days: Vec<(NaiveDate, NaiveDate)>,
    #[serde(default)]
    pub cost: TaskCost,
    /// Paths relative to the L1 root (`l1:`) or the output root (`out:`); patterns
    /// (`*` for a version) where the name is decided at run time. These three lists
    /// are written to `tasks.json` beside `plan.json` ([`Plan::compact`]): the tasks
    /// do not need them, and they are most of a large plan's bytes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub reads: Vec<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub writes: Vec<String>,
    /// Task ids this one needs finished.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub waits_for: Vec<String>,
}

/// A task's stage with what only that stage's tasks have: the variant is the
/// `stage` field of the plan's JSON, its fields keep their names there.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "stage", rename_all = "lowercase")]
pub enum TaskKind {
    Offsets {
        /// The orbits of the block.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        orbits: Vec<i64>,
    },
    Fits {
        /// The first days of the final table's blocks it fits, in time order.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        blocks: Vec<NaiveDate>,
    },
    Tables {
        /// The first day of its table block (`blocks: [day]` in the JSON, as the
        /// fits tasks' list).
        #[serde(rename = "blocks", with = "one_day")]
        block: NaiveDate,
    },
    Products {
        /// The first and last day of the block, inclusive.
        days: (NaiveDate, NaiveDate),
        /// The indices of the tables tasks whose blocks cover its days.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        tasks: Vec<usize>,
    },
    Merge {
        /// The stage whose fragments it folds.
        merges: Stage,
        /// The indices (in `merges`) of the tasks it folds.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        tasks: Vec<usize>,
    },
    Reconcile {
        /// The indices of the merge tasks whose shards it lists against.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        tasks: Vec<usize>,
        /// The directory of the output tree it lists (`<sc>/<name>`, and the same
        /// under `superseded/`).
        dir: String,
    },
    Fold,
}

impl TaskKind {
    pub fn stage(&self) -> Stage {
        match self {
            TaskKind::Offsets { .. } => Stage::Offsets,
            TaskKind::Fits { .. } => Stage::Fits,
            TaskKind::Tables { .. } => Stage::Tables,
            TaskKind::Products { .. } => Stage::Products,
            TaskKind::Merge { .. } => Stage::Merge,
            TaskKind::Reconcile { .. } => Stage::Reconcile,
            TaskKind::Fold => Stage::Fold,
        }
    }
}

impl Task {
    pub fn stage(&self) -> Stage {
        self.kind.stage()
    }
}

/// A tables task's one block as the one-element list the plan has always held.
mod one_day {
    use chrono::NaiveDate;
    use serde::{de::Error, Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(d: &NaiveDate, s: S) -> Result<S::Ok, S::Error> {
        [d].serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<NaiveDate, D::Error> {
        match Vec::<NaiveDate>::deserialize(d)?.as_slice() {
            [day] => Ok(*day),
            v => Err(D::Error::custom(format!(
                "a tables task has one block, not {}",
                v.len()
            ))),
        }
    }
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
    /// The command line every product records, and the generation time where fixed.
    pub run: crate::provenance::RunContext,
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

fn pair(ip: &InstrumentPlan) -> String {
    format!("{}_{}", ip.spacecraft, ip.instrument)
}

/// Screen the archive (taking the screenings the catalogue and the run's screening
/// tasks keep, [`screening::known`]), plan each instrument's orbits, the instruments
/// in parallel, and cut the work into tasks.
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
    let p = &cfg.plan;
    if p.offsets_block_orbits == 0
        || p.fits_task_blocks == 0
        || p.products_block_days == 0
        || p.merge_task_fragments == 0
    {
        return Err(PipelineError::Plan(
            "plan.offsets_block_orbits, plan.fits_task_blocks, plan.products_block_days and plan.merge_task_fragments must be at least 1".into(),
        ));
    }
    let abs = |p: &Path| std::path::absolute(p).map_err(|e| crate::io::IoError::io(p, e));
    let l1_root = abs(&archive.root)?;
    let out = abs(out)?;
    // Screenings a `reprocess` of this tree kept, and the screening tasks' results
    // (the plan writes nothing).
    let known = screening::known(&out);
    let keys: Vec<(Spacecraft, Instrument)> = archive
        .days
        .keys()
        .copied()
        .filter(|&(sc, inst)| (opts.select)(sc, inst))
        .collect();
    let range = (opts.from, opts.to);
    let instruments = keys
        .par_iter()
        .map(|&(sc, inst)| plan_instrument(archive, sc, inst, cfg, range, &known))
        .collect::<Result<Vec<_>, _>>()?;
    let mut plan = Plan {
        schema: PLAN_SCHEMA.into(),
        run_id: String::new(),
        l1_root,
        out,
        config: cfg.clone(),
        recorded_command: opts.run.command_line.clone(),
        from: opts.from,
        to: opts.to,
        source_date_epoch: opts.run.fixed_time.map(|t| t.timestamp().to_string()),
        instruments,
        tasks: Vec::new(),
    };
    plan.tasks = cut_tasks(&plan, archive)?;
    check_writes(&plan.tasks)?;
    let text = serde_json::to_string(&plan.compact())
        .map_err(|e| PipelineError::Plan(format!("plan: {e}")))?;
    plan.run_id = crate::io::hash::sha256_hex(text.as_bytes())[..12].to_string();
    Ok(plan)
}

/// One instrument of the plan: its screening and its orbits.
fn plan_instrument(
    archive: &Archive,
    sc: Spacecraft,
    inst: Instrument,
    cfg: &Config,
    (from, to): (Option<NaiveDate>, Option<NaiveDate>),
    known: &crate::catalogue::Known,
) -> Result<InstrumentPlan, PipelineError> {
    let s = super::screen::screen(archive, sc, inst, Some(known));
    let (screened, input) = (s.archive, s.check);
    let days = screened.days.get(&(sc, inst)).cloned().unwrap_or_default();
    let mut ip = InstrumentPlan {
        spacecraft: sc,
        instrument: inst,
        days: Vec::new(),
        prior: archive
            .priors
            .get(&(sc, inst))
            .map(|p| rel_l1(&archive.root, &p.path)),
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
        let ranged = from.is_some() || to.is_some();
        let (sel, limit) = if ranged {
            let data = super::reprocess::data_span(&days);
            let (f, l) = super::reprocess::select_orbits(&plan, data, from, to)?;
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
            .filter(|d| from.is_none_or(|a| *d >= a) && to.is_none_or(|b| *d <= b))
            .collect();
        Ok(())
    })();
    if let Err(e) = r {
        ip.error = Some(e.to_string());
    }
    Ok(ip)
}

/// The tasks of `plan`'s instruments (its `tasks` are not read): the work stages'
/// blocks, then [`end_tasks`]. `archive` gives the priors' paths.
pub fn cut_tasks(plan: &Plan, archive: &Archive) -> Result<Vec<Task>, PipelineError> {
    cut::cut_tasks(plan, archive)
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
    pub fn stage(&self, stage: Stage) -> Vec<&Task> {
        self.tasks.iter().filter(|t| t.stage() == stage).collect()
    }

    pub fn task(&self, stage: Stage, index: usize) -> Result<&Task, PipelineError> {
        let v = self.stage(stage);
        v.get(index).copied().ok_or_else(|| {
            PipelineError::Plan(format!(
                "stage {stage} has {} task(s): no index {index}",
                v.len()
            ))
        })
    }

    /// The plan without its tasks' `reads`, `writes` and `waits_for` (what
    /// `plan.json` holds; [`Plan::task_lists`] go to `tasks.json`).
    pub fn compact(&self) -> Plan {
        let mut p = self.clone();
        for t in &mut p.tasks {
            t.reads = Vec::new();
            t.writes = Vec::new();
            t.waits_for = Vec::new();
        }
        p
    }

    /// Each task's id with what it reads, writes and waits for.
    pub fn task_lists(&self) -> serde_json::Value {
        serde_json::Value::Array(
            self.tasks
                .iter()
                .map(|t| {
                    serde_json::json!({
                        "id": t.id, "reads": t.reads, "writes": t.writes, "waits_for": t.waits_for,
                    })
                })
                .collect(),
        )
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

    /// The shard a merge or reconcile task leaves for the fold.
    pub fn shard_path(&self, task_id: &str) -> PathBuf {
        self.run_dir()
            .join("shards")
            .join(format!("{task_id}.sqlite"))
    }

    /// The fit file of the final table's block from `first_day` (a fits task's).
    pub fn fit_path(&self, sc: Spacecraft, inst: Instrument, first_day: NaiveDate) -> PathBuf {
        self.run_dir()
            .join("fits")
            .join(format!("{sc}_{inst}_{}.json", first_day.format("%Y%m%d")))
    }

    /// Where a block whose final table cannot be made is marked (its fits or
    /// tables task says why): the instrument then gets no L2, as in `reprocess`.
    pub fn no_final_dir(&self) -> PathBuf {
        self.run_dir().join("no-final")
    }

    pub fn no_final_path(&self, sc: Spacecraft, inst: Instrument, first_day: NaiveDate) -> PathBuf {
        self.no_final_dir()
            .join(format!("{sc}_{inst}_{}.txt", first_day.format("%Y%m%d")))
    }

    /// The run report the fold writes.
    pub fn report_path(&self) -> PathBuf {
        self.run_dir().join("report.json")
    }

    pub fn read(path: &Path) -> Result<Plan, PipelineError> {
        let fix = "make it again with `fgmcal plan`";
        let p: Plan = read_json(path, "a plan of this fgmcal", fix)?;
        check_schema(path, "plan", &p.schema, PLAN_SCHEMA, fix)?;
        Ok(p)
    }
}

/// The JSON file at `path`, else an error that it is not `what`, with `fix`.
pub(super) fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &str,
    fix: &str,
) -> Result<T, PipelineError> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::io::IoError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| {
        PipelineError::Plan(format!("{}: not {what} ({e}); fix: {fix}", path.display()))
    })
}

/// An error unless the file at `path`, a `kind`, has schema `want`.
pub(super) fn check_schema(
    path: &Path,
    kind: &str,
    got: &str,
    want: &str,
    fix: &str,
) -> Result<(), PipelineError> {
    if got == want {
        return Ok(());
    }
    Err(PipelineError::Plan(format!(
        "{}: {kind} schema {got}, this fgmcal reads {want}; fix: {fix}",
        path.display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(id: &str, writes: &[&str]) -> Task {
        Task {
            index: 0,
            id: id.into(),
            instrument: Some(0),
            kind: TaskKind::Fold,
            l1_days: Vec::new(),
            cost: TaskCost::default(),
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

    #[test]
    fn stages_read_back_and_unknown_ones_are_named() {
        for s in Stage::ALL {
            assert_eq!(s.as_str().parse::<Stage>().unwrap(), s);
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{s}\""));
        }
        let e = "merges".parse::<Stage>().unwrap_err().to_string();
        assert!(
            e.contains("unknown stage `merges`") && e.contains("reconcile"),
            "{e}"
        );
    }

    #[test]
    fn tasks_read_as_plans_have_always_held_them() {
        let d = |s: &str| s.parse::<NaiveDate>().unwrap();
        // `stage` first, as plans written before `TaskKind` hold it.
        let text = r#"[
            {"stage":"offsets","index":0,"id":"o","instrument":0,"orbits":[7,8]},
            {"stage":"fits","index":0,"id":"f","instrument":0,"blocks":["2015-09-01","2015-09-15"]},
            {"stage":"tables","index":0,"id":"t","instrument":0,"blocks":["2015-09-01"]},
            {"stage":"products","index":0,"id":"p","instrument":0,"days":["2015-09-02","2015-09-03"],"tasks":[0,1]},
            {"stage":"merge","index":0,"id":"m","instrument":0,"merges":"tables","tasks":[3]},
            {"stage":"reconcile","index":0,"id":"r","instrument":null,"tasks":[0],"dir":"mms1/fgm"},
            {"stage":"fold","index":0,"id":"fold","instrument":null}
        ]"#;
        let tasks: Vec<Task> = serde_json::from_str(text).unwrap();
        let kinds: Vec<&TaskKind> = tasks.iter().map(|t| &t.kind).collect();
        assert_eq!(
            kinds,
            [
                &TaskKind::Offsets { orbits: vec![7, 8] },
                &TaskKind::Fits {
                    blocks: vec![d("2015-09-01"), d("2015-09-15")]
                },
                &TaskKind::Tables {
                    block: d("2015-09-01")
                },
                &TaskKind::Products {
                    days: (d("2015-09-02"), d("2015-09-03")),
                    tasks: vec![0, 1]
                },
                &TaskKind::Merge {
                    merges: Stage::Tables,
                    tasks: vec![3]
                },
                &TaskKind::Reconcile {
                    tasks: vec![0],
                    dir: "mms1/fgm".into()
                },
                &TaskKind::Fold,
            ]
        );
        let stages: Vec<Stage> = tasks.iter().map(Task::stage).collect();
        assert_eq!(stages, Stage::ALL);
        // Written back: the same fields, with the same values.
        let back: Vec<serde_json::Value> =
            serde_json::from_str(&serde_json::to_string(&tasks).unwrap()).unwrap();
        let mut old: Vec<serde_json::Value> = serde_json::from_str(text).unwrap();
        for v in &mut old {
            v["cost"] = serde_json::to_value(TaskCost::default()).unwrap();
        }
        assert_eq!(back, old);
        // A tables task has one block.
        let two = r#"{"stage":"tables","index":0,"id":"t","instrument":0,"blocks":["2015-09-01","2015-09-15"]}"#;
        let e = serde_json::from_str::<Task>(two).unwrap_err().to_string();
        assert!(e.contains("a tables task has one block, not 2"), "{e}");
    }
}
