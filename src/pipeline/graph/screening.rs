//! Screening as array tasks (docs/cluster.md): the L1 files whose screening neither
//! the catalogue nor an earlier screening task keeps go into a batch
//! (`<out>/slurm/screen/<batch-id>/batch.json`); each task of the batch validates
//! and hashes `plan.screen_task_files` of them, as `reprocess` screens a file, and
//! writes their rows to `results/<element>.json`. The plan reads the rows and takes
//! each file whose stamp is the one it was screened under without reading it.

use crate::catalogue::{Known, Screened};
use crate::l1::Archive;
use crate::pipeline::screen::{is_remembered, screen_rows};
use crate::pipeline::{CostConfig, PipelineError};
use crate::types::{Instrument, Spacecraft};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const BATCH_SCHEMA: &str = "fgmcal/screen-batch/1";
pub const RESULTS_SCHEMA: &str = "fgmcal/screen-results/1";

/// `<out>/slurm/screen`.
pub fn screen_dir(out: &Path) -> PathBuf {
    out.join("slurm").join("screen")
}

/// One L1 file to screen.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BatchFile {
    /// Absolute.
    pub path: PathBuf,
    pub size: u64,
}

/// The files a screening submission leaves to its tasks.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScreenBatch {
    pub schema: String,
    pub id: String,
    pub files: Vec<BatchFile>,
    /// Files per task.
    pub per_task: usize,
}

/// A screening row as a task writes it (the catalogue's `l1_screened` row).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Row {
    path: String,
    stamp: crate::io::stamp::FileStamp,
    software: String,
    sha256: String,
    size: u64,
    outcome: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Results {
    schema: String,
    batch: String,
    rows: Vec<Row>,
    /// Wall and CPU time of the task, s.
    #[serde(default)]
    seconds: f64,
    #[serde(default)]
    cpu_s: f64,
}

impl ScreenBatch {
    pub fn dir(&self, out: &Path) -> PathBuf {
        screen_dir(out).join(&self.id)
    }

    pub fn tasks(&self) -> usize {
        self.files.len().div_ceil(self.per_task.max(1))
    }

    /// The files of task `e`.
    pub fn files_of(&self, e: usize) -> &[BatchFile] {
        let a = (e * self.per_task).min(self.files.len());
        &self.files[a..(a + self.per_task).min(self.files.len())]
    }

    /// The cost model's CPU-seconds of task `e`.
    pub fn cpu_s_of(&self, e: usize, c: &CostConfig) -> f64 {
        let bytes: u64 = self.files_of(e).iter().map(|f| f.size).sum();
        c.task_s + bytes as f64 * 1e-9 * c.screen_s_per_gb
    }

    pub fn read(path: &Path) -> Result<ScreenBatch, PipelineError> {
        let b: ScreenBatch = super::read_json(path, "a screening batch", "submit again")?;
        super::check_schema(path, "batch", &b.schema, BATCH_SCHEMA, "submit again")?;
        Ok(b)
    }
}

/// Every screening row the tasks of any batch under `<out>/slurm/screen` wrote
/// (a results file that cannot be read is passed over: its files are screened again).
pub fn results(out: &Path) -> Vec<Screened> {
    let mut v = Vec::new();
    let Ok(batches) = std::fs::read_dir(screen_dir(out)) else {
        return v;
    };
    let mut files: Vec<PathBuf> = batches
        .flatten()
        .filter_map(|b| std::fs::read_dir(b.path().join("results")).ok())
        .flat_map(|rd| rd.flatten().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    // Older batches first: a newer row of a path replaces an older one.
    files.sort_by_key(|p| std::fs::metadata(p).and_then(|m| m.modified()).ok());
    for f in files {
        let Some(r) = std::fs::read_to_string(&f)
            .ok()
            .and_then(|t| serde_json::from_str::<Results>(&t).ok())
            .filter(|r| r.schema == RESULTS_SCHEMA)
        else {
            tracing::warn!(
                "{}: not screening results; its files are screened again",
                f.display()
            );
            continue;
        };
        v.extend(r.rows.into_iter().map(|x| Screened {
            path: x.path,
            stamp: x.stamp,
            software: x.software,
            sha256: x.sha256,
            size: x.size,
            outcome: x.outcome,
        }));
    }
    v
}

/// The screenings a plan of `out` takes: the catalogue's and the screening tasks'.
pub fn known(out: &Path) -> Known {
    let mut k = Known::screenings(out);
    k.add_screened(results(out));
    k
}

/// The L1 files of the selected instruments that no screening in `known` covers
/// as they are now, with their sizes.
pub fn unscreened(
    archive: &Archive,
    select: &dyn Fn(Spacecraft, Instrument) -> bool,
    known: &Known,
) -> Vec<BatchFile> {
    use rayon::prelude::*;
    let paths: Vec<PathBuf> = archive
        .days
        .iter()
        .filter(|((sc, inst), _)| select(*sc, *inst))
        .flat_map(|(_, days)| days.values().map(|f| f.path.clone()))
        .collect();
    paths
        .par_iter()
        .filter(|p| !is_remembered(p, known))
        .filter_map(|p| {
            let path = std::path::absolute(p).ok()?;
            let size = std::fs::metadata(&path).ok()?.len();
            Some(BatchFile { path, size })
        })
        .collect()
}

/// Write the batch of `files` under `<out>/slurm/screen/<id>/batch.json`.
pub fn write_batch(
    out: &Path,
    files: Vec<BatchFile>,
    per_task: usize,
) -> Result<(PathBuf, ScreenBatch), PipelineError> {
    let key = serde_json::to_string(&files.iter().map(|f| (&f.path, f.size)).collect::<Vec<_>>())
        .map_err(|e| PipelineError::Plan(format!("screening batch: {e}")))?;
    let id = crate::io::hash::sha256_hex(key.as_bytes())[..12].to_string();
    let b = ScreenBatch {
        schema: BATCH_SCHEMA.into(),
        id,
        files,
        per_task: per_task.max(1),
    };
    let path = b.dir(out).join("batch.json");
    let text = serde_json::to_vec_pretty(&b)
        .map_err(|e| PipelineError::Plan(format!("screening batch: {e}")))?;
    crate::io::atomic::write_bytes(&path, &text)?;
    Ok((path, b))
}

/// The results file of task `e` of the batch at `batch_path`.
pub fn results_path(batch_path: &Path, e: usize) -> PathBuf {
    batch_path
        .parent()
        .unwrap_or(Path::new("."))
        .join("results")
        .join(format!("{e:05}.json"))
}

/// Screening task `e` of the batch at `batch_path`: its files screened, their rows
/// written. Returns the files screened and those left to the plan (no row).
pub fn screen_task(batch_path: &Path, e: usize) -> Result<(usize, usize), PipelineError> {
    let (t0, (cpu0, _)) = (std::time::Instant::now(), super::fragments::usage());
    let b = ScreenBatch::read(batch_path)?;
    if e >= b.tasks() {
        return Err(PipelineError::Plan(format!(
            "{}: {} screening task(s), no task {e}",
            batch_path.display(),
            b.tasks()
        )));
    }
    let paths: Vec<PathBuf> = b.files_of(e).iter().map(|f| f.path.clone()).collect();
    let rows: Vec<Row> = screen_rows(&paths)
        .into_iter()
        .map(|s| Row {
            path: s.path,
            stamp: s.stamp,
            software: s.software,
            sha256: s.sha256,
            size: s.size,
            outcome: s.outcome,
        })
        .collect();
    let n = rows.len();
    let r = Results {
        schema: RESULTS_SCHEMA.into(),
        batch: b.id.clone(),
        rows,
        seconds: t0.elapsed().as_secs_f64(),
        cpu_s: super::fragments::usage().0 - cpu0,
    };
    let text = serde_json::to_vec(&r)
        .map_err(|x| PipelineError::Plan(format!("screening results: {x}")))?;
    crate::io::atomic::write_bytes(&results_path(batch_path, e), &text)?;
    Ok((paths.len(), paths.len() - n))
}
