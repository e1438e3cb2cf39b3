//! Calibration and the frame chain: b_123 → BCS/OMB → DMPA → GSE → GSM, plus the
//! spacecraft position in GSE and GSM. Pure science: arrays in, arrays out.
//!
//! See `docs/frames.md` for the equations, the flag bits and the measured speed.
//!
//! * [`calibrate`] runs the whole chain on every sample (rayon over chunks of
//!   samples, no per-sample allocation, monotone cursors for pulses and state).
//! * The pieces are public: [`spin_phase`]/[`SpinPhase`], [`omb_to_dmpa`],
//!   [`dmpa_basis_gse`]/[`Attitude`], [`gse_to_gsm_matrix`], [`positions`].

pub mod attitude;
pub mod gsm;
pub mod spin;

pub use attitude::{dmpa_basis_gse, Attitude, AttitudeCursor};
pub use gsm::{
    dipole_geo, gse_to_gsm, gse_to_gsm_matrix, gse_to_gsm_series, IGRF14_DIPOLE, IGRF14_SV_2025,
};
pub use spin::{dmpa_to_omb, omb_to_dmpa, spin_phase, SpinCursor, SpinPhase};

use crate::sensor::{mat_vec, Vec3};
use crate::table::TableEval;
use crate::time::{TimeError, Tt2000};
use crate::types::FieldRange;
use rayon::prelude::*;

/// The DMPA-to-GSE basis and the spin phase of one sample (either may be missing).
type SampleGeometry = (Option<[[f64; 3]; 3]>, Option<f64>);

/// Flag bits of `<p>_flag_srvy_<lvl>` (OUTPUT.md §2). 0 = good.
pub mod flag {
    /// Bit 2: user flagged (not set by fgmcal yet).
    pub const USER: u32 = 1 << 2;
    /// Bit 4: B1 of b_123 at the range limit (saturated).
    pub const SAT_B1: u32 = 1 << 4;
    /// Bit 5: B2 saturated.
    pub const SAT_B2: u32 = 1 << 5;
    /// Bit 6: B3 saturated.
    pub const SAT_B3: u32 = 1 << 6;
    /// Bit 7: within the configured window of a range change (range-change glitch).
    pub const RANGE_CHANGE: u32 = 1 << 7;
    /// Bit 8: invalid L1 sample (b_123 fill value or not finite); all frames NaN.
    pub const FILL: u32 = 1 << 8;
    /// Bit 9: no calibration row for the sample's range at its time; all frames NaN.
    pub const NO_CALIBRATION: u32 = 1 << 9;
    /// Bit 10: no spin phase (outside the sun pulses or across missing pulses);
    /// DMPA, GSE and GSM NaN.
    pub const NO_SPIN_PHASE: u32 = 1 << 10;
    /// Bit 11: no attitude (outside the state coverage or across a state gap);
    /// GSE and GSM NaN.
    pub const NO_ATTITUDE: u32 = 1 << 11;
    /// Bit 12: the final table's σ of O1 or O2 at the sample exceeds
    /// `calibrate.sigma_flag_nt` (the calibration may be off by more there).
    pub const UNCERTAIN: u32 = 1 << 12;
    /// The saturation bit of component i (0, 1, 2).
    pub const SAT: [u32; 3] = [SAT_B1, SAT_B2, SAT_B3];
    /// Every bit fgmcal defines.
    pub const ALL: u32 = USER
        | SAT_B1
        | SAT_B2
        | SAT_B3
        | RANGE_CHANGE
        | FILL
        | NO_CALIBRATION
        | NO_SPIN_PHASE
        | NO_ATTITUDE
        | UNCERTAIN;
}

/// The L1 fill value of b_123; anything at or below −1e30 counts as fill.
pub const B123_FILL: f32 = -1e31;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CalibrateError {
    #[error("calibrate: {what} has {got} elements, expected {expected}")]
    LengthMismatch {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error(
        "calibrate: {series} is not strictly increasing at index {index} ({prev} then {next})"
    )]
    NotIncreasing {
        series: &'static str,
        index: usize,
        prev: i64,
        next: i64,
    },
    #[error("calibrate: range value {value} at sample {index} is neither 0 (low) nor 1 (high)")]
    BadRange { index: usize, value: u8 },
    #[error("calibrate: TT2000 {0} has no UTC time: {1}")]
    Time(i64, TimeError),
    #[error("calibrate: invalid configuration: {0}")]
    Config(String),
}

pub(crate) fn check_len(
    what: &'static str,
    got: usize,
    expected: usize,
) -> Result<(), CalibrateError> {
    if got != expected {
        return Err(CalibrateError::LengthMismatch {
            what,
            got,
            expected,
        });
    }
    Ok(())
}

pub(crate) fn check_increasing(series: &'static str, t: &[i64]) -> Result<(), CalibrateError> {
    match t.windows(2).position(|w| w[1] <= w[0]) {
        Some(i) => Err(CalibrateError::NotIncreasing {
            series,
            index: i + 1,
            prev: t[i],
            next: t[i + 1],
        }),
        None => Ok(()),
    }
}

/// Processing parameters of [`calibrate`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalibrateConfig {
    /// Full-scale limit of each range [low, high] in nT, applied to |b_i| of the raw
    /// 1-2-3 readings. Default ±650 nT low and ±10 500 nT high: an assumption to be
    /// checked against the instrument paper (Russell et al. 2016, Space Sci. Rev.
    /// 199:189) for each of AFG and DFG.
    pub range_limit_nt: [f64; 2],
    /// A component is saturated when |b_i| ≥ this fraction of its range limit.
    pub saturation_fraction: f64,
    /// Half-width of the range-change window, seconds: a sample is flagged when it lies
    /// within this time of the last sample before or the first sample after a change.
    pub range_change_window_s: f64,
    /// Usable pulse intervals are within [P/g, g·P] of the local spin period P.
    pub max_pulse_gap_spins: f64,
    /// Longest gap between state samples that the spin axis is interpolated across, s.
    pub max_state_gap_s: f64,
    /// Samples per parallel work item.
    pub chunk_len: usize,
    /// A sample whose table gives O1 or O2 a σ above this (nT) gets flag bit 12
    /// (final tables carry σ; default 0.05).
    #[serde(default = "default_sigma_flag_nt")]
    pub sigma_flag_nt: f64,
}

fn default_sigma_flag_nt() -> f64 {
    0.05
}

impl Default for CalibrateConfig {
    fn default() -> Self {
        CalibrateConfig {
            range_limit_nt: [650.0, 10_500.0],
            saturation_fraction: 0.99,
            range_change_window_s: 2.0,
            max_pulse_gap_spins: spin::DEFAULT_MAX_GAP_SPINS,
            max_state_gap_s: 300.0,
            chunk_len: 8192,
            sigma_flag_nt: default_sigma_flag_nt(),
        }
    }
}

impl CalibrateConfig {
    fn validate(&self) -> Result<(), CalibrateError> {
        let bad = |m: String| Err(CalibrateError::Config(m));
        if self
            .range_limit_nt
            .iter()
            .any(|l| !(l.is_finite() && *l > 0.0))
        {
            return bad(format!(
                "range_limit_nt must be > 0, got {:?}",
                self.range_limit_nt
            ));
        }
        if !(self.saturation_fraction.is_finite() && self.saturation_fraction > 0.0) {
            return bad(format!(
                "saturation_fraction must be > 0, got {}",
                self.saturation_fraction
            ));
        }
        if !(self.range_change_window_s.is_finite() && self.range_change_window_s >= 0.0) {
            return bad(format!(
                "range_change_window_s must be ≥ 0, got {}",
                self.range_change_window_s
            ));
        }
        if self.chunk_len == 0 {
            return bad("chunk_len must be ≥ 1".into());
        }
        if !(self.sigma_flag_nt.is_finite() && self.sigma_flag_nt > 0.0) {
            return bad(format!(
                "sigma_flag_nt must be > 0, got {}",
                self.sigma_flag_nt
            ));
        }
        Ok(())
    }
}

/// The L1 arrays that calibration needs (borrowed; `pipeline::calibrate_input`
/// takes them from a span read by `l1`).
#[derive(Clone, Copy, Debug)]
pub struct CalibrateInput<'a> {
    /// TT2000 ns, strictly increasing.
    pub epoch: &'a [i64],
    /// Raw 1-2-3 readings, nT; fill −1e31.
    pub b_123: &'a [[f32; 3]],
    /// 0 low, 1 high, per sample.
    pub range: &'a [u8],
    /// Sun-pulse times (spin phase 0), strictly increasing.
    pub sun_epoch: &'a [i64],
    /// State times, strictly increasing.
    pub state_epoch: &'a [i64],
    /// Unit spin axis in GSE per state time.
    pub spin_axis_gse: &'a [[f64; 3]],
    /// α: azimuth of sensor axis 1 at spin phase 0, degrees.
    pub sensor1_azimuth_deg: f64,
}

/// How many samples carry each flag bit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FlagCounts {
    pub samples: usize,
    /// Flag 0.
    pub good: usize,
    pub fill: usize,
    pub saturated: [usize; 3],
    pub range_change: usize,
    pub no_calibration: usize,
    pub no_spin_phase: usize,
    pub no_attitude: usize,
    /// Bit 12: the table's offset σ above the threshold.
    #[serde(default)]
    pub uncertain: usize,
}

impl FlagCounts {
    pub fn of(flags: &[u32]) -> Self {
        let one = |f: u32| {
            let b = |m: u32| usize::from(f & m != 0);
            FlagCounts {
                samples: 1,
                good: usize::from(f == 0),
                fill: b(flag::FILL),
                saturated: [b(flag::SAT_B1), b(flag::SAT_B2), b(flag::SAT_B3)],
                range_change: b(flag::RANGE_CHANGE),
                no_calibration: b(flag::NO_CALIBRATION),
                no_spin_phase: b(flag::NO_SPIN_PHASE),
                no_attitude: b(flag::NO_ATTITUDE),
                uncertain: b(flag::UNCERTAIN),
            }
        };
        flags
            .par_iter()
            .fold(FlagCounts::default, |a, &f| a.add(&one(f)))
            .reduce(FlagCounts::default, |a, b| a.add(&b))
    }

    pub fn add(&self, o: &FlagCounts) -> FlagCounts {
        FlagCounts {
            samples: self.samples + o.samples,
            good: self.good + o.good,
            fill: self.fill + o.fill,
            saturated: [
                self.saturated[0] + o.saturated[0],
                self.saturated[1] + o.saturated[1],
                self.saturated[2] + o.saturated[2],
            ],
            range_change: self.range_change + o.range_change,
            no_calibration: self.no_calibration + o.no_calibration,
            no_spin_phase: self.no_spin_phase + o.no_spin_phase,
            no_attitude: self.no_attitude + o.no_attitude,
            uncertain: self.uncertain + o.uncertain,
        }
    }
}

/// Calibrated vectors, one per input sample: [x, y, z, |B|] in nT (f32 as the
/// products store them; NaN where a frame cannot be computed, see the flags).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frames {
    /// BCS = OMB (spinning, orthogonalised sensor frame).
    pub bcs: Vec<[f32; 4]>,
    pub dmpa: Vec<[f32; 4]>,
    pub gse: Vec<[f32; 4]>,
    pub gsm: Vec<[f32; 4]>,
    /// [`flag`] bits per sample.
    pub flags: Vec<u32>,
    pub counts: FlagCounts,
}

const NAN4: [f32; 4] = [f32::NAN; 4];

/// b_123 sample invalid (the L1 fill value, or not finite)?
#[inline]
pub fn is_fill(b: &[f32; 3]) -> bool {
    b.iter().any(|&x| !x.is_finite() || x <= -1e30)
}

/// One sample to OMB: M⁻¹·(b − O), in f64.
#[inline]
pub fn calibrate_sample(cal: &crate::table::SampleCal, b: Vec3) -> Vec3 {
    mat_vec(
        &cal.minv,
        [b[0] - cal.o[0], b[1] - cal.o[1], b[2] - cal.o[2]],
    )
}

#[inline]
fn with_mag(v: Vec3, mag: f64) -> [f32; 4] {
    [v[0] as f32, v[1] as f32, v[2] as f32, mag as f32]
}

/// Windows [last sample before − w, first sample after + w] around range changes.
fn range_change_windows(epoch: &[i64], range: &[u8], w_ns: i64) -> Vec<(i64, i64)> {
    (1..epoch.len())
        .filter(|&i| range[i] != range[i - 1])
        .map(|i| {
            (
                epoch[i - 1].saturating_sub(w_ns),
                epoch[i].saturating_add(w_ns),
            )
        })
        .collect()
}

struct Ctx<'a> {
    inp: &'a CalibrateInput<'a>,
    evals: &'a [&'a TableEval],
    spin: SpinPhase<'a>,
    att: Attitude<'a>,
    windows: Vec<(i64, i64)>,
    sat: [f64; 2],
    alpha: f64,
    sigma_flag: f64,
}

struct Out<'o> {
    bcs: &'o mut [[f32; 4]],
    dmpa: &'o mut [[f32; 4]],
    gse: &'o mut [[f32; 4]],
    gsm: &'o mut [[f32; 4]],
    flags: &'o mut [u32],
}

/// One chunk of samples through the chain, once per table: the spin phase, the
/// attitude and the GSM angle of a sample are found once and used for every table.
fn run_chunk(ctx: &Ctx, start: usize, outs: &mut [Out]) -> Result<(), CalibrateError> {
    let Some(n) = outs.first().map(|o| o.flags.len()) else {
        return Ok(());
    };
    let inp = ctx.inp;
    let epoch = &inp.epoch[start..start + n];
    let mut spin = ctx.spin.cursor();
    let mut att = ctx.att.cursor();
    let mut clock = gsm::GsmClock::new(true);
    let mut win = ctx.windows.partition_point(|w| w.1 < epoch[0]);
    for (j, &t) in epoch.iter().enumerate() {
        let i = start + j;
        let mut f0 = 0u32;
        while win < ctx.windows.len() && ctx.windows[win].1 < t {
            win += 1;
        }
        if win < ctx.windows.len() && ctx.windows[win].0 <= t {
            f0 |= flag::RANGE_CHANGE;
        }
        let b = &inp.b_123[i];
        for o in outs.iter_mut() {
            o.bcs[j] = NAN4;
            o.dmpa[j] = NAN4;
            o.gse[j] = NAN4;
            o.gsm[j] = NAN4;
        }
        if is_fill(b) {
            for o in outs.iter_mut() {
                o.flags[j] = f0 | flag::FILL;
            }
            continue;
        }
        // Range codes were checked up front.
        let range = if inp.range[i] == 0 {
            FieldRange::Low
        } else {
            FieldRange::High
        };
        let lim = ctx.sat[range.code() as usize];
        for (k, &x) in b.iter().enumerate() {
            if (x as f64).abs() >= lim {
                f0 |= flag::SAT[k];
            }
        }
        // The geometry of the sample, found when a table first needs it.
        let mut geometry: Option<SampleGeometry> = None;
        let mut angle: Option<(f64, f64)> = None;
        for (eval, o) in ctx.evals.iter().zip(outs.iter_mut()) {
            let mut f = f0;
            let Some(cal) = eval.at(range, Tt2000(t)) else {
                o.flags[j] = f | flag::NO_CALIBRATION;
                continue;
            };
            // NaN (a table without σ) never flags.
            if cal.sigma[0] > ctx.sigma_flag || cal.sigma[1] > ctx.sigma_flag {
                f |= flag::UNCERTAIN;
            }
            let omb = calibrate_sample(&cal, [b[0] as f64, b[1] as f64, b[2] as f64]);
            let mag = (omb[0] * omb[0] + omb[1] * omb[1] + omb[2] * omb[2]).sqrt();
            o.bcs[j] = with_mag(omb, mag);
            let (basis, phi) = *geometry.get_or_insert_with(|| {
                let basis = att.axis_at(t).and_then(dmpa_basis_gse);
                (basis, spin.phase(t))
            });
            if basis.is_none() {
                f |= flag::NO_ATTITUDE;
            }
            let Some(phi) = phi else {
                o.flags[j] = f | flag::NO_SPIN_PHASE;
                continue;
            };
            let d = omb_to_dmpa(omb, phi + ctx.alpha);
            o.dmpa[j] = with_mag(d, mag);
            o.flags[j] = f;
            let Some(m) = basis else {
                continue;
            };
            let g = mat_vec(&m, d);
            o.gse[j] = with_mag(g, mag);
            let (c, s) = match angle {
                Some(a) => a,
                None => *angle.insert(clock.angle(t)?),
            };
            o.gsm[j] = with_mag([g[0], c * g[1] + s * g[2], -s * g[1] + c * g[2]], mag);
        }
    }
    Ok(())
}

/// Calibrate every sample to BCS/OMB with the table, despin to DMPA, rotate to GSE
/// and GSM. Samples are never dropped: where a frame cannot be computed its vector is
/// NaN and the flag says why. Runs on the current rayon pool (use
/// `ThreadPool::install` to choose the thread count).
pub fn calibrate(
    input: &CalibrateInput,
    eval: &TableEval,
    cfg: &CalibrateConfig,
) -> Result<Frames, CalibrateError> {
    let mut v = calibrate_many(input, &[eval], cfg)?;
    Ok(v.pop().unwrap_or_default())
}

/// [`calibrate`] with several tables at once (L2pre and L2 of one day): the frames
/// of each table, equal value for value to [`calibrate`] with that table alone; the
/// spin phase, attitude and GSM rotation of each sample are computed once.
pub fn calibrate_many(
    input: &CalibrateInput,
    evals: &[&TableEval],
    cfg: &CalibrateConfig,
) -> Result<Vec<Frames>, CalibrateError> {
    cfg.validate()?;
    let n = input.epoch.len();
    check_len("b_123", input.b_123.len(), n)?;
    check_len("range", input.range.len(), n)?;
    check_increasing("epoch", input.epoch)?;
    if let Some(i) = input.range.iter().position(|&r| r > 1) {
        return Err(CalibrateError::BadRange {
            index: i,
            value: input.range[i],
        });
    }
    if !input.sensor1_azimuth_deg.is_finite() {
        return Err(CalibrateError::Config(format!(
            "sensor1_azimuth_deg is not finite: {}",
            input.sensor1_azimuth_deg
        )));
    }
    let spin = SpinPhase::new(input.sun_epoch, cfg.max_pulse_gap_spins)?;
    let att = Attitude::new(input.state_epoch, input.spin_axis_gse, cfg.max_state_gap_s)?;
    let w_ns = (cfg.range_change_window_s * 1e9).min(i64::MAX as f64) as i64;
    let ctx = Ctx {
        inp: input,
        evals,
        spin,
        att,
        windows: range_change_windows(input.epoch, input.range, w_ns),
        sat: [
            cfg.saturation_fraction * cfg.range_limit_nt[0],
            cfg.saturation_fraction * cfg.range_limit_nt[1],
        ],
        alpha: input.sensor1_azimuth_deg.to_radians(),
        sigma_flag: cfg.sigma_flag_nt,
    };
    let mut frames: Vec<Frames> = evals
        .iter()
        .map(|_| Frames {
            bcs: vec![[0.0; 4]; n],
            dmpa: vec![[0.0; 4]; n],
            gse: vec![[0.0; 4]; n],
            gsm: vec![[0.0; 4]; n],
            flags: vec![0; n],
            counts: FlagCounts::default(),
        })
        .collect();
    let c = cfg.chunk_len;
    {
        // Per chunk of samples, its slice of every table's frames.
        let mut chunks: Vec<Vec<Out>> = (0..n.div_ceil(c)).map(|_| Vec::new()).collect();
        for fr in frames.iter_mut() {
            let parts = fr
                .bcs
                .chunks_mut(c)
                .zip(fr.dmpa.chunks_mut(c))
                .zip(fr.gse.chunks_mut(c))
                .zip(fr.gsm.chunks_mut(c))
                .zip(fr.flags.chunks_mut(c));
            for (k, ((((bcs, dmpa), gse), gsm), flags)) in parts.enumerate() {
                chunks[k].push(Out {
                    bcs,
                    dmpa,
                    gse,
                    gsm,
                    flags,
                });
            }
        }
        chunks
            .into_par_iter()
            .enumerate()
            .try_for_each(|(k, mut outs)| run_chunk(&ctx, k * c, &mut outs))?;
    }
    for fr in frames.iter_mut() {
        fr.counts = FlagCounts::of(&fr.flags);
    }
    Ok(frames)
}

/// Spacecraft positions on the state times: [X, Y, Z, R] in km.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Positions {
    pub r_gse: Vec<[f32; 4]>,
    pub r_gsm: Vec<[f32; 4]>,
}

/// Positions in GSE and GSM (the GSM rotation at each state time). A non-finite
/// input position gives NaN there.
pub fn positions(state_epoch: &[i64], pos_gse: &[[f64; 3]]) -> Result<Positions, CalibrateError> {
    check_len("pos_gse", pos_gse.len(), state_epoch.len())?;
    check_increasing("state_epoch", state_epoch)?;
    let n = state_epoch.len();
    let mut p = Positions {
        r_gse: vec![[0.0; 4]; n],
        r_gsm: vec![[0.0; 4]; n],
    };
    const C: usize = 4096;
    p.r_gse
        .par_chunks_mut(C)
        .zip(p.r_gsm.par_chunks_mut(C))
        .enumerate()
        .try_for_each(|(k, (gse, gsm))| -> Result<(), CalibrateError> {
            let t = &state_epoch[k * C..k * C + gse.len()];
            let mut clock = gsm::GsmClock::new(false);
            for (j, &ti) in t.iter().enumerate() {
                let r = pos_gse[k * C + j];
                let mag = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
                gse[j] = with_mag(r, mag);
                let (c, s) = clock.angle(ti)?;
                gsm[j] = with_mag([r[0], c * r[1] + s * r[2], -s * r[1] + c * r[2]], mag);
            }
            Ok(())
        })?;
    Ok(p)
}
