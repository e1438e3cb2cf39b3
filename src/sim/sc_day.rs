//! A spacecraft day by day: the field along the orbit (background, fluctuations,
//! waves) in DMPA, then each instrument's day.

use super::attitude;
use super::config::SimError;
use super::fluct::FluctState;
use super::geo::{self, Frames, RE_KM, V3};
use super::inst_day::{inst_day, Carry, DayOut, InstDay};
use super::inst_files::write_inst_files;
use super::run::{Run, Writer};
use super::sc_plan::ScPlan;
use super::{DAY_NS, NS};
use rayon::prelude::*;
use std::path::PathBuf;

pub(super) struct ScOut {
    pub(super) l1_files: Vec<PathBuf>,
    pub(super) truth_files: Vec<PathBuf>,
    pub(super) samples: u64,
    pub(super) eclipses: usize,
    pub(super) jumps: usize,
    pub(super) gaps: usize,
}

/// Per-sample spacecraft-level quantities of one day.
pub(super) struct ScDay {
    pub(super) b_dmpa: Vec<V3>,
    pub(super) bmag: Vec<f64>,
    pub(super) active: Vec<bool>,
    pub(super) sheath: Vec<bool>,
}

pub(super) fn sc_day(run: &Run, p: &ScPlan, ts: &[i64], fl: &mut FluctState) -> ScDay {
    struct G {
        b: V3,
        s: f64,
        z: V3,
    }
    let g: Vec<G> = ts
        .par_iter()
        .map(|&t| {
            let f = Frames::at(t, run.ut_offset);
            let r = geo::scale(f.gse.to_gse(p.orbit.pos_gei(t)), 1.0 / RE_KM);
            let (b, s) = run.field.background(t, &f, r);
            G {
                b,
                s,
                z: p.attitude.axis_gse(t, &f.gse),
            }
        })
        .collect();
    let n = ts.len();
    let mut out = ScDay {
        b_dmpa: Vec::with_capacity(n),
        bmag: Vec::with_capacity(n),
        active: Vec::with_capacity(n),
        sheath: Vec::with_capacity(n),
    };
    let acts = &run.actives;
    let mut a0 = 0;
    // Packets (sorted by centre) last at most 90 min.
    const HALF_MAX: i64 = 2_700 * NS;
    let mut w0 = 0;
    for (&t, g) in ts.iter().zip(&g) {
        while w0 < run.waves.len() && run.waves[w0].centre_tt2000 + HALF_MAX < t {
            w0 += 1;
        }
        while a0 < acts.len() && acts[a0].end_tt2000 < t - DAY_NS {
            a0 += 1;
        }
        let mut env = 0.0f64;
        let mut inside = false;
        for a in &acts[a0..] {
            if a.start_tt2000 > t {
                break;
            }
            if t <= a.end_tt2000 {
                inside = true;
                env = env.max(a.envelope(t));
            }
        }
        let mut d = fl.next(t, g.b, g.s, env);
        // Compressional wave packets: along the background field.
        let w: f64 = run.waves[w0..]
            .iter()
            .take_while(|w| w.centre_tt2000 - HALF_MAX <= t)
            .filter(|w| w.start() <= t && t < w.end())
            .map(|w| w.at(t))
            .sum();
        if w != 0.0 {
            d = geo::add(d, geo::scale(geo::unit(g.b), w));
        }
        let b = geo::add(g.b, d);
        let (x, y, z) = attitude::dmpa_axes(g.z);
        out.b_dmpa
            .push([geo::dot(b, x), geo::dot(b, y), geo::dot(b, z)]);
        out.bmag.push(geo::norm(b));
        out.active.push(inside);
        out.sheath.push(g.s > 0.5);
    }
    out
}

pub(super) fn run_sc(run: &Run, p: &ScPlan, tx: &Writer) -> Result<ScOut, SimError> {
    let mut fl = FluctState::new(run.cfg.seed, p.sc.number());
    let mut range_state: Vec<Option<bool>> = vec![None; p.insts.len()];
    let mut jump_range: Vec<Vec<u8>> = p.insts.iter().map(|i| vec![0; i.jumps.len()]).collect();
    let mut out = ScOut {
        l1_files: Vec::new(),
        truth_files: Vec::new(),
        samples: 0,
        eclipses: p
            .eclipses
            .iter()
            .filter(|e| e.1 > run.t_start && e.0 < run.t_end)
            .count(),
        jumps: p.insts.iter().map(|i| i.jumps.len()).sum(),
        gaps: p.insts.iter().map(|i| i.gaps.len()).sum(),
    };
    for (d, &(i0, i1)) in p.day_idx.iter().enumerate() {
        let ts = &p.grid[i0..i1];
        let day = sc_day(run, p, ts, &mut fl);
        let res: Vec<DayOut> = p
            .insts
            .par_iter()
            .zip(range_state.par_iter_mut())
            .zip(jump_range.par_iter_mut())
            .map(|((ip, rs), jr)| {
                let job = InstDay {
                    run,
                    p,
                    ip,
                    d,
                    grid: (i0, i1),
                    day: &day,
                };
                let carry = Carry {
                    range_state: rs,
                    jump_range: jr,
                };
                inst_day(&job, carry, tx)
            })
            .collect::<Result<_, _>>()?;
        for r in res {
            out.l1_files.push(r.l1);
            out.truth_files.push(r.truth);
            out.samples += r.samples;
        }
    }
    for (ip, jr) in p.insts.iter().zip(&jump_range) {
        let (l1p, evp) = write_inst_files(run, p, ip, jr)?;
        out.l1_files.push(l1p);
        out.truth_files.push(evp);
    }
    Ok(out)
}
