//! One instrument's day: range, samples with offsets and noise, invalid samples,
//! gaps; the L1 day and its truth handed to the writer.

use super::attitude;
use super::config::SimError;
use super::context::Run;
use super::inst_plan::InstPlan;
use super::instrument::{self, InstModel};
use super::rng;
use super::sc_day::ScDay;
use super::sc_plan::ScPlan;
use super::thermal::{in_intervals, ThermalGrid};
use super::truth::{self, TruthDay};
use super::writer::{writer_gone, WriteJob, Writer};
use super::{inst_id, slice, AUX_MARGIN_S, CHUNK, DAY_NS, NS, VERSION};
use crate::l1::{self, L1Columns, L1Day, B123_FILL};
use crate::sensor::{mat_vec, Mat3};
use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

pub(super) struct DayOut {
    pub(super) l1: PathBuf,
    pub(super) truth: PathBuf,
    pub(super) samples: u64,
}

/// One instrument's day: what it is made from.
#[derive(Clone, Copy)]
pub(super) struct InstDay<'a> {
    pub(super) run: &'a Run<'a>,
    pub(super) p: &'a ScPlan,
    pub(super) ip: &'a InstPlan,
    /// Day index in the run.
    pub(super) d: usize,
    /// The day's index range in the spacecraft's sample grid.
    pub(super) grid: (usize, usize),
    pub(super) day: &'a ScDay,
}

/// What an instrument carries from one day to the next.
pub(super) struct Carry<'a> {
    /// Range (high?) at the end of the previous day: hysteresis across days.
    pub(super) range_state: &'a mut Option<bool>,
    /// The range at each jump, set on the jump's day (for the events file).
    pub(super) jump_range: &'a mut [u8],
}

/// One field sample: the quantised raw field, the true offsets, eclipse.
struct Sample {
    b: [f32; 3],
    o: [f32; 3],
    ecl: u8,
}

/// The samples of the day outside the gaps (`keep`: indices into the day's grid),
/// and the day's aux series within the margins.
struct Kept {
    keep: Vec<usize>,
    samples: Vec<Sample>,
    invalid: Vec<bool>,
    range: Vec<u8>,
    hk: Range<usize>,
    sun: Range<usize>,
    st: Range<usize>,
}

/// Simulates the day and hands its L1 file and truth to the writer. The phases
/// draw from their own random streams, in this order.
pub(super) fn inst_day(job: &InstDay, carry: Carry, tx: &Writer) -> Result<DayOut, SimError> {
    let InstDay { run, p, ip, d, .. } = *job;
    let m = &ip.model;
    let ts = job.times();
    let n = ts.len();
    let (range, glitch) = job.field_ranges(carry.range_state);
    job.record_jump_ranges(&range, carry.jump_range);
    let ids = job.stream_ids();
    let samples = job.field_samples(&range, ids);
    let invalid = invalid_samples(run.cfg.seed, ids, n, &glitch);
    // Keep the samples outside the gaps.
    let keep: Vec<usize> = (0..n).filter(|&k| !in_intervals(&ip.gaps, ts[k])).collect();
    let margin = (AUX_MARGIN_S * 1e9) as i64;
    let (lo, hi) = (run.day_t[d] - margin, run.day_t[d + 1] + margin);
    let kept = Kept {
        keep,
        samples,
        invalid,
        range,
        hk: slice(&ip.hk_t, lo, hi),
        sun: slice(&p.pulses_l1, lo, hi),
        st: slice(&p.state_t, lo, hi),
    };
    let date = run.dates[d];
    let l1day = job.l1_day(&kept);
    let l1_path = l1day.archive_path_as(&run.l1_root, run.cfg.l1_format);
    if let Err(errs) = l1::validate_day(&l1_path, &l1day) {
        let msg: Vec<String> = errs.iter().map(|e| e.to_string()).collect();
        return Err(SimError::Invalid(msg.join("; ")));
    }
    let tday = job.truth_day(&l1day, &kept);
    let truth_path = truth::truth_path(&run.truth_root, p.sc, m.instrument, date);
    let n_kept = kept.keep.len() as u64;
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

impl InstDay<'_> {
    /// The day's sample times.
    fn times(&self) -> &[i64] {
        &self.p.grid[self.grid.0..self.grid.1]
    }

    /// Spacecraft, instrument and day (days since the run's start): the keys of
    /// the day's random streams.
    fn stream_ids(&self) -> [u64; 3] {
        let day_abs = (self.run.day_t[self.d] - self.run.t_start) / DAY_NS;
        [
            self.p.sc.number() as u64,
            inst_id(self.ip.model.instrument),
            day_abs as u64,
        ]
    }

    /// Range: hysteresis on |B|, state carried across days. Returns the range of
    /// each sample and the samples where it changes.
    fn field_ranges(&self, range_state: &mut Option<bool>) -> (Vec<u8>, Vec<usize>) {
        let (m, day) = (&self.ip.model, self.day);
        let mut high = range_state.unwrap_or(day.bmag.first().is_some_and(|&b| b > m.range_up_nt));
        let mut range = Vec::with_capacity(day.bmag.len());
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
        (range, glitch)
    }

    /// The range at each jump of this day.
    fn record_jump_ranges(&self, range: &[u8], jump_range: &mut [u8]) {
        let InstDay { run, ip, d, .. } = *self;
        let ts = self.times();
        let n = ts.len();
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
    }

    /// The field samples in the sensor frame: the DMPA field spun to OMB, the
    /// offsets (temperature, hysteresis and jumps in the low range), the calibration
    /// matrix, noise and quantisation. Each chunk of `CHUNK` samples draws from its
    /// own noise stream.
    fn field_samples(&self, range: &[u8], [sc_n, ii, day_abs]: [u64; 3]) -> Vec<Sample> {
        let InstDay {
            run, p, ip, day, ..
        } = *self;
        let m = &ip.model;
        let (i0, i1) = self.grid;
        let ts = self.times();
        let fast = &p.fast[i0..i1];
        let n = ts.len();
        let alpha = m.sensor1_azimuth_deg.to_radians();
        let sig = |f: bool| {
            let fs = if f {
                run.cfg.rate_fast
            } else {
                run.cfg.rate_slow
            };
            instrument::noise_sigma(m.instrument, fs)
        };
        let (sig_slow, sig_fast) = (sig(false), sig(true));
        let chunks: Vec<(usize, usize)> = (0..n)
            .step_by(CHUNK)
            .map(|a| (a, (a + CHUNK).min(n)))
            .collect();
        let samples: Vec<Vec<Sample>> = chunks
            .par_iter()
            .enumerate()
            .map(|(c, &(a, b))| {
                let mut r = rng::stream(
                    run.cfg.seed,
                    &[rng::tag::NOISE, sc_n, ii, day_abs, c as u64],
                );
                let mut mats = Matrices::new(m, &ip.thermal);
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
                    let raw = mat_vec(&mats.at(t)[hi as usize], omb);
                    let sigma = if fast[k] { sig_fast } else { sig_slow };
                    let lsb = if hi { m.lsb_high_nt } else { m.lsb_low_nt };
                    let mut bq = [0f32; 3];
                    for i in 0..3 {
                        let e: f64 = r.sample(StandardNormal);
                        let x = raw[i] + o[i] + sigma * e;
                        bq[i] = ((x / lsb).round() * lsb) as f32;
                    }
                    v.push(Sample {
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
        samples.into_iter().flatten().collect()
    }

    /// The L1 file of the day: the kept samples (fill where invalid) and the aux series.
    fn l1_day(&self, k: &Kept) -> L1Day {
        let InstDay { run, p, ip, d, .. } = *self;
        let m = &ip.model;
        let ts = self.times();
        let date = run.dates[d];
        let (keep, samples, invalid, range) = (&k.keep, &k.samples, &k.invalid, &k.range);
        let (hk, sun, st) = (k.hk.clone(), k.sun.clone(), k.st.clone());
        L1Day {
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
        }
    }

    /// The truth of the day at the kept samples and the hk times.
    fn truth_day(&self, l1day: &L1Day, k: &Kept) -> TruthDay {
        let InstDay {
            run, p, ip, d, day, ..
        } = *self;
        let m = &ip.model;
        let date = run.dates[d];
        let (keep, samples, invalid) = (&k.keep, &k.samples, &k.invalid);
        let hk = k.hk.clone();
        let hk_true = &ip.hk_true[hk.clone()];
        TruthDay {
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
            o12_adiabatic: ip.hk_o12[hk.clone()].to_vec(),
            cal_low: ip.hk_cal[hk.clone()].iter().map(|c| c[0]).collect(),
            cal_high: ip.hk_cal[hk].iter().map(|c| c[1]).collect(),
        }
    }
}

/// The sensor matrices of both ranges. Constant without `param_drift`; with it,
/// rebuilt once per second from the parameters at the second's start and sensor
/// temperature: T changes by < 0.003 °C in a second, M by < 5·10⁻⁸ (1 pT at
/// 20 000 nT); a build per sample made the whole run ~20 % slower (docs/simulator.md).
struct Matrices<'a> {
    m: &'a InstModel,
    thermal: &'a ThermalGrid,
    sec: i64,
    mats: [Mat3; 2],
}

impl<'a> Matrices<'a> {
    fn new(m: &'a InstModel, thermal: &'a ThermalGrid) -> Self {
        Matrices {
            m,
            thermal,
            sec: i64::MIN,
            mats: [m.cal_low.matrix(), m.cal_high.matrix()],
        }
    }

    fn at(&mut self, t: i64) -> &[Mat3; 2] {
        if self.m.param_drift.is_some() {
            let sec = t.div_euclid(NS) * NS;
            if sec != self.sec {
                let temp = self.thermal.temp(sec);
                let mat = |high| self.m.params_at(high, [0.0; 3], temp, sec).matrix();
                self.mats = [mat(false), mat(true)];
                self.sec = sec;
            }
        }
        &self.mats
    }
}

/// Invalid samples: the first sample after each range change and a few at random.
fn invalid_samples(
    seed: u64,
    [sc_n, ii, day_abs]: [u64; 3],
    n: usize,
    glitch: &[usize],
) -> Vec<bool> {
    let mut invalid = vec![false; n];
    for &k in glitch {
        invalid[k] = true;
    }
    let mut r = rng::stream(seed, &[rng::tag::FILL, sc_n, ii, day_abs]);
    if n > 0 {
        for _ in 0..r.gen_range(2..7) {
            invalid[r.gen_range(0..n)] = true;
        }
    }
    invalid
}
