//! One instrument's day: range, samples with offsets and noise, invalid samples,
//! gaps; the L1 day and its truth handed to the writer.

use super::attitude;
use super::config::SimError;
use super::inst_plan::InstPlan;
use super::instrument;
use super::rng;
use super::run::{writer_gone, Run, WriteJob, Writer};
use super::sc_day::ScDay;
use super::sc_plan::ScPlan;
use super::thermal::in_intervals;
use super::truth::{self, TruthDay};
use super::{inst_id, slice, AUX_MARGIN_S, CHUNK, DAY_NS, VERSION};
use crate::l1::{self, L1Columns, L1Day, B123_FILL};
use crate::sensor::{mat_vec, Mat3};
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

pub(super) struct DayOut {
    pub(super) l1: PathBuf,
    pub(super) truth: PathBuf,
    pub(super) samples: u64,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn inst_day(
    run: &Run,
    p: &ScPlan,
    ip: &InstPlan,
    (d, i0, i1): (usize, usize, usize),
    day: &ScDay,
    range_state: &mut Option<bool>,
    jump_range: &mut [u8],
    tx: &Writer,
) -> Result<DayOut, SimError> {
    let m = &ip.model;
    let ts = &p.grid[i0..i1];
    let fast = &p.fast[i0..i1];
    let n = ts.len();
    // Range: hysteresis on |B|, state carried across days.
    let mut high = range_state.unwrap_or(day.bmag.first().is_some_and(|&b| b > m.range_up_nt));
    let mut range = Vec::with_capacity(n);
    let mut glitch = Vec::new();
    for (k, &b) in day.bmag.iter().enumerate() {
        let was = high;
        if high && b < m.range_down_nt {
            high = false;
        } else if !high && b > m.range_up_nt {
            high = true;
        }
        if high != was {
            glitch.push(k);
        }
        range.push(high as u8);
    }
    *range_state = Some(high);
    for (j, jr) in ip.jumps.iter().zip(jump_range.iter_mut()) {
        if j.tt2000 >= run.day_t[d] && j.tt2000 < run.day_t[d + 1] {
            let k = ts
                .partition_point(|&t| t < j.tt2000)
                .min(n.saturating_sub(1));
            if let Some(&r) = range.get(k) {
                *jr = r;
            }
        }
    }
    let mats: [Mat3; 2] = [m.cal_low.matrix(), m.cal_high.matrix()];
    let alpha = m.sensor1_azimuth_deg.to_radians();
    let (sc_n, ii) = (p.sc.number() as u64, inst_id(m.instrument));
    let sig = |f: bool| {
        let fs = if f {
            run.cfg.rate_fast
        } else {
            run.cfg.rate_slow
        };
        instrument::noise_sigma(m.instrument, fs)
    };
    let (sig_slow, sig_fast) = (sig(false), sig(true));
    struct S {
        b: [f32; 3],
        o: [f32; 3],
        ecl: u8,
    }
    let chunks: Vec<(usize, usize)> = (0..n)
        .step_by(CHUNK)
        .map(|a| (a, (a + CHUNK).min(n)))
        .collect();
    let day_abs = (run.day_t[d] - run.t_start) / DAY_NS;
    let samples: Vec<Vec<S>> = chunks
        .par_iter()
        .enumerate()
        .map(|(c, &(a, b))| {
            let mut r = rng::stream(
                run.cfg.seed,
                &[rng::tag::NOISE, sc_n, ii, day_abs as u64, c as u64],
            );
            let mut kp = p.pulses.partition_point(|&x| x <= ts[a]).saturating_sub(1);
            let mut v = Vec::with_capacity(b - a);
            for k in a..b {
                let t = ts[k];
                while kp + 2 < p.pulses.len() && p.pulses[kp + 1] <= t {
                    kp += 1;
                }
                let psi = attitude::spin_phase(&p.pulses, kp, t) + alpha;
                let (s, c) = psi.sin_cos();
                let bd = day.b_dmpa[k];
                let omb = [c * bd[0] + s * bd[1], -s * bd[0] + c * bd[1], bd[2]];
                let th = ip.thermal.at(t);
                let hi = range[k] == 1;
                let o = if hi {
                    m.offsets.high(t)
                } else {
                    let a = m.offsets.low_adiabatic(th.temp, t);
                    let j = ip.jump_table.at(t);
                    [
                        a[0] + th.h[0] + j[0],
                        a[1] + th.h[1] + j[1],
                        m.offsets.o3_low_nt,
                    ]
                };
                let raw = mat_vec(&mats[hi as usize], omb);
                let sigma = if fast[k] { sig_fast } else { sig_slow };
                let lsb = if hi { m.lsb_high_nt } else { m.lsb_low_nt };
                let mut bq = [0f32; 3];
                for i in 0..3 {
                    let e: f64 = r.sample(StandardNormal);
                    let x = raw[i] + o[i] + sigma * e;
                    bq[i] = ((x / lsb).round() * lsb) as f32;
                }
                v.push(S {
                    b: bq,
                    o: [o[0] as f32, o[1] as f32, o[2] as f32],
                    ecl: th.eclipse as u8,
                });
            }
            let done = run.done.fetch_add((b - a) as u64, Ordering::Relaxed) + (b - a) as u64;
            (run.progress)(done, run.total);
            v
        })
        .collect();
    let samples: Vec<S> = samples.into_iter().flatten().collect();
    // Invalid samples: the first sample after each range change and a few at random.
    let mut invalid = vec![false; n];
    for k in glitch {
        invalid[k] = true;
    }
    let mut r = rng::stream(run.cfg.seed, &[rng::tag::FILL, sc_n, ii, day_abs as u64]);
    if n > 0 {
        for _ in 0..r.gen_range(2..7) {
            invalid[r.gen_range(0..n)] = true;
        }
    }
    // Keep the samples outside the gaps.
    let keep: Vec<usize> = (0..n).filter(|&k| !in_intervals(&ip.gaps, ts[k])).collect();
    let margin = (AUX_MARGIN_S * 1e9) as i64;
    let (lo, hi) = (run.day_t[d] - margin, run.day_t[d + 1] + margin);
    let hk = slice(&ip.hk_t, lo, hi);
    let sun = slice(&p.pulses_l1, lo, hi);
    let st = slice(&p.state_t, lo, hi);
    let date = run.dates[d];
    let l1day = L1Day {
        spacecraft: p.sc,
        instrument: m.instrument,
        date,
        version: VERSION,
        sensor1_azimuth_deg: m.sensor1_azimuth_deg,
        source: format!(
            "fgmcal simulator {} (phase {}, seed {})",
            env!("CARGO_PKG_VERSION"),
            run.cfg.phase,
            run.cfg.seed
        ),
        columns: L1Columns {
            epoch: keep.iter().map(|&k| ts[k]).collect(),
            b_123: keep
                .iter()
                .map(|&k| {
                    if invalid[k] {
                        [B123_FILL; 3]
                    } else {
                        samples[k].b
                    }
                })
                .collect(),
            range: keep.iter().map(|&k| range[k]).collect(),
            hk_epoch: ip.hk_t[hk.clone()].to_vec(),
            temp_sensor: ip.hk_temp[hk.clone()].to_vec(),
            temp_electronics: ip.hk_temp_e[hk.clone()].to_vec(),
            sun_epoch: p.pulses_l1[sun].to_vec(),
            state_epoch: p.state_t[st.clone()].to_vec(),
            pos_gse: p.state_pos[st.clone()].to_vec(),
            spin_axis_gse: p.state_axis[st].to_vec(),
        },
    };
    let l1_path = l1day.archive_path_as(&run.l1_root, run.cfg.l1_format);
    if let Err(errs) = l1::validate_day(&l1_path, &l1day) {
        let msg: Vec<String> = errs.iter().map(|e| e.to_string()).collect();
        return Err(SimError::Invalid(msg.join("; ")));
    }
    let hk_true = &ip.hk_true[hk.clone()];
    let tday = TruthDay {
        spacecraft: p.sc.to_string(),
        instrument: m.instrument.to_string(),
        date: date.format("%Y-%m-%d").to_string(),
        seed: run.cfg.seed.to_string(),
        phase: run.cfg.phase.to_string(),
        epoch: l1day.epoch.clone(),
        b_dmpa: keep
            .iter()
            .map(|&k| {
                let b = day.b_dmpa[k];
                [b[0] as f32, b[1] as f32, b[2] as f32]
            })
            .collect(),
        offsets: keep.iter().map(|&k| samples[k].o).collect(),
        range: l1day.range.clone(),
        active: keep.iter().map(|&k| day.active[k] as u8).collect(),
        eclipse: keep.iter().map(|&k| samples[k].ecl).collect(),
        sheath: keep.iter().map(|&k| day.sheath[k] as u8).collect(),
        invalid: keep.iter().map(|&k| invalid[k] as u8).collect(),
        hk_epoch: l1day.hk_epoch.clone(),
        temp_sensor_true: hk_true.iter().map(|h| h.temp).collect(),
        dtemp_dt_true: hk_true.iter().map(|h| h.dtemp_dt).collect(),
        temp_electronics_true: hk_true.iter().map(|h| h.temp_e).collect(),
        hk_eclipse: hk_true.iter().map(|h| h.eclipse as u8).collect(),
        o12_low: hk_true
            .iter()
            .zip(&ip.hk_o12[hk.clone()])
            .map(|(h, o)| [o[0] + h.h[0], o[1] + h.h[1]])
            .collect(),
        o12_adiabatic: ip.hk_o12[hk].to_vec(),
    };
    let truth_path = truth::truth_path(&run.truth_root, p.sc, m.instrument, date);
    let n_kept = keep.len() as u64;
    tx.send(WriteJob {
        l1_path: l1_path.clone(),
        l1: l1day,
        truth_path: truth_path.clone(),
        truth: tday,
    })
    .map_err(|_| writer_gone())?;
    Ok(DayOut {
        l1: l1_path,
        truth: truth_path,
        samples: n_kept,
    })
}
