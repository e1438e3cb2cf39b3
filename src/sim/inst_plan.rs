//! Everything about one instrument that does not depend on the day: its model,
//! temperatures, offset jumps, data gaps and housekeeping.

use super::attitude::Manoeuvre;
use super::context::Run;
use super::drift::{self, ParamDrift};
use super::instrument::{self, InstModel, Jump, JumpCause, JumpTable};
use super::orbit::Orbit;
use super::rng;
use super::thermal::{self, Shade, ThermalGrid};
use super::{
    inst_id, ALBEDO_PEAK_OF_THRESHOLD, AUX_MARGIN_S, DAY_NS, ECLIPSE_THRESHOLD_DEGC_S,
    MAX_PERIGEES_WITHOUT_JUMP, NS, PERIGEE_JUMP_PROB, WARMUP_DAYS,
};
use crate::types::{Instrument, Spacecraft};
use rand::Rng;
use rand_distr::StandardNormal;

pub(super) struct InstPlan {
    pub(super) model: InstModel,
    pub(super) thermal: ThermalGrid,
    pub(super) jumps: Vec<Jump>,
    pub(super) jump_table: JumpTable,
    pub(super) gaps: Vec<(i64, i64)>,
    pub(super) hk_t: Vec<i64>,
    pub(super) hk_temp: Vec<f32>,
    pub(super) hk_temp_e: Vec<f32>,
    pub(super) hk_true: Vec<thermal::ThermalAt>,
    pub(super) hk_o12: Vec<[f64; 2]>,
    /// The true nine non-offset parameters at the hk times, [low, high].
    pub(super) hk_cal: Vec<[[f64; 9]; 2]>,
}

pub(super) fn plan_inst(
    run: &Run,
    sc: Spacecraft,
    inst: Instrument,
    orbit: &Orbit,
    shade: &Shade,
    manoeuvres: &[(i64, Manoeuvre)],
) -> InstPlan {
    let seed = run.cfg.seed;
    let (n, ii) = (sc.number() as u64, inst_id(inst));
    let mut model = InstModel::generate(seed, sc, inst, run.t_start);
    if run.cfg.realism.prior_errors {
        model.perturb_prior(seed);
    }
    if run.cfg.realism.param_drift {
        let t_ref_degc = model.thermal_sensor.t_sun;
        model.param_drift = Some(ParamDrift::draw(seed, sc, inst, run.t_start, t_ref_degc));
    }
    let margin = (AUX_MARGIN_S * 1e9) as i64;
    let warm = run.t_start - WARMUP_DAYS * DAY_NS;
    if run.cfg.realism.albedo {
        let mut r = rng::stream(seed, &[rng::tag::ALBEDO, n, ii]);
        let frac = rng::uniform(
            &mut r,
            ALBEDO_PEAK_OF_THRESHOLD.0,
            ALBEDO_PEAK_OF_THRESHOLD.1,
        );
        let a = thermal::albedo_for_peak_cooling(
            &model.thermal_sensor,
            orbit,
            shade,
            warm,
            run.t_start,
            -frac * ECLIPSE_THRESHOLD_DEGC_S,
        );
        model.thermal_sensor.albedo_degc = a;
        model.thermal_electronics.albedo_degc = 0.2 * a;
    }
    let hyst = [
        model.offsets.low[0].hysteresis,
        model.offsets.low[1].hysteresis,
    ];
    let thermal = ThermalGrid::build(
        model.thermal_sensor,
        model.thermal_electronics,
        hyst,
        orbit,
        shade.clone(),
        warm,
        run.t_end + margin + 60 * NS,
    );
    // Perigee jumps: Bernoulli per orbit (stream per absolute orbit number), with at most
    // MAX_PERIGEES_WITHOUT_JUMP perigees in a row without one.
    let mut jumps = Vec::new();
    let mut without = 0;
    let last_k = (orbit.orbit_number(run.t_start)..=orbit.orbit_number(run.t_end))
        .rfind(|&k| orbit.perigee_time(k) < run.t_end);
    for k in orbit.orbit_number(run.t_start)..=orbit.orbit_number(run.t_end) {
        let tp = orbit.perigee_time(k);
        if tp < run.t_start || tp >= run.t_end {
            continue;
        }
        let mut r = rng::stream(seed, &[rng::tag::PERIGEE_JUMP, n, ii, k as u64]);
        let u: f64 = r.gen();
        let dt = (rng::uniform(&mut r, -900.0, 900.0) * 1e9) as i64;
        let d_o = instrument::draw_jump(&mut r);
        let forced = run.cfg.scenario.last_perigee_jump && Some(k) == last_k;
        if u < PERIGEE_JUMP_PROB || without >= MAX_PERIGEES_WITHOUT_JUMP || forced {
            jumps.push(Jump {
                tt2000: tp + dt,
                d_o,
                cause: JumpCause::Perigee,
                orbit: k,
            });
            without = 0;
        } else {
            without += 1;
        }
    }
    for (k, m) in manoeuvres {
        let mut r = rng::stream(seed, &[rng::tag::MANOEUVRE, n, ii, *k as u64]);
        jumps.push(Jump {
            tt2000: m.start_tt2000,
            d_o: instrument::draw_jump(&mut r),
            cause: JumpCause::Manoeuvre,
            orbit: *k,
        });
    }
    jumps.sort_by_key(|j| j.tt2000);
    let jump_table = JumpTable::new(&jumps);
    // Data gaps: per day 0 (p 0.55), 1 (p 0.35) or 2 (p 0.1), 2 min to 1 h.
    let mut gaps = Vec::new();
    for d in 0..run.cfg.days as i64 {
        let mut r = rng::stream(seed, &[rng::tag::GAPS, n, ii, d as u64]);
        let u: f64 = r.gen();
        let k = if u < 0.35 {
            1
        } else if u < 0.45 {
            2
        } else {
            0
        };
        for _ in 0..k {
            let a = run.day_t[d as usize] + (r.gen::<f64>() * 86_400.0 * 1e9) as i64;
            let dur = (rng::log_uniform(&mut r, 120.0, 3600.0) * 1e9) as i64;
            gaps.push((a, (a + dur).min(run.t_end)));
        }
    }
    gaps.sort();
    let mut merged: Vec<(i64, i64)> = Vec::new();
    for g in gaps {
        match merged.last_mut() {
            Some(l) if g.0 <= l.1 => l.1 = l.1.max(g.1),
            _ => merged.push(g),
        }
    }
    // Housekeeping: 10 s cadence with a fixed sub-second offset, noisy and quantised.
    let cad = (model.hk_cadence_s * 1e9) as i64;
    let off = (model.hk_offset_s * 1e9) as i64;
    let hk_t: Vec<i64> = (0..)
        .map(|k| run.t_start - margin - cad + off + k * cad)
        .take_while(|&t| t < run.t_end + margin + cad)
        .collect();
    let hk_true: Vec<thermal::ThermalAt> = hk_t.iter().map(|&t| thermal.at(t)).collect();
    let mut r = rng::stream(seed, &[rng::tag::HK, n, ii]);
    let mut tm = |x: f64| -> f32 {
        let e: f64 = r.sample(StandardNormal);
        let v = x + instrument::HK_NOISE_DEGC * e;
        ((v / instrument::HK_STEP_DEGC).round() * instrument::HK_STEP_DEGC) as f32
    };
    let mut hk_temp = Vec::with_capacity(hk_t.len());
    let mut hk_temp_e = Vec::with_capacity(hk_t.len());
    for h in &hk_true {
        hk_temp.push(tm(h.temp));
        hk_temp_e.push(tm(h.temp_e));
    }
    let hk_o12 = hk_t
        .iter()
        .zip(&hk_true)
        .map(|(&t, h)| {
            let a = model.offsets.low_adiabatic(h.temp, t);
            let j = jump_table.at(t);
            [a[0] + j[0], a[1] + j[1]]
        })
        .collect();
    let hk_cal = hk_t
        .iter()
        .zip(&hk_true)
        .map(|(&t, h)| {
            let at = |high: bool| drift::nine(&model.params_at(high, [0.0; 3], h.temp, t));
            [at(false), at(true)]
        })
        .collect();
    InstPlan {
        model,
        thermal,
        jumps,
        jump_table,
        gaps: merged,
        hk_t,
        hk_temp,
        hk_temp_e,
        hk_true,
        hk_o12,
        hk_cal,
    }
}
