//! Everything about one spacecraft that does not depend on the day: orbit,
//! attitude and manoeuvres, shadow, ROI, the sample grid, sun pulses and state.

use super::attitude::{Attitude, Manoeuvre};
use super::context::Run;
use super::geo::{self, V3};
use super::inst_plan::{plan_inst, InstPlan};
use super::orbit::{self, Orbit};
use super::rng;
use super::thermal::Shade;
use super::{
    slice, AUX_MARGIN_S, DAY_NS, NS, PULSE_JITTER_S, PULSE_MISSING_PROB, STATE_CADENCE_S,
    WARMUP_DAYS,
};
use crate::types::{Instrument, Spacecraft};
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

/// Everything about one spacecraft that does not depend on the day.
pub(super) struct ScPlan {
    pub(super) sc: Spacecraft,
    pub(super) orbit: Orbit,
    pub(super) attitude: Attitude,
    /// Shadow passages (any shadow), and how the shadow is modelled.
    pub(super) eclipses: Vec<(i64, i64)>,
    pub(super) shade: Shade,
    pub(super) roi: Vec<(i64, i64)>,
    pub(super) grid: Vec<i64>,
    pub(super) fast: Vec<bool>,
    /// Grid index range of each day.
    pub(super) day_idx: Vec<(usize, usize)>,
    /// The true sun pulses (the spin phase) and the ones L1 carries (jittered, some
    /// missing with `pulse_jitter`; else the same).
    pub(super) pulses: Vec<i64>,
    pub(super) pulses_l1: Vec<i64>,
    pub(super) missing_pulses: Vec<i64>,
    pub(super) state_t: Vec<i64>,
    pub(super) state_pos: Vec<V3>,
    pub(super) state_axis: Vec<V3>,
    pub(super) manoeuvres: Vec<(i64, Manoeuvre)>,
    pub(super) insts: Vec<InstPlan>,
}

/// Formation manoeuvres: the first in the 3rd–5th orbit after the start, then every
/// 9–14 orbits; each 5–7 h after perigee, staggered by 20 min per spacecraft.
/// Returns (orbit, shared start offset after perigee in ns).
pub(super) fn manoeuvre_schedule(run: &Run) -> Vec<(i64, i64)> {
    let o1 = Orbit::new(&run.design, &orbit::tetra(1));
    let mut r = rng::stream(run.cfg.seed, &[rng::tag::MANOEUVRE]);
    let mut k = o1.orbit_number(run.t_start) + 2 + r.gen_range(0..3);
    let mut out = Vec::new();
    loop {
        let off = ((5.0 + 2.0 * r.gen::<f64>()) * 3600.0 * 1e9) as i64;
        if o1.perigee_time(k) + off >= run.t_end {
            break;
        }
        out.push((k, off));
        k += r.gen_range(9..15);
    }
    out
}

pub(super) fn plan_sc(
    run: &Run,
    sc: Spacecraft,
    insts: &[Instrument],
    sched: &[(i64, i64)],
) -> ScPlan {
    let cfg = run.cfg;
    let n = sc.number();
    let tet = orbit::tetra(n);
    let orbit = Orbit::new(&run.design, &tet);
    let mut mr = rng::stream(cfg.seed, &[rng::tag::MANOEUVRE, n as u64]);
    let manoeuvres: Vec<(i64, Manoeuvre)> = sched
        .iter()
        .map(|&(k, off)| {
            let start = orbit.perigee_time(k) + off + (n as i64 - 1) * 1_200 * NS;
            let dur = (rng::uniform(&mut mr, 15.0, 40.0) * 60.0 * 1e9) as i64;
            let ang = rng::uniform(&mut mr, 0.02, 0.08).to_radians();
            let az = rng::uniform(&mut mr, 0.0, 2.0 * std::f64::consts::PI);
            (
                k,
                Manoeuvre {
                    start_tt2000: start,
                    end_tt2000: start + dur,
                    spin_period_step_s: 20.0 * rng::uniform(&mut mr, -3e-4, 3e-4),
                    axis_rotation_rad: [ang * az.cos(), ang * az.sin(), 0.0],
                },
            )
        })
        .collect();
    let attitude = Attitude::generate(
        cfg.seed,
        n,
        run.t_start,
        manoeuvres.iter().map(|m| m.1).collect(),
    );
    let margin = (AUX_MARGIN_S * 1e9) as i64;
    let warm = run.t_start - WARMUP_DAYS * DAY_NS;
    let shade = if cfg.realism.penumbra {
        Shade::Cone(orbit::shadow_passes(&orbit, warm, run.t_end + DAY_NS))
    } else {
        Shade::Sharp(orbit::eclipses(&orbit, warm, run.t_end + DAY_NS))
    };
    let eclipses = shade.spans();
    let roi = orbit.roi(run.t_start - DAY_NS, run.t_end + DAY_NS);
    // Sample grid: spacing 1/rate, the rate chosen at each sample from the ROI.
    let dt_slow = (1e9 / cfg.rate_slow).round() as i64;
    let dt_fast = (1e9 / cfg.rate_fast).round() as i64;
    let mut grid = Vec::new();
    let mut fast = Vec::new();
    let mut t = run.t_start + (n as i64) * 3_906_250 % dt_slow.min(dt_fast);
    let mut j = 0;
    while t < run.t_end {
        while j < roi.len() && roi[j].1 <= t {
            j += 1;
        }
        let f = j < roi.len() && roi[j].0 <= t;
        grid.push(t);
        fast.push(f);
        t += if f { dt_fast } else { dt_slow };
    }
    let day_idx = run
        .day_t
        .windows(2)
        .map(|w| {
            let r = slice(&grid, w[0], w[1]);
            (r.start, r.end)
        })
        .collect();
    let pulses = attitude.sun_pulses(run.t_start - margin - 60 * NS, run.t_end + margin + 60 * NS);
    let (pulses_l1, missing_pulses) = if cfg.realism.pulse_jitter {
        jitter_pulses(cfg.seed, n, &pulses)
    } else {
        (pulses.clone(), Vec::new())
    };
    let st = (STATE_CADENCE_S * 1e9) as i64;
    let state_t: Vec<i64> = (0..)
        .map(|k| run.t_start - 15 * st + k * st)
        .take_while(|&t| t <= run.t_end + 15 * st)
        .collect();
    let (state_pos, state_axis) = state_t
        .par_iter()
        .map(|&t| {
            let g = geo::GseAxes::at(geo::d_tt(t));
            (g.to_gse(orbit.pos_gei(t)), attitude.axis_gse(t, &g))
        })
        .unzip();
    let insts = insts
        .par_iter()
        .map(|&inst| plan_inst(run, sc, inst, &orbit, &shade, &manoeuvres))
        .collect();
    ScPlan {
        sc,
        orbit,
        attitude,
        eclipses,
        shade,
        roi,
        grid,
        fast,
        day_idx,
        pulses,
        pulses_l1,
        missing_pulses,
        state_t,
        state_pos,
        state_axis,
        manoeuvres,
        insts,
    }
}

/// Sun pulses as the spacecraft reports them: each jittered by N(0, `PULSE_JITTER_S`)
/// and missing with probability `PULSE_MISSING_PROB` (never two in a row). Returns
/// (reported pulses, the true times of the missing ones).
pub(super) fn jitter_pulses(seed: u64, sc: u8, pulses: &[i64]) -> (Vec<i64>, Vec<i64>) {
    let mut r = rng::stream(seed, &[rng::tag::PULSE, sc as u64]);
    let mut out = Vec::with_capacity(pulses.len());
    let mut missing = Vec::new();
    let n = pulses.len();
    for (k, &t) in pulses.iter().enumerate() {
        let e: f64 = r.sample(StandardNormal);
        let gone = r.gen::<f64>() < PULSE_MISSING_PROB;
        let prev_gone = missing.last().is_some_and(|&m| k > 0 && m == pulses[k - 1]);
        // Keep the first and last pulses (the series must cover the span).
        if gone && !prev_gone && k > 2 && k + 3 < n {
            missing.push(t);
            continue;
        }
        out.push(t + (e * PULSE_JITTER_S * 1e9).round() as i64);
    }
    (out, missing)
}
