//! The run report: one static HTML page per reprocessing, `<out>/report/index.html`
//! (docs/products.md, "Run report"). It is made from the tree on disk (products,
//! tables, catalogue) and the run's record (`report/run.json`), so `fgmcal report`
//! gives the same page again; its figures are drawn per block of the final table,
//! during the run where the models are at hand, and again only when they change.

pub mod figures;
mod html;
pub mod orbits;
mod products;

use crate::catalogue::CatalogueError;
use crate::io::IoError;
use crate::l1::Archive;
use crate::pipeline::RunReport as Report;
use crate::pipeline::{Config, PipelineError};
use crate::types::{Instrument, Spacecraft};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The report's directory under the output root.
pub const DIR: &str = "report";
/// The run's record beside the page.
pub const RUN_FILE: &str = "run.json";
/// The page.
pub const PAGE: &str = "index.html";

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error(transparent)]
    Catalogue(#[from] CatalogueError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error("{0}")]
    Product(String),
    #[error("{}: {detail} (remove it; the next reprocess writes it again)", path.display())]
    Record { path: PathBuf, detail: String },
}

/// What a reprocess records of itself for its report.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct RunRecord {
    pub software_version: String,
    pub software_revision: String,
    /// The command as the products record it.
    pub command: serde_json::Value,
    /// The pipeline parameters of the run.
    pub parameters: serde_json::Value,
    pub l1_root: String,
    pub out_root: String,
    /// Spacecraft, instruments and days selected, in words.
    pub selection: String,
    pub started_utc: String,
    pub finished_utc: String,
    pub jobs: usize,
    pub report: Report,
}

impl RunRecord {
    pub fn path(out: &Path) -> PathBuf {
        out.join(DIR).join(RUN_FILE)
    }

    /// Write `report/run.json` (temp and rename).
    pub fn save(&self, out: &Path) -> Result<(), ReportError> {
        let p = Self::path(out);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| IoError::io(d, e))?;
        }
        let text = serde_json::to_vec_pretty(self).map_err(|e| ReportError::Record {
            path: p.clone(),
            detail: e.to_string(),
        })?;
        crate::io::atomic::write_bytes(&p, &text)?;
        Ok(())
    }

    /// The record of the newest reprocess, if one was kept.
    pub fn load(out: &Path) -> Result<Option<RunRecord>, ReportError> {
        let p = Self::path(out);
        let Ok(bytes) = std::fs::read(&p) else {
            return Ok(None);
        };
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| ReportError::Record {
                path: p,
                detail: e.to_string(),
            })
    }
}

/// What to report on.
pub struct ReportRequest<'a> {
    pub out: &'a Path,
    /// The L1 archive the figures read (None: the figures on disk are listed as
    /// they are, not drawn).
    pub archive: Option<&'a Archive>,
    pub select: &'a dyn Fn(Spacecraft, Instrument) -> bool,
    /// The parameters whose thresholds mark the rows (the run's).
    pub cfg: &'a Config,
}

/// What writing the page did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ReportOutcome {
    pub page: PathBuf,
    pub instruments: usize,
    pub orbits: usize,
    pub marked: usize,
    pub figures: usize,
    pub figures_drawn: usize,
    pub products: usize,
    pub seconds: f64,
    /// What could not be shown (each also on the page).
    pub problems: Vec<String>,
}

/// One instrument's part of the page.
pub(crate) struct InstrumentPart {
    pub orbits: orbits::InstrumentOrbits,
    pub figures: figures::FigureSet,
}

/// The instruments with dynamic-offset products under `out`, selected.
fn instruments(
    out: &Path,
    select: &dyn Fn(Spacecraft, Instrument) -> bool,
) -> Vec<(Spacecraft, Instrument)> {
    let mut v = Vec::new();
    for n in 1..=4u8 {
        let Some(sc) = Spacecraft::new(n) else {
            continue;
        };
        for inst in [Instrument::Afg, Instrument::Dfg] {
            if select(sc, inst) && crate::products::dynoff::dir(out, sc, inst).is_dir() {
                v.push((sc, inst));
            }
        }
    }
    v
}

/// The figures of one instrument during the run, with the models it fitted
/// ([`crate::pipeline::reprocess::Options::on_instrument`]).
pub fn draw_during_run(
    out: &Path,
    done: &crate::pipeline::InstrumentDone,
    cfg: &Config,
) -> Result<figures::FigureSet, ReportError> {
    let o = orbits::collect_with(out, done.spacecraft, done.instrument, cfg, None, false)?;
    let run = figures::RunData {
        models: done.models,
        envelopes: done.envelopes,
    };
    figures::ensure(out, Some(done.archive), &o, Some(&run))
}

/// Write `<out>/report/index.html` from the tree and the run's record.
pub fn write_report(req: &ReportRequest) -> Result<ReportOutcome, ReportError> {
    let t0 = Instant::now();
    let record = RunRecord::load(req.out)?;
    let mut problems = Vec::new();
    let mut parts = Vec::new();
    for (sc, inst) in instruments(req.out, req.select) {
        let o = match orbits::collect(req.out, sc, inst, req.cfg, record.as_ref()) {
            Ok(o) => o,
            Err(e) => {
                problems.push(format!("{sc} {inst}: {e}"));
                continue;
            }
        };
        let f = figures::ensure(req.out, req.archive, &o, None).unwrap_or_else(|e| {
            figures::FigureSet {
                errors: vec![format!("{sc} {inst}: figures: {e}")],
                ..Default::default()
            }
        });
        parts.push(InstrumentPart {
            orbits: o,
            figures: f,
        });
    }
    let prods = products::collect(req.out, record.as_ref(), req.select)?;
    problems.extend(prods.problems.iter().cloned());
    let page = req.out.join(DIR).join(PAGE);
    let th = orbits::Thresholds::of(req.cfg);
    let text = html::render(&html::Page {
        record: record.as_ref(),
        parts: &parts,
        products: &prods,
        thresholds: &th,
        problems: &problems,
    });
    if let Some(d) = page.parent() {
        std::fs::create_dir_all(d).map_err(|e| IoError::io(d, e))?;
    }
    crate::io::atomic::write_bytes(&page, text.as_bytes())?;
    let orbits: Vec<&orbits::OrbitRow> = parts.iter().flat_map(|p| &p.orbits.orbits).collect();
    for p in &parts {
        problems.extend(p.figures.errors.iter().cloned());
    }
    Ok(ReportOutcome {
        page,
        instruments: parts.len(),
        orbits: orbits.len(),
        marked: orbits.iter().filter(|o| !o.marks.is_empty()).count(),
        figures: parts.iter().map(|p| p.figures.figures.len()).sum(),
        figures_drawn: parts.iter().map(|p| p.figures.drawn).sum(),
        products: prods.rows.len(),
        seconds: t0.elapsed().as_secs_f64(),
        problems,
    })
}
