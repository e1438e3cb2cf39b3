//! The report's figures: week, tables and temperature (docs/figures.md) per block of
//! the final table, under `report/figures/<sc>_<inst>/`. Each is drawn again only
//! when what it shows changed: its key hashes the block's table, the preliminary
//! blocks beside it, the products it reads (by name, size and mtime) and the
//! software; `manifest.json` keeps the keys.

use super::orbits::{BlockInfo, InstrumentOrbits};
use super::ReportError;
use crate::l1::Archive;
use crate::pipeline::BlockModels;
use crate::plot::{self, data::InstData, Kind, PlotRequest};
use crate::products::Level;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What the run that made the products has in memory for their figures.
pub struct RunData<'a> {
    /// The models of the final blocks it fitted.
    pub models: &'a BlockModels,
    /// |B| of the L2pre days it wrote.
    pub envelopes: &'a BTreeMap<chrono::NaiveDate, crate::pipeline::Envelope>,
}

/// The kinds drawn per block, in page order.
pub const KINDS: [Kind; 3] = [Kind::Week, Kind::Tables, Kind::Temperature];

const MANIFEST: &str = "manifest.json";

/// One figure on the page.
#[derive(Clone, Debug, Serialize)]
pub struct FigureRef {
    pub kind: String,
    /// Relative to `report/`.
    pub rel: String,
    pub alt: String,
    pub width: u32,
    pub height: u32,
    pub block_path: String,
    pub notes: Vec<String>,
}

/// The figures of one instrument and what it took.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FigureSet {
    pub figures: Vec<FigureRef>,
    pub drawn: usize,
    pub kept: usize,
    pub errors: Vec<String>,
}

/// `<out>/report/figures/<sc>_<inst>`.
pub fn dir(out: &Path, o: &InstrumentOrbits) -> PathBuf {
    out.join(super::DIR)
        .join("figures")
        .join(format!("{}_{}", o.sc, o.inst))
}

#[derive(Clone, Debug, Default, serde::Deserialize, Serialize)]
struct Manifest {
    /// Figure path relative to `report/` → (key, alt, width, height, notes).
    figures: BTreeMap<String, Entry>,
}

#[derive(Clone, Debug, serde::Deserialize, Serialize)]
struct Entry {
    key: String,
    kind: String,
    block_path: String,
    alt: String,
    width: u32,
    height: u32,
    notes: Vec<String>,
}

/// The files an instrument's figures show, listed once for all their keys: the
/// dynamic-offset products and the L2pre days (NetCDF-4).
struct Shown {
    offsets: Vec<PathBuf>,
    l2pre: Vec<(chrono::NaiveDate, PathBuf)>,
}

impl Shown {
    fn of(out: &Path, o: &InstrumentOrbits) -> Shown {
        let dir = crate::products::dynoff::dir(out, o.sc, o.inst);
        Shown {
            offsets: std::fs::read_dir(&dir)
                .map(|rd| rd.flatten().map(|e| e.path()).collect())
                .unwrap_or_default(),
            l2pre: plot::data::product_files(out, o.sc, o.inst.as_str(), Level::L2pre),
        }
    }
}

/// What a figure of `kind` of `block` shows, hashed.
fn key(shown: &Shown, o: &InstrumentOrbits, b: &BlockInfo, kind: Kind) -> String {
    let sw = crate::provenance::Software::this();
    let mut s = format!(
        "fgmcal report figure 1\n{} {}\n{kind}\n{} {}\n",
        sw.version, sw.revision, b.path, b.sha256
    );
    for p in o
        .preliminary
        .iter()
        .filter(|p| p.start < b.end && p.end > b.start)
    {
        s += &format!("{} {}\n", p.path, p.sha256);
    }
    let (lo, hi) = fitted_range(b);
    let mut files: Vec<&PathBuf> = shown
        .offsets
        .iter()
        .filter(|p| {
            orbit_of(p).is_some_and(|n| n >= lo.min(b.own_orbits[0]) && n <= hi.max(own_last(b)))
        })
        .collect();
    if kind == Kind::Week {
        let day = |t: i64| crate::time::Tt2000(t).utc_date().ok();
        let (a, z) = (day(b.start), day(b.end - 1));
        files.extend(
            shown
                .l2pre
                .iter()
                .filter(|(d, _)| a.is_some_and(|a| *d >= a) && z.is_some_and(|z| *d <= z))
                .map(|x| &x.1),
        );
    }
    files.sort();
    for f in files {
        let m = std::fs::metadata(f).ok();
        s += &format!(
            "{} {} {}\n",
            f.file_name().unwrap_or_default().to_string_lossy(),
            m.as_ref().map_or(0, |m| m.len()),
            m.as_ref().map_or(0, crate::catalogue::mtime_ns)
        );
    }
    crate::io::hash::sha256_hex(s.as_bytes())
}

fn own_last(b: &BlockInfo) -> i64 {
    b.own_orbits.last().copied().unwrap_or(i64::MIN)
}

/// The orbits a block is fitted on, from its `orbits: a-b` header line.
fn fitted_range(b: &BlockInfo) -> (i64, i64) {
    let p = |s: &str| s.trim().parse::<i64>().ok();
    match b.fitted_orbits.split_once('-') {
        Some((a, z)) => (p(a).unwrap_or(i64::MAX), p(z).unwrap_or(i64::MIN)),
        None => (i64::MAX, i64::MIN),
    }
}

fn orbit_of(p: &Path) -> Option<i64> {
    let n = p.file_name()?.to_str()?;
    let rest = n.split("_orbit").nth(1)?;
    rest.get(..5)?.parse().ok()
}

fn block_name(b: &BlockInfo) -> String {
    b.first_day
        .map_or_else(|| "all".to_string(), |d| d.format("%Y%m%d").to_string())
}

fn alt_text(o: &InstrumentOrbits, b: &BlockInfo, kind: Kind) -> String {
    let what = match kind {
        Kind::Week => "|B| by range, the dynamic offsets O1 and O2 with the preliminary and final tables, and the sensor temperature T_S against time",
        Kind::Tables => "the preliminary (orbit-constant) and final (temperature-model) tables against time, and their difference",
        Kind::Temperature => "the dynamic offsets against sensor temperature for the block's 7-orbit window, with the fitted ambient and eclipse branches and the nearest jump",
        _ => "a diagnostic figure",
    };
    format!(
        "{} {}, final-table block {} (orbits {}), {} figure: {what}",
        o.sc,
        o.inst.as_str().to_uppercase(),
        block_name(b),
        orbit_span(&b.own_orbits),
        kind
    )
}

fn orbit_span(v: &[i64]) -> String {
    match (v.first(), v.last()) {
        (Some(a), Some(z)) if a != z => format!("{a}–{z}"),
        (Some(a), _) => a.to_string(),
        _ => "none".into(),
    }
}

/// Draw the figures of `o` that are missing or changed, keep the others, and list
/// them all. `models`: the run's fitted block models (figures of blocks they do not
/// hold are refitted once, where they must be drawn). Without `archive` nothing is
/// drawn and the figures on disk are listed as they are.
pub fn ensure(
    out: &Path,
    archive: Option<&Archive>,
    o: &InstrumentOrbits,
    run: Option<&RunData>,
) -> Result<FigureSet, ReportError> {
    let d = dir(out, o);
    let old: Manifest = std::fs::read(d.join(MANIFEST))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    let mut set = FigureSet::default();
    let Some(archive) = archive else {
        for (rel, e) in &old.figures {
            set.figures.push(figure_ref(rel, e));
        }
        set.kept = set.figures.len();
        if !set.figures.is_empty() {
            set.errors.push(format!(
                "{} {}: figures not checked against the products (no L1 archive; give --l1)",
                o.sc, o.inst
            ));
        }
        return Ok(set);
    };
    // (block, kind, key, rel path) of every figure, and which must be drawn.
    let mut todo = Vec::new();
    let mut manifest = Manifest::default();
    let shown = Shown::of(out, o);
    for b in o.blocks.iter().filter(|b| !b.own_orbits.is_empty()) {
        for kind in KINDS {
            let k = key(&shown, o, b, kind);
            let kept = old.figures.iter().find(|(rel, e)| {
                e.key == k && e.kind == kind.as_str() && out.join(super::DIR).join(rel).is_file()
            });
            match kept {
                Some((rel, e)) => {
                    manifest.figures.insert(rel.clone(), e.clone());
                    set.kept += 1;
                }
                None => todo.push((b, kind, k)),
            }
        }
    }
    if !todo.is_empty() {
        drawn(out, archive, o, run, &todo, &mut manifest, &mut set)?;
    }
    // Figures of blocks or orbits gone from the table are removed with their entry.
    for rel in old.figures.keys() {
        if !manifest.figures.contains_key(rel) {
            let _ = std::fs::remove_file(out.join(super::DIR).join(rel));
        }
    }
    std::fs::create_dir_all(&d).map_err(|e| crate::io::IoError::io(&d, e))?;
    let text = serde_json::to_vec_pretty(&manifest).unwrap_or_default();
    // A run that changed nothing leaves the manifest as it is, mtime and all.
    if std::fs::read(d.join(MANIFEST)).ok().as_deref() != Some(text.as_slice()) {
        crate::io::atomic::write_bytes(&d.join(MANIFEST), &text)?;
    }
    let order = |e: &Entry| {
        (
            e.block_path.clone(),
            KINDS.iter().position(|k| k.as_str() == e.kind),
        )
    };
    let mut all: Vec<(&String, &Entry)> = manifest.figures.iter().collect();
    all.sort_by_key(|(_, e)| order(e));
    set.figures = all.into_iter().map(|(r, e)| figure_ref(r, e)).collect();
    Ok(set)
}

fn figure_ref(rel: &str, e: &Entry) -> FigureRef {
    FigureRef {
        kind: e.kind.clone(),
        rel: rel.to_string(),
        alt: e.alt.clone(),
        width: e.width,
        height: e.height,
        block_path: e.block_path.clone(),
        notes: e.notes.clone(),
    }
}

/// Draw `todo` in parallel from one load of the instrument's data (and one refit
/// where the run's models do not hold a block whose temperature figure is due).
fn drawn(
    out: &Path,
    archive: &Archive,
    o: &InstrumentOrbits,
    run: Option<&RunData>,
    todo: &[(&BlockInfo, Kind, String)],
    manifest: &mut Manifest,
    set: &mut FigureSet,
) -> Result<(), ReportError> {
    let report_dir = out.join(super::DIR);
    let base = dir(out, o);
    // The run's archive is screened; one given from outside is screened here, so
    // that a file the run left out is not read either.
    let own;
    let archive = if run.is_some() {
        archive
    } else {
        own = crate::pipeline::screened(archive, out, o.sc, o.inst);
        &own
    };
    let select = |sc, inst| sc == o.sc && inst == o.inst;
    let probe = PlotRequest {
        products: out,
        archive,
        truth: None,
        out_dir: &base,
        select: &select,
        orbits: None,
        palette: true,
        fast_png: true,
        models: None,
    };
    let t = std::time::Instant::now();
    let data = InstData::load(&probe, o.sc, o.inst)?;
    if let Some(r) = run {
        data.prefill_bmag(r.envelopes);
    }
    let models = run.map(|r| r.models);
    tracing::debug!(
        "{} {} figures: data loaded in {:.3} s",
        o.sc,
        o.inst,
        t.elapsed().as_secs_f64()
    );
    let holds = |b: &BlockInfo| {
        models.is_some_and(|m| m.0.iter().any(|x| x.start == b.start && x.end == b.end))
    };
    let refit = todo
        .iter()
        .any(|(b, k, _)| *k == Kind::Temperature && !holds(b));
    let fitted = if refit {
        Some(data.fit_with_notes(archive, out)?.0)
    } else {
        None
    };
    let results: Vec<_> = todo
        .par_iter()
        .map(|(b, kind, k)| {
            let out_dir = base.join(block_name(b));
            let use_models = if holds(b) { models } else { fitted.as_ref() };
            let r = PlotRequest {
                products: out,
                archive,
                truth: None,
                out_dir: &out_dir,
                select: &select,
                orbits: Some(b.own_orbits.clone()),
                palette: true,
                fast_png: true,
                models: use_models,
            };
            let t = std::time::Instant::now();
            let f = std::fs::create_dir_all(&out_dir)
                .map_err(|e| plot::PlotError::Io(crate::io::IoError::io(&out_dir, e)))
                .and_then(|_| plot::draw(*kind, &r, &data))
                .map(|f| (b, *kind, k, f));
            tracing::debug!(
                "{} {} {kind} {}: {:.3} s",
                o.sc,
                o.inst,
                block_name(b),
                t.elapsed().as_secs_f64()
            );
            f
        })
        .collect();
    for r in results {
        match r {
            Ok((b, kind, k, f)) => {
                let rel = f
                    .path
                    .strip_prefix(&report_dir)
                    .unwrap_or(&f.path)
                    .display()
                    .to_string();
                manifest.figures.insert(
                    rel,
                    Entry {
                        key: k.clone(),
                        kind: kind.as_str().to_string(),
                        block_path: b.path.clone(),
                        alt: alt_text(o, b, kind),
                        width: f.width,
                        height: f.height,
                        notes: f.notes,
                    },
                );
                set.drawn += 1;
            }
            Err(e) => set.errors.push(format!("{} {}: {e}", o.sc, o.inst)),
        }
    }
    Ok(())
}
