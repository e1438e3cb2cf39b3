//! One run: the spacecraft planned and simulated in parallel, a spacecraft day by
//! day, and what the run wrote.

use super::config::{validate, SimConfig, SimError, SimSummary};
use super::context::Run;
use super::fluct::FluctState;
use super::inst_day::{inst_day, Carry, DayOut, InstDay};
use super::inst_files::write_inst_files;
use super::sc_day::sc_day;
use super::sc_plan::{manoeuvre_schedule, plan_sc, ScPlan};
use super::sorted_unique;
use super::writer::{write_days, WriteJob, Writer};
use rayon::prelude::*;
use std::path::PathBuf;

/// Run the simulator. `progress(done, total)` counts field samples.
pub fn simulate(
    cfg: &SimConfig,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<SimSummary, SimError> {
    validate(cfg)?;
    let scs = sorted_unique(&cfg.spacecraft);
    let insts = sorted_unique(&cfg.instruments);
    let mut run = Run::new(cfg, progress)?;
    let manoeuvres = manoeuvre_schedule(&run);
    let plans: Vec<ScPlan> = scs
        .par_iter()
        .map(|&sc| plan_sc(&run, sc, &insts, &manoeuvres))
        .collect();
    run.total = plans
        .iter()
        .map(|p| (p.grid.len() * p.insts.len()) as u64)
        .sum();
    progress(0, run.total);
    let (tx, rx) = std::sync::mpsc::sync_channel::<WriteJob>(2);
    let (deflate, l1_format) = (cfg.deflate, cfg.l1_format);
    let (outs, written) = std::thread::scope(|scope| {
        let writer = scope.spawn(move || write_days(rx, deflate, l1_format));
        // Leave one core to the writer (it is the bottleneck with compression on).
        let n = rayon::current_num_threads();
        let compute = || -> Result<Vec<ScOut>, SimError> {
            plans.par_iter().map(|p| run_sc(&run, p, &tx)).collect()
        };
        let outs = match rayon::ThreadPoolBuilder::new()
            .num_threads(n.saturating_sub(1).max(1))
            .build()
        {
            Ok(pool) if n > 1 => pool.install(compute),
            _ => compute(),
        };
        drop(tx);
        let written = writer
            .join()
            .unwrap_or_else(|_| Err(SimError::Invalid("the file writer panicked".into())));
        (outs, written)
    });
    // A writer error explains a compute-side "writer stopped".
    written?;
    let outs = outs?;
    let mut s = SimSummary {
        l1_files: Vec::new(),
        truth_files: Vec::new(),
        samples: 0,
        eclipses: 0,
        jumps: 0,
        active_periods: run
            .actives
            .iter()
            .filter(|a| a.end_tt2000 > run.t_start && a.start_tt2000 < run.t_end)
            .count(),
        gaps: 0,
    };
    for o in outs {
        s.l1_files.extend(o.l1_files);
        s.truth_files.extend(o.truth_files);
        s.samples += o.samples;
        s.eclipses += o.eclipses;
        s.jumps += o.jumps;
        s.gaps += o.gaps;
    }
    s.l1_files.sort();
    s.truth_files.sort();
    Ok(s)
}

/// What a spacecraft wrote.
pub(super) struct ScOut {
    pub(super) l1_files: Vec<PathBuf>,
    pub(super) truth_files: Vec<PathBuf>,
    pub(super) samples: u64,
    pub(super) eclipses: usize,
    pub(super) jumps: usize,
    pub(super) gaps: usize,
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
