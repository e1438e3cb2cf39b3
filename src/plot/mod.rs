//! Diagnostic figures (PNG) drawn from the products on disk: the dynamic-offset
//! products, the calibration tables, L2pre/L2 and the L1 housekeeping
//! (`docs/figures.md`). Where a figure needs the fitted temperature model it is
//! refitted with the pipeline's own function (`pipeline::fit_blocks`, the models of the
//! final table's blocks) and the parameters recorded in the products, never recomputed
//! another way.

pub mod data;
mod draw;
mod edges;
mod kinds;
mod spintone;

use crate::l1::Archive;
use crate::types::{Instrument, Spacecraft};
use std::path::{Path, PathBuf};

pub use draw::{is_data_pixel, DATA_MIN_CHROMA};

/// Fewest data pixels (see [`is_data_pixel`]) a non-empty panel's plot area must
/// hold, as a fraction of that area; the tests check every figure against it.
pub const DATA_MIN_FRACTION: f64 = 0.01;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error(transparent)]
    Pipeline(#[from] crate::pipeline::PipelineError),
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    #[error("{0}")]
    NoData(String),
    #[error("drawing {figure}: {detail}")]
    Draw { figure: String, detail: String },
    #[error("{}: PNG encoding: {detail}", path.display())]
    Png { path: PathBuf, detail: String },
    #[error("invalid orbit list '{0}': expected N, N-M or a comma-separated list of them")]
    Orbits(String),
    #[error(
        "unknown figure kind '{0}' (week, temperature, branches, epoch, tables, spintone, edges, spincal)"
    )]
    Kind(String),
}

/// The figure kinds (`docs/figures.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// Fig 1/2: |B| and range, dynamic offsets, orbit-constant and final tables, T_S.
    Week,
    /// Fig 3/4: offsets against T_S for a 7-orbit window with its curves; a jump.
    Temperature,
    /// Fig 5: ambient and eclipse branches of every axis of all 8 instruments.
    Branches,
    /// Fig 6/7: superposed epoch of 7 orbits about each orbit's T_S minimum.
    Epoch,
    /// Fig 8: orbit-constant against final table, before and after.
    Tables,
    /// Spectrum of the despun field about the spin frequency, L2pre and L2.
    Spintone,
    /// Eclipse edges from the ephemeris beside those of the dT_S/dt criterion.
    Edges,
    /// The in-flight spin-harmonic parameters against time, with σ and truth.
    Spincal,
}

impl Kind {
    pub const ALL: [Kind; 8] = [
        Kind::Week,
        Kind::Temperature,
        Kind::Branches,
        Kind::Epoch,
        Kind::Tables,
        Kind::Spintone,
        Kind::Edges,
        Kind::Spincal,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Week => "week",
            Kind::Temperature => "temperature",
            Kind::Branches => "branches",
            Kind::Epoch => "epoch",
            Kind::Tables => "tables",
            Kind::Spintone => "spintone",
            Kind::Edges => "edges",
            Kind::Spincal => "spincal",
        }
    }

    /// Pixel size (width, height) of the figure.
    pub fn size(self) -> (u32, u32) {
        match self {
            Kind::Week => (1600, 1200),
            Kind::Temperature => (1600, 1000),
            Kind::Branches => (2000, 1600),
            Kind::Epoch => (1600, 1200),
            Kind::Tables => (1600, 1000),
            Kind::Spintone => (1600, 900),
            Kind::Edges => (1600, 800),
            Kind::Spincal => (1600, 1000),
        }
    }
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Kind {
    type Err = PlotError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Kind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| PlotError::Kind(s.to_string()))
    }
}

/// Parse `480`, `480-486`, `480,482-484` into a sorted list of orbit numbers.
pub fn parse_orbits(s: &str) -> Result<Vec<i64>, PlotError> {
    let bad = || PlotError::Orbits(s.to_string());
    let mut v = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let (a, b): (i64, i64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        if b < a || b - a > 100_000 {
            return Err(bad());
        }
        v.extend(a..=b);
    }
    if v.is_empty() {
        return Err(bad());
    }
    v.sort_unstable();
    v.dedup();
    Ok(v)
}

/// What to draw and from where.
pub struct PlotRequest<'a> {
    /// Products root of a reprocess (`--out`).
    pub products: &'a Path,
    /// The L1 archive.
    pub archive: &'a Archive,
    /// Simulator output root holding `truth/` (optional).
    pub truth: Option<&'a Path>,
    /// Where the PNG files go.
    pub out_dir: &'a Path,
    pub select: &'a dyn Fn(Spacecraft, Instrument) -> bool,
    /// Orbits to show (None: the kind's default).
    pub orbits: Option<Vec<i64>>,
    /// Write indexed-colour PNG (≤ 256 colours, about half the size) instead of RGB.
    pub palette: bool,
    /// Fast PNG compression (larger files; the run report's figures).
    pub fast_png: bool,
    /// The final table's block models where the caller has them (the run that
    /// fitted them); None: refitted as the tables stage does.
    pub models: Option<&'a crate::pipeline::BlockModels>,
}

impl PlotRequest<'_> {
    pub(crate) fn png_style(&self) -> draw::PngStyle {
        draw::PngStyle {
            palette: self.palette,
            fast: self.fast_png,
        }
    }
}

/// One panel's plot area in pixels (x, y ranges; origin top left).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Panel {
    pub label: String,
    pub x: std::ops::Range<i32>,
    pub y: std::ops::Range<i32>,
    /// Drawn empty on purpose (an instrument without products).
    pub empty: bool,
}

/// A written figure.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Figure {
    pub kind: String,
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
    pub panels: Vec<Panel>,
    pub notes: Vec<String>,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct PlotReport {
    pub figures: Vec<Figure>,
    /// Per instrument (or figure) that could not be drawn.
    pub errors: Vec<String>,
}

/// Draw `kind` of one instrument's data, loaded once for several figures
/// ([`data::InstData::load`]); `branches` spans every instrument: [`plot`].
pub fn draw(kind: Kind, req: &PlotRequest, d: &data::InstData) -> Result<Figure, PlotError> {
    match kind {
        Kind::Week => kinds::week(req, d),
        Kind::Temperature => kinds::temperature(req, d),
        Kind::Epoch => kinds::epoch(req, d),
        Kind::Tables => kinds::tables(req, d),
        Kind::Spintone => spintone::spintone(req, d),
        Kind::Edges => edges::edges(req, d),
        Kind::Spincal => kinds::spincal(req, d),
        Kind::Branches => Err(PlotError::Kind("branches".into())),
    }
}

/// Draw `kind` for every selected instrument that has products (one figure for
/// `branches`).
pub fn plot(kind: Kind, req: &PlotRequest) -> Result<PlotReport, PlotError> {
    std::fs::create_dir_all(req.out_dir).map_err(|e| crate::io::IoError::io(req.out_dir, e))?;
    let mut report = PlotReport::default();
    if kind == Kind::Branches {
        match kinds::branches(req) {
            Ok(f) => report.figures.push(f),
            Err(e) => report.errors.push(format!("branches: {e}")),
        }
        return Ok(report);
    }
    for &(sc, inst) in req.archive.days.keys() {
        if !(req.select)(sc, inst) {
            continue;
        }
        // An instrument of the archive without products is not an error.
        if !crate::products::dynoff::dir(req.products, sc, inst).is_dir() {
            continue;
        }
        let r = data::InstData::load(req, sc, inst).and_then(|d| draw(kind, req, &d));
        match r {
            Ok(f) => report.figures.push(f),
            Err(e) => report.errors.push(format!("{sc} {inst} {kind}: {e}")),
        }
    }
    if report.figures.is_empty() && report.errors.is_empty() {
        report.errors.push(format!(
            "{kind}: no selected instrument has products under {}",
            req.products.display()
        ));
    }
    Ok(report)
}
