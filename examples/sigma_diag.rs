//! The terms of σ of o(t) against the simulator's truth, every 60 s of low range, for
//! one instrument of a simulated archive (a diagnostic of docs/temperature-model.md
//! §12; not a test).
//!
//! `sigma_diag SIMDIR SC INST OUT.csv [OUTDIR]`: SIMDIR holds `l1/` and `truth/`
//! (`fgmcal simulate`). Columns: t (TT2000), then per axis: model − truth, stat,
//! spread, misfit, jump (nT); then the classes (eclipse, edge, ends, jumps) as 0/1.
//! ACC_TEMPMODEL (JSON) sets temperature-model parameters.

use fgmcal::l1::Archive;
use fgmcal::pipeline::offsets_instrument::run_offsets;
use fgmcal::pipeline::tables::{fit_blocks, TablesOptions};
use fgmcal::pipeline::{Config, InstrumentJob};
use fgmcal::sim::score::Coverage;
use fgmcal::sim::{read_events, read_truth_day};
use fgmcal::types::{Instrument, Spacecraft};
use std::io::Write;
use std::path::{Path, PathBuf};

fn walk(d: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir(d) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                v.extend(walk(&p, ext));
            } else if p.extension().is_some_and(|e| e == ext) {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let sim = PathBuf::from(a.get(1).ok_or("SIMDIR")?);
    let sc: Spacecraft = a.get(2).ok_or("SC")?.parse()?;
    let inst: Instrument = a.get(3).ok_or("INST")?.parse()?;
    let csv = PathBuf::from(a.get(4).ok_or("OUT.csv")?);
    let out = PathBuf::from(a.get(5).map_or("build/sigma_diag", |s| s.as_str()));
    let archive = Archive::scan(&sim.join("l1"))?;
    let mut cfg = Config::default();
    if let Ok(j) = std::env::var("ACC_TEMPMODEL") {
        cfg.tempmodel = serde_json::from_str(&j)?;
    }
    let _ = std::fs::remove_dir_all(&out);
    let off = run_offsets(&archive, sc, inst, &out, &cfg, None, &|_, _| {})?;
    let job = InstrumentJob::new(&archive, sc, inst, &out, &cfg);
    let opts = TablesOptions::default();
    let models = fit_blocks(&job, &off.plan, &off.orbits, &off.prior, &opts)?;
    let tdir = sim.join("truth").join(sc.to_string()).join(inst.as_str());
    let ev = read_events(&tdir.join(format!("{sc}_{inst}_truth_events.json")))?;
    let cov = Coverage::new(&ev);
    let mut w = std::io::BufWriter::new(std::fs::File::create(&csv)?);
    writeln!(
        w,
        "t,e1,stat1,spread1,mis1,jump1,coup1,e2,stat2,spread2,mis2,jump2,coup2,eclipse,edge,ends,jumps,bz,temp"
    )?;
    if let Ok(path) = std::env::var("SD_MISFIT") {
        dump_misfit(&models, Path::new(&path))?;
    }
    let mut next = i64::MIN;
    for p in walk(&tdir, "nc") {
        let d = read_truth_day(&p)?;
        let mut ts = Vec::new();
        let mut truth = Vec::new();
        for k in 0..d.epoch.len() {
            if d.range[k] != 0 || d.epoch[k] < next {
                continue;
            }
            next = d.epoch[k] + 60_000_000_000;
            ts.push(d.epoch[k]);
            truth.push([
                d.offsets[k][0] as f64,
                d.offsets[k][1] as f64,
                d.b_dmpa[k][2] as f64,
            ]);
        }
        for (i, &t) in ts.iter().enumerate() {
            let Some(b) = models.block_at(t) else {
                continue;
            };
            let m = &b.fit.model;
            let o = m.eval(&[t]);
            let Some(terms) = m.sigma_terms(&[t])[0] else {
                continue;
            };
            let c = cov.classes(t);
            write!(w, "{t}")?;
            for ax in 0..2 {
                let x = terms[ax];
                write!(
                    w,
                    ",{},{},{},{},{},{}",
                    o[ax][0] - truth[i][ax],
                    x.stat,
                    x.spread,
                    x.misfit,
                    x.jump,
                    x.coupling
                )?;
            }
            writeln!(
                w,
                ",{},{},{},{},{},{}",
                u8::from(c[2]),
                u8::from(c[3]),
                u8::from(c[4]),
                u8::from(c[5]),
                truth[i][2],
                m.smoothed.temp_at(fgmcal::time::Tt2000(t))
            )?;
        }
    }
    Ok(())
}

/// Every block's misfit points with their thermal state: t, axis, r, σ, in eclipse,
/// seconds since the last thermal exit (`SD_MISFIT=PATH`).
fn dump_misfit(
    models: &fgmcal::pipeline::tables::BlockModels,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "block,t,axis,r,sigma,eclipse,since_exit_s,tau")?;
    for (bi, b) in models.0.iter().enumerate() {
        let m = &b.fit.model;
        for axis in 0..2 {
            for p in &m.misfit[axis] {
                let ecl = m
                    .eclipses
                    .iter()
                    .any(|e| e.thermal && p.t >= e.shadow.start && p.t < e.shadow.end);
                let since = m
                    .eclipses
                    .iter()
                    .filter(|e| e.thermal && e.shadow.end <= p.t)
                    .map(|e| (p.t - e.shadow.end) as f64 / 1e9)
                    .fold(f64::INFINITY, f64::min);
                writeln!(
                    w,
                    "{bi},{},{axis},{},{},{},{},{}",
                    p.t,
                    p.r,
                    p.sigma,
                    u8::from(ecl),
                    since,
                    m.tau_s[axis]
                )?;
            }
        }
    }
    Ok(())
}
