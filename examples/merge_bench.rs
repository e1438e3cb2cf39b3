//! The end of a cluster run at the mission's size, simulated (`make bench-cluster`,
//! docs/cluster.md): a plan cut by the real cutter for 8 instruments over as many
//! days as give N fragment records (products and offsets products, in the mission's
//! mix: L2pre of 8 instruments and L2 of 4 spacecraft in NetCDF-4 and CDF, an
//! offsets product per orbit of about 2 days; the tables' entries come on top), its
//! tasks' fragments written with records made from a real run's, every file they
//! name present (empty; the tables hard links of a real table), then the merge
//! tasks, the reconcile tasks and the fold run one after the other, each timed.
//! Also the plan's size, its read time, the job arrays it makes at
//! `--max-array-size 1000` with their `--time`/`--mem`, and the single-process
//! merge this replaces (`catalogue::fragment::fold` over every entry, then the
//! whole tree reconciled), for comparison.
//!
//! Usage: merge_bench N WORK FRAGMENTS_DIR TABLE_CSV [--old]
//!   FRAGMENTS_DIR: `<out>/slurm/<run>/fragments` of a real cluster run (templates)
//!   TABLE_CSV: a real final table block (hard-linked for every table entry)
//! Prints one JSON object.

use chrono::NaiveDate;
use fgmcal::catalogue::fragment::{FragmentBody, FragmentEntry};
use fgmcal::l1::{Archive, DayFile};
use fgmcal::pipeline::graph::jobs::{jobs, slurm_time};
use fgmcal::pipeline::graph::{
    cut_tasks, run_task, Fragment, InstrumentPlan, JobLimits, Plan, PlannedDay, Stage, Task,
    TaskKind, TaskOutcome, TaskRun, FRAGMENT_SCHEMA, PLAN_SCHEMA,
};
use fgmcal::pipeline::screen::InputCheck;
use fgmcal::pipeline::Config;
use fgmcal::provenance::InputRef;
use fgmcal::types::{Instrument, Orbit, Spacecraft};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Vectors of one instrument-day at the mission's mean (40 G over 8 × 4100).
const DAY_VECTORS: usize = 1_220_000;
/// Orbits per day (about 2000 per instrument over about 4100 days).
const ORBITS_PER_DAY: f64 = 2000.0 / 4100.0;
/// Fragment records per mission day: L2pre 8 × 2, L2 4 × 2, offsets 8 × 0.49.
const RECORDS_PER_DAY: f64 = 16.0 + 8.0 + 8.0 * ORBITS_PER_DAY;

fn cpu() -> f64 {
    // SAFETY: getrusage writes only into the struct given.
    let mut r: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut r) };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(r.ru_utime) + s(r.ru_stime)
}

fn ns(d: NaiveDate) -> i64 {
    fgmcal::time::Tt2000::from_date(d).map(|t| t.0).unwrap()
}

/// Templates from a real run's fragments: an offsets entry, an L2pre and an L2
/// entry, a products report's day.
struct Templates {
    offsets: serde_json::Value,
    l2pre: serde_json::Value,
    l2: serde_json::Value,
    day: serde_json::Value,
    table: FragmentEntry,
}

fn templates(dir: &Path) -> Templates {
    let mut offsets = None;
    let (mut l2pre, mut l2, mut day, mut table) = (None, None, None, None);
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    names.sort();
    for p in names {
        let f: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        for e in f["entries"].as_array().unwrap() {
            let e: FragmentEntry = serde_json::from_value(e.clone()).unwrap();
            match &e.body {
                FragmentBody::Record(t) => {
                    let r: serde_json::Value = serde_json::from_str(t).unwrap();
                    if e.path.contains("/offsets/") {
                        offsets.get_or_insert(r);
                    } else if e.path.contains("_l2pre_") {
                        l2pre.get_or_insert(r);
                    } else {
                        l2.get_or_insert(r);
                    }
                }
                FragmentBody::Table { kind, .. } if kind == "final" => {
                    table.get_or_insert(e.clone());
                }
                _ => {}
            }
        }
        if let Some(d) = f["report"]["products"]["l2pre"].get(0) {
            day.get_or_insert(d.clone());
        }
    }
    Templates {
        offsets: offsets.expect("no offsets entry in the templates"),
        l2pre: l2pre.expect("no L2pre entry"),
        l2: l2.expect("no L2 entry"),
        day: day.expect("no products report"),
        table: table.expect("no final table entry"),
    }
}

fn sha(s: &str) -> String {
    fgmcal::io::hash::sha256_hex(s.as_bytes())
}

/// The synthetic mission plan: `days` days of 8 instruments.
fn plan(work: &Path, days: usize) -> (Plan, Archive) {
    let d0 = NaiveDate::from_ymd_opt(2015, 9, 1).unwrap();
    let cfg = Config::default();
    let mut archive = Archive {
        root: work.join("l1"),
        ..Default::default()
    };
    let mut instruments = Vec::new();
    let orbit_ns = (86_400e9 / ORBITS_PER_DAY) as i64;
    for sc in Spacecraft::ALL {
        for inst in [Instrument::Afg, Instrument::Dfg] {
            let dates: Vec<NaiveDate> = (0..days)
                .map(|i| d0 + chrono::Duration::days(i as i64))
                .collect();
            let mut input = InputCheck::default();
            let mut pdays = Vec::new();
            let mut dmap = BTreeMap::new();
            for d in &dates {
                let path = format!(
                    "{sc}/{inst}/srvy/l1/{}/{sc}_{inst}_srvy_l1_{}_v1.0.0.nc",
                    d.format("%Y/%m"),
                    d.format("%Y%m%d")
                );
                input.samples.insert(*d, DAY_VECTORS);
                dmap.insert(
                    *d,
                    DayFile {
                        path: archive.root.join(&path),
                        version: "1.0.0".parse().unwrap(),
                    },
                );
                pdays.push(PlannedDay {
                    date: *d,
                    path,
                    size: 15_000_000,
                    mtime_ns: 0,
                });
            }
            input.files_checked = days;
            input.files_accepted = days;
            archive.days.insert((sc, inst), dmap);
            archive.priors.insert(
                (sc, inst),
                DayFile {
                    path: archive
                        .root
                        .join(format!("{sc}/{inst}/cal/{sc}_{inst}_prior_cal_v1.0.0.csv")),
                    version: "1.0.0".parse().unwrap(),
                },
            );
            let t0 = ns(d0) + 3 * 3_600_000_000_000;
            let n = ((days as f64 * ORBITS_PER_DAY) as i64 - 1).max(1);
            let orbits = (0..n)
                .map(|k| Orbit {
                    number: 100 + k,
                    start_tt2000_ns: t0 + k * orbit_ns,
                    end_tt2000_ns: t0 + (k + 1) * orbit_ns,
                })
                .collect();
            instruments.push(InstrumentPlan {
                spacecraft: sc,
                instrument: inst,
                days: pdays,
                prior: Some(format!("{sc}/{inst}/cal/{sc}_{inst}_prior_cal_v1.0.0.csv")),
                input,
                orbits,
                limit: None,
                product_days: dates,
                notes: Vec::new(),
                error: None,
            });
        }
    }
    let plan = Plan {
        schema: PLAN_SCHEMA.into(),
        run_id: "bench".into(),
        l1_root: archive.root.clone(),
        out: work.join("out"),
        config: cfg,
        recorded_command: vec!["fgmcal".into(), "reprocess".into()],
        from: None,
        to: None,
        source_date_epoch: None,
        instruments,
        tasks: Vec::new(),
    };
    (plan, archive)
}

/// An empty file at `out/rel` (a hard link of `table` for a table); its entry.
fn file(out: &Path, rel: &str, table: Option<&Path>, body: FragmentBody) -> FragmentEntry {
    let p = out.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    match table {
        Some(t) => std::fs::hard_link(t, &p).unwrap(),
        None => drop(std::fs::File::create(&p).unwrap()),
    }
    let m = std::fs::metadata(&p).unwrap();
    use std::os::unix::fs::MetadataExt;
    FragmentEntry {
        path: rel.to_string(),
        sha256: sha(rel),
        size: m.len(),
        mtime_ns: m.mtime() * 1_000_000_000 + m.mtime_nsec(),
        body,
    }
}

fn l1_input(sc: Spacecraft, inst: Instrument, d: NaiveDate) -> InputRef {
    let path = format!(
        "{sc}/{inst}/srvy/l1/{}/{sc}_{inst}_srvy_l1_{}_v1.0.0.nc",
        d.format("%Y/%m"),
        d.format("%Y%m%d")
    );
    InputRef {
        sha256: sha(&path),
        path,
        size: 15_000_000,
        data_version: "1.0.0".into(),
    }
}

/// Every work task's fragment, its files in place. Returns the records written.
fn fragments(plan: &Plan, t: &Templates, table_csv: &Path) -> (usize, usize) {
    let out = &plan.out;
    let (mut records, mut tables) = (0, 0);
    let frag = |task: &Task, entries: Vec<FragmentEntry>, report: serde_json::Value| {
        let f = json!({
            "schema": FRAGMENT_SCHEMA, "run_id": plan.run_id, "task": task.id,
            "entries": entries, "run_files": [], "report": report,
        });
        let p = plan.fragment_path(&task.id);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, serde_json::to_vec(&f).unwrap()).unwrap();
    };
    let base = json!({"orbits":0,"intervals":0,"good":0,"offsets_written":0,"offsets_skipped":0,
        "tables_written":0,"blocks_fitted":0,"blocks_reused":0,"preliminary_tables":[],"final_tables":[],
        "pre_parents":[],"final_parents":[],"products":{},"seconds":0.5,"errors":[]});
    for task in plan.tasks.iter().filter(|x| x.stage().is_work()) {
        let ip = &plan.instruments[task.instrument.unwrap()];
        let (sc, inst) = (ip.spacecraft, ip.instrument);
        let mut rep = base.clone();
        let mut entries = Vec::new();
        match &task.kind {
            TaskKind::Offsets { orbits } => {
                for &n in orbits {
                    let rel =
                        format!("{sc}/{inst}/offsets/{sc}_{inst}_offsets_orbit{n:05}_v1.0.0.nc");
                    let mut r = t.offsets.clone();
                    r["orbits"] = json!([n]);
                    let inputs: Vec<InputRef> = (0..3)
                        .map(|k| {
                            l1_input(
                                sc,
                                inst,
                                ip.product_days[(n as usize * 2 + k) % ip.product_days.len()],
                            )
                        })
                        .collect();
                    r["inputs"] = json!(inputs);
                    entries.push(file(out, &rel, None, FragmentBody::Record(r.to_string())));
                }
                rep["orbits"] = json!(orbits.len());
                rep["offsets_written"] = json!(orbits.len());
            }
            TaskKind::Fits { blocks } => rep["blocks_fitted"] = json!(blocks.len()),
            TaskKind::Tables { block } => {
                let b = block.format("%Y%m%d");
                for (v, kind) in [("1.1.0", "preliminary"), ("1.2.0", "final")] {
                    let rel = format!("{sc}/{inst}/cal/{sc}_{inst}_cal_{b}_v{v}.csv");
                    let mut body = t.table.body.clone();
                    if let FragmentBody::Table {
                        kind: k, table_id, ..
                    } = &mut body
                    {
                        *k = kind.into();
                        *table_id = format!("{sc}_{inst}_cal");
                    }
                    entries.push(file(out, &rel, Some(table_csv), body));
                    rep[if kind == "final" {
                        "final_tables"
                    } else {
                        "preliminary_tables"
                    }] = json!([out.join(&rel)]);
                }
                rep["tables_written"] = json!(2);
                tables += 2;
            }
            TaskKind::Products { days: (a, z), .. } => {
                let (a, z) = (*a, *z);
                let mut days = Vec::new();
                let mut l2days = Vec::new();
                for d in ip.product_days.iter().filter(|d| **d >= a && **d <= z) {
                    let ymd = d.format("%Y%m%d");
                    let ym = d.format("%Y/%m");
                    let mut levels = vec![(
                        "l2pre",
                        format!("{sc}/{inst}/srvy/l2pre/{ym}/{sc}_{inst}_srvy_l2pre_{ymd}_v1.1.0"),
                        &t.l2pre,
                    )];
                    if inst == Instrument::Afg {
                        levels.push((
                            "l2",
                            format!("{sc}/fgm/srvy/l2/{ym}/{sc}_fgm_srvy_l2_{ymd}_v1.2.0"),
                            &t.l2,
                        ));
                    }
                    for (level, stem, tpl) in levels {
                        let mut r = tpl.clone();
                        let inputs: Vec<InputRef> = (-1..=1)
                            .map(|k| l1_input(sc, inst, *d + chrono::Duration::days(k)))
                            .collect();
                        r["inputs"] = json!(inputs);
                        for tr in r["tables"].as_array_mut().unwrap() {
                            let path = format!(
                                "{sc}/{inst}/cal/{sc}_{inst}_cal_{ymd}_v{}.csv",
                                tr["version"].as_str().unwrap()
                            );
                            tr["sha256"] = json!(sha(&path));
                            tr["path"] = json!(path);
                        }
                        let text = r.to_string();
                        let mut files = Vec::new();
                        for ext in ["nc", "cdf"] {
                            let rel = format!("{stem}.{ext}");
                            files.push(out.join(&rel));
                            entries.push(file(out, &rel, None, FragmentBody::Record(text.clone())));
                        }
                        let mut day = t.day.clone();
                        day["date"] = json!(d);
                        day["files"] = json!(files);
                        if level == "l2" {
                            l2days.push(day)
                        } else {
                            days.push(day)
                        }
                    }
                }
                rep["products"] = json!({"l2pre": days, "l2": l2days});
            }
            TaskKind::Merge { .. } | TaskKind::Reconcile { .. } | TaskKind::Fold => {}
        }
        records += entries
            .iter()
            .filter(|e| matches!(e.body, FragmentBody::Record(_)))
            .count();
        frag(task, entries, rep);
    }
    (records, tables)
}

fn timed(plan: &Plan, stage: Stage, how: &TaskRun) -> (usize, f64, f64, f64, Vec<f64>) {
    let n = plan.stage(stage).len();
    let (t0, c0) = (Instant::now(), cpu());
    let mut each = Vec::with_capacity(n);
    for i in 0..n {
        let t = Instant::now();
        match run_task(plan, stage, i, how) {
            Ok(TaskOutcome::Shard(_)) | Ok(TaskOutcome::Folded(_)) => {}
            Ok(_) => panic!("{stage} {i}: not a shard"),
            Err(e) => panic!("{stage} {i}: {e}"),
        }
        each.push(t.elapsed().as_secs_f64());
    }
    let max = each.iter().copied().fold(0.0, f64::max);
    (n, t0.elapsed().as_secs_f64(), cpu() - c0, max, each)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    assert!(
        a.len() >= 5,
        "usage: merge_bench N WORK FRAGMENTS_DIR TABLE_CSV [--old]"
    );
    let n: usize = a[1].parse().unwrap();
    let work = std::path::absolute(&a[2]).unwrap();
    let old = a.iter().any(|x| x == "--old");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let t = templates(Path::new(&a[3]));
    let table_csv = std::path::absolute(&a[4]).unwrap();
    let days = ((n as f64 / RECORDS_PER_DAY).round() as usize).max(4);

    let (mut plan, archive) = plan(&work, days);
    let t0 = Instant::now();
    plan.tasks = cut_tasks(&plan, &archive).unwrap();
    let cut_s = t0.elapsed().as_secs_f64();
    let text = serde_json::to_vec(&plan.compact()).unwrap();
    let pj = work.join("plan.json");
    std::fs::write(&pj, &text).unwrap();
    let t0 = Instant::now();
    let back = Plan::read(&pj).unwrap();
    let read_s = t0.elapsed().as_secs_f64();
    assert_eq!(back.tasks.len(), plan.tasks.len());
    let count = |s: Stage| plan.stage(s).len();
    let js: Vec<serde_json::Value> = jobs(
        &plan,
        &JobLimits {
            max_array_size: 1000,
            cpus_per_task: 2,
        },
    )
    .iter()
    .map(|j| {
        json!({"job": j.name, "tasks": j.count, "elements": j.elements(), "group": j.group,
            "largest_element_cpu_s": j.cpu_s, "time": slurm_time(j.time_s), "mem_mib": j.mem_mib})
    })
    .collect();

    let t0 = Instant::now();
    let (records, tables) = fragments(&plan, &t, &table_csv);
    let write_s = t0.elapsed().as_secs_f64();
    let how = TaskRun {
        progress: &|_, _| {},
        merge_pause: None,
    };
    let (m_n, m_wall, m_cpu, m_max, mut m_each) = timed(&plan, Stage::Merge, &how);
    let (r_n, r_wall, r_cpu, r_max, mut r_each) = timed(&plan, Stage::Reconcile, &how);
    let (_, f_wall, f_cpu, _, _) = timed(&plan, Stage::Fold, &how);
    let cat = plan.out.join("catalogue.sqlite");
    let cat_bytes = std::fs::metadata(&cat).map(|m| m.len()).unwrap_or(0);
    let products: i64 = rusqlite::Connection::open(&cat)
        .unwrap()
        .query_row("SELECT COUNT(*) FROM products", [], |r| r.get(0))
        .unwrap();
    let mut out = json!({
        "bench": "merge", "records": records, "table_entries": tables, "days": days,
        "catalogue_products": products, "catalogue_bytes": cat_bytes,
        "tasks": {"offsets": count(Stage::Offsets), "fits": count(Stage::Fits), "tables": count(Stage::Tables),
                  "products": count(Stage::Products), "merge": count(Stage::Merge),
                  "reconcile": count(Stage::Reconcile), "fold": count(Stage::Fold)},
        "plan": {"cut_s": cut_s, "bytes": text.len(), "read_s": read_s},
        "jobs_at_1000": js,
        "fragments_written_s": write_s,
        "merge_tasks": {"n": m_n, "wall_s": m_wall, "cpu_s": m_cpu, "max_s": m_max, "median_s": median(&mut m_each)},
        "reconcile_tasks": {"n": r_n, "wall_s": r_wall, "cpu_s": r_cpu, "max_s": r_max, "median_s": median(&mut r_each)},
        "fold": {"wall_s": f_wall, "cpu_s": f_cpu},
    });
    if old {
        // The single-process merge this replaces: every fragment read, every entry
        // folded into a fresh catalogue, then the whole tree reconciled.
        std::fs::remove_file(&cat).unwrap();
        let (t0, c0) = (Instant::now(), cpu());
        let mut entries = Vec::new();
        for task in plan.tasks.iter().filter(|x| x.stage().is_work()) {
            entries.extend(
                Fragment::read(&plan.fragment_path(&task.id))
                    .unwrap()
                    .entries,
            );
        }
        let params = plan.config.recorded_parameters();
        fgmcal::catalogue::fragment::fold(
            &plan.out,
            Some(&plan.l1_root),
            Some(&params),
            "cluster",
            &entries,
        )
        .unwrap();
        out["old_merge"] = json!({"wall_s": t0.elapsed().as_secs_f64(), "cpu_s": cpu() - c0});
    }
    println!("{out}");
    if std::env::var_os("MERGE_BENCH_KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&work);
    }
}
