//! Cutting a plan into tasks: the work stages' blocks, the merge tasks of each
//! stage and instrument, a reconcile task per directory of the output tree, the
//! fold; each task with its cost-model estimate (`plan.cost`, docs/cluster.md).

use super::{pair, rel_l1, InstrumentPlan, Plan, Stage, Task, TaskCost, TaskKind};
use crate::io::dataset::Format;
use crate::l1::Archive;
use crate::orbit::Orbit;
use crate::pipeline::tables;
use crate::pipeline::{CostConfig, PipelineError};
use crate::products::{dynoff, Level};
use crate::types::Spacecraft;
use chrono::NaiveDate;
use std::collections::BTreeSet;
use std::path::Path;

/// The L1 files (relative paths) of the days from `a` to `b` with one day around.
fn l1_reads(ip: &InstrumentPlan, a: NaiveDate, b: NaiveDate) -> Vec<String> {
    let (a, b) = (a.pred_opt().unwrap_or(a), b.succ_opt().unwrap_or(b));
    ip.days
        .iter()
        .filter(|d| d.date >= a && d.date <= b)
        .map(|d| format!("l1:{}", d.path))
        .collect()
}

/// The span of days from `a` to `b` with one day around (what [`l1_reads`] lists).
fn around(a: NaiveDate, b: NaiveDate) -> (NaiveDate, NaiveDate) {
    (a.pred_opt().unwrap_or(a), b.succ_opt().unwrap_or(b))
}

pub(super) fn utc_day(t: i64) -> NaiveDate {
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

/// L1 vectors of the days from `a` to `b` (inclusive), and the most of one day.
fn vectors(ip: &InstrumentPlan, a: NaiveDate, b: NaiveDate) -> (u64, u64) {
    let v: Vec<u64> = ip
        .input
        .samples
        .range(a..=b)
        .map(|(_, n)| *n as u64)
        .collect();
    (v.iter().sum(), v.iter().copied().max().unwrap_or(0))
}

/// µs per vector of writing one product file in `f`.
fn format_us(c: &CostConfig, f: Format) -> f64 {
    match f {
        Format::Nc => c.nc_us_per_vector,
        Format::Cdf => c.cdf_us_per_vector,
        Format::H5 => c.h5_us_per_vector,
    }
}

/// The directories `<sc>/<name>` of the output tree at `out`, live or under
/// `superseded/` (what reconcile tasks list besides the planned instruments').
pub fn tree_dirs(out: &Path) -> BTreeSet<String> {
    let mut v = BTreeSet::new();
    for root in [out.to_path_buf(), out.join("superseded")] {
        let Ok(rd) = std::fs::read_dir(&root) else {
            continue;
        };
        for sc in rd.flatten() {
            let name = sc.file_name().to_string_lossy().into_owned();
            if name.parse::<Spacecraft>().is_err() || !sc.path().is_dir() {
                continue;
            }
            let Ok(sub) = std::fs::read_dir(sc.path()) else {
                continue;
            };
            for d in sub.flatten() {
                if d.path().is_dir() {
                    v.insert(format!("{name}/{}", d.file_name().to_string_lossy()));
                }
            }
        }
    }
    v
}

fn new_task(kind: TaskKind, index: usize, id: String, instrument: Option<usize>) -> Task {
    Task {
        index,
        id,
        instrument,
        kind,
        l1_days: Vec::new(),
        cost: TaskCost::default(),
        reads: Vec::new(),
        writes: Vec::new(),
        waits_for: Vec::new(),
    }
}

/// The tasks of every work stage, by stage.
struct Work {
    offsets: Vec<Task>,
    fits: Vec<Task>,
    tabs: Vec<Task>,
    products: Vec<Task>,
}

pub(super) fn cut_tasks(plan: &Plan, archive: &Archive) -> Result<Vec<Task>, PipelineError> {
    let mut w = Work {
        offsets: Vec::new(),
        fits: Vec::new(),
        tabs: Vec::new(),
        products: Vec::new(),
    };
    for (k, ip) in plan.instruments.iter().enumerate() {
        if ip.error.is_none() {
            cut_instrument(plan, archive, k, ip, &mut w)?;
        }
    }
    let mut all: Vec<Task> = w
        .offsets
        .into_iter()
        .chain(w.fits)
        .chain(w.tabs)
        .chain(w.products)
        .collect();
    let ends = end_tasks(plan, &all);
    all.extend(ends);
    Ok(all)
}

/// The merge tasks of the work tasks `work` (every work stage's, in stage order),
/// a reconcile task per directory of the tree, and the fold.
pub fn end_tasks(plan: &Plan, work: &[Task]) -> Vec<Task> {
    let merges = merge_tasks(plan, work);
    let reconciles = reconcile_tasks(plan, &merges);
    let c = &plan.config.plan.cost;
    let mut fold = new_task(TaskKind::Fold, 0, "fold".into(), None);
    fold.cost.entries = merges.iter().map(|t| t.cost.entries).sum();
    fold.cost.cpu_s = c.task_s + fold.cost.entries as f64 * c.fold_ms_per_entry * 1e-3;
    for t in merges.iter().chain(&reconciles) {
        fold.reads
            .push(format!("out:slurm/<run-id>/shards/{}.sqlite", t.id));
    }
    fold.waits_for = reconciles.iter().map(|t| t.id.clone()).collect();
    fold.writes = vec![
        "out:catalogue.sqlite".into(),
        "out:slurm/<run-id>/report.json".into(),
    ];
    merges
        .into_iter()
        .chain(reconciles)
        .chain(std::iter::once(fold))
        .collect()
}

fn frag(id: &str) -> String {
    format!("out:slurm/<run-id>/fragments/{id}.json")
}

fn ymd(d: NaiveDate) -> String {
    d.format("%Y%m%d").to_string()
}

/// The work stages' tasks of instrument `k`.
fn cut_instrument(
    plan: &Plan,
    archive: &Archive,
    k: usize,
    ip: &InstrumentPlan,
    w: &mut Work,
) -> Result<(), PipelineError> {
    let cfg = &plan.config;
    let c = &cfg.plan.cost;
    let (sc, inst) = (ip.spacecraft, ip.instrument);
    let prior = archive
        .priors
        .get(&(sc, inst))
        .map(|p| format!("l1:{}", rel_l1(&archive.root, &p.path)))
        .unwrap_or_else(|| format!("l1:{sc}/{inst}/cal/<missing prior>"));
    let dyn_dir = format!("out:{sc}/{inst}/offsets");
    let dyn_of = |o: &Orbit| format!("{dyn_dir}/{}", dynoff::file_name(sc, inst, o.number, "*"));
    let cal_of = |d: NaiveDate| format!("out:{sc}/{inst}/cal/{sc}_{inst}_cal_{}_v*.csv", ymd(d));
    let fit_of = |d: NaiveDate| format!("out:slurm/<run-id>/fits/{}_{}.json", pair(ip), ymd(d));
    // The offsets task of each orbit.
    let mut off_of: std::collections::BTreeMap<i64, String> = Default::default();
    for block in ip.orbits.chunks(cfg.plan.offsets_block_orbits) {
        let id = format!("offsets-{}-{:04}", pair(ip), w.offsets.len());
        let (a, b) = (
            utc_day(block[0].start_tt2000_ns),
            utc_day(block[block.len() - 1].end_tt2000_ns),
        );
        let orbits = block.iter().map(|o| o.number).collect();
        let kind = TaskKind::Offsets { orbits };
        let mut t = new_task(kind, w.offsets.len(), id.clone(), Some(k));
        t.l1_days = vec![around(a, b)];
        t.reads = l1_reads(ip, a, b);
        t.reads.push(prior.clone());
        t.writes = block.iter().map(dyn_of).collect();
        t.writes.push(frag(&id));
        let (v, unit) = vectors(ip, a, b);
        t.cost = TaskCost {
            cpu_s: c.task_s + v as f64 * c.offsets_us_per_vector * 1e-6,
            vectors: v,
            unit_vectors: unit,
            entries: block.len() as u64,
        };
        for o in block {
            off_of.insert(o.number, id.clone());
        }
        w.offsets.push(t);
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
    let edge_spans: Vec<(NaiveDate, NaiveDate)> = [ip.days.first(), ip.days.last()]
        .into_iter()
        .flatten()
        .map(|d| (d.date, d.date))
        .collect();
    // The fits task of each final block.
    let mut fits_of: Vec<String> = Vec::with_capacity(finals.len());
    for (g, group) in finals.chunks(cfg.plan.fits_task_blocks).enumerate() {
        let first = g * cfg.plan.fits_task_blocks;
        let id = format!("fits-{}-{}", pair(ip), ymd(group[0].0));
        let fitted = fitted_on(group[0].1, group[group.len() - 1].2);
        let blocks = group.iter().map(|b| b.0).collect();
        let kind = TaskKind::Fits { blocks };
        let mut t = new_task(kind, w.fits.len(), id.clone(), Some(k));
        if let (Some(a), Some(b)) = (fitted.first(), fitted.last()) {
            let (a, b) = (utc_day(a.start_tt2000_ns), utc_day(b.end_tt2000_ns));
            t.reads = l1_reads(ip, a, b);
            t.l1_days.push(around(a, b));
        }
        t.reads.extend(edge_days.iter().cloned());
        t.l1_days.extend(edge_spans.iter().copied());
        t.reads.push(prior.clone());
        // The reuse decision takes the stored blocks up to two away, and their
        // parents.
        let window = &finals[first.saturating_sub(2)..(first + group.len() + 2).min(finals.len())];
        let near = fitted_on(window[0].1, window[window.len() - 1].2);
        t.reads.extend(near.iter().map(dyn_of));
        // The offsets tasks of the orbits it reads.
        t.waits_for = near
            .iter()
            .filter_map(|o| off_of.get(&o.number).cloned())
            .collect();
        t.waits_for.dedup();
        t.reads.extend(window.iter().map(|b| cal_of(b.0)));
        t.reads.sort();
        t.reads.dedup();
        t.writes = group.iter().map(|b| fit_of(b.0)).collect();
        t.writes.push(frag(&id));
        t.cost.cpu_s = c.task_s + fitted.len() as f64 * c.fits_s_per_orbit;
        fits_of.extend(group.iter().map(|_| id.clone()));
        w.fits.push(t);
    }
    // The tables task of each block.
    let mut tab_ids = Vec::with_capacity(finals.len());
    for (j, b) in finals.iter().enumerate() {
        let id = format!("tables-{}-{}", pair(ip), ymd(b.0));
        let kind = TaskKind::Tables { block: b.0 };
        let mut t = new_task(kind, w.tabs.len(), id.clone(), Some(k));
        t.reads = vec![prior.clone()];
        // The orbits in force in the block (and those before them back to the
        // last with a preliminary value of its own).
        t.reads.extend(
            ip.orbits
                .iter()
                .filter(|o| o.start_tt2000_ns < b.2 && o.end_tt2000_ns > b.1)
                .map(dyn_of),
        );
        // Every block is a final and a preliminary one: it waits for its own and
        // its neighbours' fits.
        let near = j.saturating_sub(1)..(j + 2).min(finals.len());
        t.reads
            .extend(finals[near.clone()].iter().map(|f| fit_of(f.0)));
        t.waits_for = fits_of[near].to_vec();
        t.waits_for.dedup();
        t.writes = vec![format!("{} (preliminary, final)", cal_of(b.0)), frag(&id)];
        t.cost = TaskCost {
            cpu_s: c.task_s + c.tables_s_per_block,
            entries: 2,
            ..TaskCost::default()
        };
        tab_ids.push((b.1, b.2, w.tabs.len()));
        w.tabs.push(t);
    }
    let levels: Vec<Level> = if inst == cfg.products.survey_instrument {
        vec![Level::L2pre, Level::L2]
    } else {
        vec![Level::L2pre]
    };
    let formats: Vec<&str> = cfg.products.formats.iter().map(|f| f.ext()).collect();
    let per_vector = c.products_us_per_vector
        + levels.len() as f64
            * cfg
                .products
                .formats
                .iter()
                .map(|f| format_us(c, *f))
                .sum::<f64>();
    for block in ip.product_days.chunks(cfg.plan.products_block_days) {
        let id = format!("products-{}-{:04}", pair(ip), w.products.len());
        let (a, b) = (block[0], block[block.len() - 1]);
        // The tables tasks of the blocks its days (and a day around) lie in.
        let near = covering_tables(&tab_ids, a, b);
        let kind = TaskKind::Products {
            days: (a, b),
            tasks: near.clone(),
        };
        let mut t = new_task(kind, w.products.len(), id.clone(), Some(k));
        t.l1_days = vec![around(a, b)];
        t.reads = l1_reads(ip, a, b);
        t.reads
            .push(format!("out:{sc}/{inst}/cal/{sc}_{inst}_cal_*_v*.csv"));
        t.reads.extend(near.iter().map(|&j| frag(&w.tabs[j].id)));
        t.waits_for = near.iter().map(|&j| w.tabs[j].id.clone()).collect();
        for d in block {
            for l in &levels {
                let who = if *l == Level::L2 {
                    format!("{sc}_fgm")
                } else {
                    format!("{sc}_{inst}")
                };
                t.writes.push(format!(
                    "out:{who}_{}_{}_v*.{{{}}}",
                    l.as_str(),
                    d.format("%Y%m%d"),
                    formats.join(",")
                ));
            }
        }
        t.writes.push(frag(&id));
        let (v, unit) = vectors(ip, a, b);
        t.cost = TaskCost {
            cpu_s: c.task_s + v as f64 * per_vector * 1e-6,
            vectors: v,
            unit_vectors: unit,
            entries: (block.len() * levels.len() * formats.len()) as u64,
        };
        w.products.push(t);
    }
    Ok(())
}

/// The tables tasks (block start, end, index in the stage) whose blocks the days
/// from `a` to `b`, and one day on each side, lie in: their indices.
fn covering_tables(tabs: &[(i64, i64, usize)], a: NaiveDate, b: NaiveDate) -> Vec<usize> {
    let day0 = |d: NaiveDate| {
        crate::time::Tt2000::from_date(d)
            .map(|t| t.0)
            .unwrap_or(i64::MIN)
    };
    let t0 = day0(a.pred_opt().unwrap_or(a));
    let t1 = b
        .succ_opt()
        .and_then(|x| x.succ_opt())
        .map_or(i64::MAX, day0);
    tabs.iter()
        .filter(|(s, e, _)| *s < t1 && *e > t0)
        .map(|(_, _, j)| *j)
        .collect()
}

/// The merge tasks: per work stage and instrument, the stage's tasks in chunks of
/// `plan.merge_task_fragments`; a stage's merges are consecutive.
fn merge_tasks(plan: &Plan, work: &[Task]) -> Vec<Task> {
    let c = &plan.config.plan.cost;
    let per = plan.config.plan.merge_task_fragments;
    let mut v: Vec<Task> = Vec::new();
    for stage in Stage::WORK {
        for (k, ip) in plan.instruments.iter().enumerate() {
            let mine: Vec<&Task> = work
                .iter()
                .filter(|t| t.stage() == stage && t.instrument == Some(k))
                .collect();
            for (n, chunk) in mine.chunks(per).enumerate() {
                let id = format!("merge-{stage}-{}-{n:04}", pair(ip));
                let kind = TaskKind::Merge {
                    merges: stage,
                    tasks: chunk.iter().map(|t| t.index).collect(),
                };
                let mut t = new_task(kind, v.len(), id.clone(), Some(k));
                t.reads = chunk.iter().map(|t| frag(&t.id)).collect();
                t.waits_for = chunk.iter().map(|t| t.id.clone()).collect();
                t.writes = vec![format!("out:slurm/<run-id>/shards/{id}.sqlite")];
                t.cost.entries = chunk.iter().map(|t| t.cost.entries).sum();
                t.cost.cpu_s = c.task_s
                    + t.cost.entries as f64 * c.merge_ms_per_entry * 1e-3
                    + chunk.len() as f64 * c.merge_ms_per_fragment * 1e-3;
                v.push(t);
            }
        }
    }
    v
}

/// One reconcile task per directory `<sc>/<name>` of the tree: the planned
/// instruments' own (which report them), `<sc>/fgm` of the survey instrument's L2,
/// and those already in the tree.
fn reconcile_tasks(plan: &Plan, merges: &[Task]) -> Vec<Task> {
    let c = &plan.config.plan.cost;
    let survey = plan.config.products.survey_instrument;
    let mut dirs = tree_dirs(&plan.out);
    for ip in &plan.instruments {
        dirs.insert(format!("{}/{}", ip.spacecraft, ip.instrument));
        if ip.instrument == survey {
            dirs.insert(format!("{}/fgm", ip.spacecraft));
        }
    }
    let mut v: Vec<Task> = Vec::new();
    for dir in dirs {
        let (sc, name) = dir.split_once('/').unwrap_or((dir.as_str(), ""));
        // The instrument whose directory this is, and those that write into it.
        let owner = plan
            .instruments
            .iter()
            .position(|ip| ip.spacecraft.to_string() == sc && ip.instrument.to_string() == name);
        let writers: Vec<usize> = (0..plan.instruments.len())
            .filter(|&k| {
                let ip = &plan.instruments[k];
                ip.spacecraft.to_string() == sc
                    && (ip.instrument.to_string() == name
                        || (name == "fgm" && ip.instrument == survey))
            })
            .collect();
        let id = format!("reconcile-{}", dir.replace('/', "-"));
        let mine: Vec<&Task> = merges
            .iter()
            .filter(|m| m.instrument.is_some_and(|k| writers.contains(&k)))
            .collect();
        let kind = TaskKind::Reconcile {
            tasks: mine.iter().map(|m| m.index).collect(),
            dir: dir.clone(),
        };
        let mut t = new_task(kind, v.len(), id.clone(), owner);
        t.reads = vec![format!("out:{dir}/"), format!("out:superseded/{dir}/")];
        t.reads.extend(
            mine.iter()
                .map(|m| format!("out:slurm/<run-id>/shards/{}.sqlite", m.id)),
        );
        t.waits_for = mine.iter().map(|m| m.id.clone()).collect();
        t.writes = vec![format!("out:slurm/<run-id>/shards/{id}.sqlite")];
        t.cost.entries = mine.iter().map(|m| m.cost.entries).sum();
        t.cost.cpu_s = c.task_s + t.cost.entries as f64 * c.reconcile_ms_per_file * 1e-3;
        v.push(t);
    }
    v
}
