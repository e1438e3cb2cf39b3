//! Temperature model of the spin-plane offsets O1, O2 (see `docs/temperature-model.md`).
//!
//! From the per-interval dynamic offsets ([`OffsetSample`]), the housekeeping sensor
//! temperature and the orbit boundaries, [`fit`] builds a [`TempModel`]:
//!
//! - per sensor axis and per sliding window of `block_orbits` orbits, an ambient branch
//!   o^A(T) (linear B-spline, 1 °C knots, second-difference penalty, weights 1/σ²) and,
//!   where the window holds eclipse samples (dT/dt < threshold), an eclipse branch
//!   o^E(T) = o^A(T) + δ(T) with δ on adaptive bins of ≥ 15 points;
//! - discrete level jumps between consecutive orbits (free level per orbit, tested
//!   against the level uncertainty and a minimum size), after which each segment
//!   between jumps has its own level and all share one shape;
//! - the time mapping o(t) = o^{A|E}(T_S(t)) + L_seg(t), the windows blended linearly in
//!   time between their centre orbits so that no step appears where windows meet.
//!
//! Pure science: slices in, structs out, no I/O.

pub mod fit;
pub mod grid;
pub mod pwlin;
pub mod spin;
pub mod steps;
pub mod synth;
pub mod thermal;

use crate::time::Tt2000;
use crate::types::Orbit;
use fit::{fit_axis, AxisFit, FitFail, Obs};
pub use pwlin::PwLinear;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
pub use thermal::{Smoothed, ThermalConfig, ThermalError};

/// One dynamic-offset interval, as the offsets stage delivers it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OffsetSample {
    /// TT2000 ns, interval centre.
    pub t: i64,
    pub orbit: i64,
    /// O1, O2 in nT (sensor frame).
    pub o: [f64; 2],
    /// 1σ of O1, O2 in nT.
    pub sigma: [f64; 2],
    /// Mean T_S over the interval, °C.
    pub temp: f64,
    /// Smoothed dT_S/dt at the interval, °C/s.
    pub dtdt: f64,
    pub good: bool,
    pub roi: bool,
}

/// Every parameter of the temperature model, with the defaults in [`Default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TempModelConfig {
    /// Smoothing of T_S and dT_S/dt.
    pub thermal: ThermalConfig,
    /// Orbits per fit window (default 7).
    pub block_orbits: usize,
    /// Orbits between consecutive window centres (default 1: a window per orbit).
    /// Must be ≤ block_orbits/2 so neighbouring windows overlap where they are blended.
    pub block_stride: usize,
    /// Knot spacing of o^A(T), °C (default 1).
    pub a_bin_width: f64,
    /// Second-difference penalty of o^A, in units of the mean data weight (default 1).
    pub a_penalty: f64,
    /// Fewest eclipse points per adaptive bin of δ(T) (default 15).
    pub e_min_per_bin: usize,
    /// Fewest eclipse points for any eclipse branch (default 4; between this and
    /// `e_min_per_bin` δ is a constant).
    pub e_min_points: usize,
    /// Slope-difference penalty of δ, in units of the mean data weight (default 1).
    pub e_penalty: f64,
    /// Points with |r|/σ > clip_nsigma·max(1, robust scale) are dropped (default 5).
    pub clip_nsigma: f64,
    /// Refits after clipping (default 3).
    pub clip_iterations: usize,
    /// Fewest usable points for a window fit (default 20).
    pub min_window_points: usize,
    /// Smallest jump reported, nT, on either axis (default 0.05).
    pub jump_min_nt: f64,
    /// Significance a jump needs on that axis, in σ of the level difference (default 5).
    pub jump_nsigma: f64,
    /// Fit a linear drift in time per window in the segment-level fits (default true).
    pub fit_drift: bool,
    /// Knots (s after the end of an eclipse stretch) of the post-eclipse recovery
    /// term ρ(τ) added to the ambient branch; ρ = 0 from the last knot on. Empty:
    /// no recovery term.
    pub recovery_knots_s: Vec<f64>,
    /// Slope-difference penalty of ρ, in units of the mean data weight (default 1).
    pub recovery_penalty: f64,
    /// Knots (s after the start of an eclipse stretch) of the onset term added to the
    /// eclipse branch; 0 from the last knot on. Empty: no onset term.
    pub onset_knots_s: Vec<f64>,
    /// Slope-difference penalty of the onset term (default 1).
    pub onset_penalty: f64,
    /// A candidate jump time inside an orbit is placed at the best-fitting sample
    /// boundary from this long before it (default 3600 s: a manoeuvre's spin-period
    /// step comes at its end, the offset step at any time during it) ...
    pub candidate_before_s: f64,
    /// ... to this long after it (default 900 s).
    pub candidate_after_s: f64,
    /// Spin-period steps (candidate jump times) are sought comparing this many spins
    /// on each side of a sun pulse (default 30) ...
    pub spin_step_half: usize,
    /// ... and need a relative step of at least this (default 1e-4; the period's
    /// slow drift changes it by ~1e-5 over 30 spins).
    pub spin_step_min_rel: f64,
    /// The branch switch at an eclipse edge leaves a small step (the branches are
    /// fitted separately; the true offset is continuous there). Half of it is taken
    /// out on each side by a linear ramp this long, s (default 600; 0: keep the step).
    pub seam_ramp_s: f64,
    /// Refit once with candidate jump times from steps in the residuals inside orbits
    /// (see [`steps`]), for jumps no spin-period step announced (default true).
    pub residual_steps: bool,
}

impl Default for TempModelConfig {
    fn default() -> Self {
        TempModelConfig {
            thermal: ThermalConfig::default(),
            block_orbits: 7,
            block_stride: 1,
            a_bin_width: 1.0,
            a_penalty: 1.0,
            e_min_per_bin: 15,
            e_min_points: 4,
            e_penalty: 1.0,
            clip_nsigma: 5.0,
            clip_iterations: 3,
            min_window_points: 20,
            jump_min_nt: 0.05,
            jump_nsigma: 5.0,
            fit_drift: true,
            recovery_knots_s: vec![
                0.0, 900.0, 1800.0, 3600.0, 5400.0, 7200.0, 10800.0, 14400.0, 21600.0, 32400.0,
            ],
            recovery_penalty: 1.0,
            onset_knots_s: vec![0.0, 600.0, 1200.0, 1800.0, 2700.0, 3600.0, 5400.0, 7200.0],
            onset_penalty: 1.0,
            candidate_before_s: 3600.0,
            candidate_after_s: 900.0,
            spin_step_half: 30,
            spin_step_min_rel: 1e-4,
            seam_ramp_s: 600.0,
            residual_steps: true,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TempModelError {
    #[error("invalid temperature-model configuration: {0}")]
    Config(String),
    #[error(transparent)]
    Thermal(#[from] ThermalError),
    #[error("no orbits given")]
    NoOrbits,
    #[error(
        "orbit boundaries: orbit {orbit} starts before the previous ends or ends before it starts"
    )]
    Orbits { orbit: i64 },
    #[error("no window could be fitted: {usable} usable samples (need {need} per window of {block} orbits)")]
    NoData {
        usable: usize,
        need: usize,
        block: usize,
    },
}

impl TempModelConfig {
    pub fn validate(&self) -> Result<(), TempModelError> {
        self.thermal.validate()?;
        let bad = |m: &str| Err(TempModelError::Config(m.to_string()));
        if self.block_orbits == 0 || self.block_stride == 0 {
            return bad("block_orbits and block_stride must be ≥ 1");
        }
        if self.block_stride > 1 && self.block_stride > self.block_orbits / 2 {
            return bad("block_stride must be ≤ block_orbits/2");
        }
        if !(self.a_bin_width > 0.0 && self.a_bin_width.is_finite()) {
            return bad("a_bin_width must be > 0");
        }
        let nonneg = [
            self.a_penalty,
            self.e_penalty,
            self.jump_min_nt,
            self.jump_nsigma,
        ];
        if nonneg.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return bad("penalties and jump limits must be finite and ≥ 0");
        }
        if self.clip_nsigma.is_nan() || self.clip_nsigma <= 0.0 {
            return bad("clip_nsigma must be > 0");
        }
        let rk = &self.recovery_knots_s;
        if rk.len() == 1
            || rk.iter().any(|v| !v.is_finite())
            || rk.windows(2).any(|w| w[1] <= w[0])
            || rk.first().is_some_and(|&v| v != 0.0)
            || !(self.recovery_penalty.is_finite() && self.recovery_penalty >= 0.0)
        {
            return bad(
                "recovery_knots_s must be empty or increasing from 0, recovery_penalty ≥ 0",
            );
        }
        if self.e_min_per_bin == 0 {
            return bad("e_min_per_bin must be ≥ 1");
        }
        if !(self.seam_ramp_s.is_finite() && self.seam_ramp_s >= 0.0) {
            return bad("seam_ramp_s must be finite and ≥ 0");
        }
        Ok(())
    }
}

/// A detected offset jump at an orbit boundary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Jump {
    /// TT2000 ns: the boundary (end of `orbit_before`); the new level holds from here.
    pub t: i64,
    pub orbit_before: i64,
    pub orbit_after: i64,
    /// Level after − before, nT (O1, O2), from the segment-level fit.
    pub d: [f64; 2],
    /// 1σ of `d`, nT.
    pub sigma: [f64; 2],
}

/// The level-difference test at one boundary between consecutive orbits with data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoundaryTest {
    pub t: i64,
    pub orbit_before: i64,
    pub orbit_after: i64,
    /// Per-orbit level difference (after − before), nT, and its 1σ.
    pub d: [f64; 2],
    pub sigma: [f64; 2],
    pub jump: bool,
}

/// One fitted window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowFit {
    pub first_orbit: i64,
    pub last_orbit: i64,
    /// Centre of the window's centre orbit, TT2000 ns (blending node).
    pub t_centre: i64,
    /// o^A per axis.
    pub a: [PwLinear; 2],
    /// δ = o^E − o^A per axis (None: no eclipse branch in this window).
    pub e: [Option<PwLinear>; 2],
    /// Post-eclipse recovery ρ(τ) per axis, τ in s since the stretch end (None: none).
    #[serde(default)]
    pub r: [Option<PwLinear>; 2],
    /// Eclipse onset term per axis, τ in s since the stretch start (None: none).
    #[serde(default)]
    pub s: [Option<PwLinear>; 2],
    /// Level per global segment (segments outside the window take the nearest one's).
    pub levels: Vec<[f64; 2]>,
    /// Drift per axis, nT/day, about `t_centre`.
    pub drift: [f64; 2],
    pub n_used: [usize; 2],
    pub n_clipped: [usize; 2],
    /// √(χ²/dof) per axis.
    pub chi_red: [f64; 2],
}

impl WindowFit {
    /// The temperature curve of a branch at T_S: o^A(T), plus δ(T) on the eclipse
    /// branch where the window has one.
    #[inline]
    pub fn branch(&self, axis: usize, temp: f64, eclipse: bool) -> f64 {
        let a = self.a[axis].eval(temp);
        match (&self.e[axis], eclipse) {
            (Some(e), true) => a + e.eval(temp),
            _ => a,
        }
    }

    /// The level of segment `seg` (clamped to the window's) plus the drift at t.
    #[inline]
    pub fn level(&self, axis: usize, t: i64, seg: usize) -> f64 {
        let days = (t - self.t_centre) as f64 / DAY_NS;
        let seg = seg.min(self.levels.len().saturating_sub(1));
        self.levels.get(seg).map_or(0.0, |l| l[axis]) + self.drift[axis] * days
    }

    /// This window's own o_axis at t for a given T_S, branch and segment (no blending),
    /// without the recovery term.
    #[inline]
    pub fn value(&self, axis: usize, t: i64, temp: f64, eclipse: bool, seg: usize) -> f64 {
        self.value_rec(axis, t, temp, eclipse, f64::NAN, seg)
    }

    /// As [`WindowFit::value`], with `rec` the seconds since the end of the last
    /// eclipse stretch on the ambient branch, since its start on the eclipse branch
    /// (NaN: none).
    #[inline]
    pub fn value_rec(
        &self,
        axis: usize,
        t: i64,
        temp: f64,
        eclipse: bool,
        rec: f64,
        seg: usize,
    ) -> f64 {
        let mut v = self.branch(axis, temp, eclipse) + self.level(axis, t, seg);
        if eclipse {
            if let (Some(s), true) = (&self.s[axis], rec.is_finite()) {
                if rec < *s.knots.last().unwrap() {
                    v += s.eval(rec);
                }
            }
        } else if rec.is_finite() {
            if let Some(r) = &self.r[axis] {
                if rec < *r.knots.last().unwrap() {
                    v += r.eval(rec);
                }
            }
        }
        v
    }
}

/// The fitted model; evaluate it with [`TempModel::eval`].
#[derive(Clone, Debug)]
pub struct TempModel {
    pub config: TempModelConfig,
    pub smoothed: Smoothed,
    pub jumps: Vec<Jump>,
    pub boundary_tests: Vec<BoundaryTest>,
    pub windows: Vec<WindowFit>,
    /// Samples not used at all (bad, non-finite, σ ≤ 0, outside every orbit).
    pub n_unusable: usize,
    /// Windows that could not be fitted (too few points or singular), by centre orbit.
    pub skipped_windows: Vec<i64>,
    /// The ramps that make o(t) continuous at the eclipse edges, sorted by time.
    pub seams: Vec<Seam>,
    /// o(t) at its nodes: what [`TempModel::eval`] interpolates.
    pub grid: grid::NodeGrid,
}

/// The step of the raw model at an eclipse edge `t`, taken out half on each side:
/// +half·(1 − (t − x)/before) for x in [t − before, t), −half·(1 − (x − t)/after) for
/// x in [t, t + after).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Seam {
    pub t: i64,
    /// Half the raw step o(t) − o(t − 1 ns), nT, per axis.
    pub half: [f64; 2],
    pub before_ns: i64,
    pub after_ns: i64,
}

impl Seam {
    #[inline]
    fn correction(&self, x: i64) -> [f64; 2] {
        let f = if x < self.t {
            let d = self.t - x;
            if d > self.before_ns {
                return [0.0; 2];
            }
            1.0 - d as f64 / self.before_ns as f64
        } else {
            let d = x - self.t;
            if d >= self.after_ns {
                return [0.0; 2];
            }
            -(1.0 - d as f64 / self.after_ns as f64)
        };
        [f * self.half[0], f * self.half[1]]
    }
}

const DAY_NS: f64 = 86_400e9;

/// Seconds from the end of the last eclipse stretch starting at or before t (0 inside
/// it), NaN if there is none.
fn since_exit(stretches: &[(i64, i64)], t: i64) -> f64 {
    let k = stretches.partition_point(|s| s.0 <= t);
    if k == 0 {
        return f64::NAN;
    }
    ((t - stretches[k - 1].1).max(0)) as f64 * 1e-9
}

/// Seconds from the start of the last eclipse stretch starting at or before t, NaN if
/// there is none.
fn since_entry(stretches: &[(i64, i64)], t: i64) -> f64 {
    let k = stretches.partition_point(|s| s.0 <= t);
    if k == 0 {
        return f64::NAN;
    }
    (t - stretches[k - 1].0) as f64 * 1e-9
}

/// Number of elements of sorted `v` that are ≤ t, with a forward-moving hint.
#[inline]
fn count_le(v: &[i64], t: i64, hint: &mut usize) -> usize {
    let mut k = *hint;
    if k > v.len() || (k > 0 && v[k - 1] > t) {
        k = v.partition_point(|&x| x <= t);
    } else {
        while k < v.len() && v[k] <= t {
            k += 1;
        }
    }
    *hint = k;
    k
}

/// A piece of an orbit: the whole orbit, or the part between candidate jump times
/// inside it.
#[derive(Clone, Copy, Debug)]
struct Cell {
    orbit: usize,
    /// End of the cell (exclusive), TT2000 ns.
    t1: i64,
}

struct Prepared {
    cells: Vec<Cell>,
    /// First cell of every orbit (and one past the last at the end).
    first_cell: Vec<usize>,
    /// Per axis, per cell: observations.
    obs: [Vec<Vec<(i64, Obs)>>; 2],
}

impl Prepared {
    /// Buckets the per-orbit observations into cells split at `splits` (sorted).
    fn new(orbits: &[Orbit], all: &[Vec<(i64, usize, Obs)>; 2], splits: &[i64]) -> Self {
        let mut cells = Vec::new();
        let mut first_cell = Vec::with_capacity(orbits.len() + 1);
        for (k, o) in orbits.iter().enumerate() {
            first_cell.push(cells.len());
            for &s in splits
                .iter()
                .filter(|&&s| s > o.start_tt2000_ns && s < o.end_tt2000_ns)
            {
                cells.push(Cell { orbit: k, t1: s });
            }
            cells.push(Cell {
                orbit: k,
                t1: o.end_tt2000_ns,
            });
        }
        first_cell.push(cells.len());
        let mut obs = [vec![Vec::new(); cells.len()], vec![Vec::new(); cells.len()]];
        for axis in 0..2 {
            for &(t, k, o) in &all[axis] {
                let c = (first_cell[k]..first_cell[k + 1])
                    .find(|&c| t < cells[c].t1)
                    .unwrap_or(first_cell[k + 1] - 1);
                obs[axis][c].push((t, o));
            }
        }
        Prepared {
            cells,
            first_cell,
            obs,
        }
    }
    fn has_data(&self, c: usize) -> bool {
        !self.obs[0][c].is_empty() || !self.obs[1][c].is_empty()
    }
}

fn window_range(n: usize, centre: usize, block: usize) -> (usize, usize) {
    if n <= block {
        return (0, n - 1);
    }
    let lo = centre.saturating_sub((block - 1) / 2).min(n - block);
    (lo, lo + block - 1)
}

/// Fits both axes over the cells of orbits lo..=hi with the given piece of every cell.
fn fit_window(
    prep: &Prepared,
    lo: usize,
    hi: usize,
    piece_of_cell: &dyn Fn(usize) -> usize,
    n_pieces: usize,
    drift: Option<i64>,
    cfg: &TempModelConfig,
) -> Result<[AxisFit; 2], FitFail> {
    let mut out = Vec::with_capacity(2);
    for axis in 0..2 {
        let mut obs = Vec::new();
        for c in prep.first_cell[lo]..prep.first_cell[hi + 1] {
            let p = piece_of_cell(c);
            obs.extend(prep.obs[axis][c].iter().map(|(t, o)| Obs {
                piece: p,
                days: drift.map_or(0.0, |r| (t - r) as f64 / DAY_NS),
                ..*o
            }));
        }
        out.push(fit_axis(&obs, n_pieces, drift.is_some(), cfg)?);
    }
    let b = out.pop().unwrap();
    let a = out.pop().unwrap();
    Ok([a, b])
}

/// Fits the temperature model with jumps sought at orbit boundaries only.
///
/// `hk_t`/`hk_temp`: the housekeeping T_S series (TT2000 ns, °C); `orbits`: (orbit
/// number, start, end) in time order, TT2000 ns, a sample at `start` belonging to the
/// orbit. Samples' `temp`/`dtdt` classify them; where `dtdt` is NaN the housekeeping
/// derivative at `t` is used instead.
pub fn fit(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    fit_with_candidates(samples, hk_t, hk_temp, orbits, &[], cfg)
}

/// As [`fit_with_candidates`], then, with [`TempModelConfig::residual_steps`], once
/// more with the candidates that the residuals' steps add (those not already within
/// the placement window of a given candidate, nor within an hour of a found jump).
pub fn fit_auto(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    candidates: &[i64],
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    cfg.validate()?;
    let smoothed = thermal::smooth(hk_t, hk_temp, &cfg.thermal)?;
    let m = fit_smoothed(samples, smoothed.clone(), orbits, candidates, cfg)?;
    if !cfg.residual_steps {
        return Ok(m);
    }
    let (before, after) = (
        (cfg.candidate_before_s * 1e9) as i64,
        (cfg.candidate_after_s * 1e9) as i64,
    );
    const HOUR: i64 = 3_600_000_000_000;
    let new: Vec<i64> =
        steps::residual_step_candidates(&m, samples, cfg.jump_min_nt, cfg.jump_nsigma)
            .into_iter()
            .filter(|&c| {
                !candidates
                    .iter()
                    .any(|&x| c >= x - before && c <= x + after)
                    && !m.jumps.iter().any(|j| (j.t - c).abs() < HOUR)
                    && !orbits.iter().any(|o| {
                        (o.start_tt2000_ns - c).abs() < HOUR || (o.end_tt2000_ns - c).abs() < HOUR
                    })
            })
            .collect();
    if new.is_empty() {
        return Ok(m);
    }
    let all: Vec<i64> = candidates.iter().copied().chain(new).collect();
    fit_smoothed(samples, smoothed, orbits, &all, cfg)
}

/// As [`fit`], with candidate jump times inside orbits (e.g. spin-period steps at
/// manoeuvres). Each candidate is moved to the boundary between consecutive samples
/// within [`TempModelConfig::candidate_before_s`] before to
/// [`TempModelConfig::candidate_after_s`] after it that fits best (least χ² with a
/// free level on each side), then tested like an orbit boundary.
pub fn fit_with_candidates(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    candidates: &[i64],
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    cfg.validate()?;
    let smoothed = thermal::smooth(hk_t, hk_temp, &cfg.thermal)?;
    fit_smoothed(samples, smoothed, orbits, candidates, cfg)
}

/// [`fit_with_candidates`] on an already smoothed T_S (of the same configuration).
fn fit_smoothed(
    samples: &[OffsetSample],
    smoothed: Smoothed,
    orbits: &[Orbit],
    candidates: &[i64],
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    if orbits.is_empty() {
        return Err(TempModelError::NoOrbits);
    }
    for (i, o) in orbits.iter().enumerate() {
        if o.end_tt2000_ns <= o.start_tt2000_ns
            || (i > 0 && o.start_tt2000_ns < orbits[i - 1].end_tt2000_ns)
        {
            return Err(TempModelError::Orbits { orbit: o.number });
        }
    }
    let n = orbits.len();
    let index: HashMap<i64, usize> = orbits
        .iter()
        .enumerate()
        .map(|(i, o)| (o.number, i))
        .collect();
    let starts: Vec<i64> = orbits.iter().map(|o| o.start_tt2000_ns).collect();

    // Usable observations per axis, with their orbit index.
    let mut all: [Vec<(i64, usize, Obs)>; 2] = [Vec::new(), Vec::new()];
    let mut n_unusable = 0;
    let mut usable = 0;
    for s in samples {
        let k = index.get(&s.orbit).copied().or_else(|| {
            let k = starts.partition_point(|&x| x <= s.t).checked_sub(1)?;
            (s.t < orbits[k].end_tt2000_ns).then_some(k)
        });
        let dtdt = if s.dtdt.is_finite() {
            s.dtdt
        } else {
            smoothed.dtdt_at(Tt2000(s.t))
        };
        let (Some(k), true, true, true) = (k, s.good, s.temp.is_finite(), dtdt.is_finite()) else {
            n_unusable += 1;
            continue;
        };
        let mut any = false;
        for (axis, list) in all.iter_mut().enumerate() {
            let (y, sg) = (s.o[axis], s.sigma[axis]);
            if y.is_finite() && sg.is_finite() && sg > 0.0 {
                let eclipse = dtdt < cfg.thermal.dtdt_threshold;
                let o = Obs {
                    temp: s.temp,
                    y,
                    w: 1.0 / (sg * sg),
                    eclipse,
                    piece: 0,
                    days: 0.0,
                    rec: if eclipse {
                        f64::NAN
                    } else {
                        since_exit(&smoothed.stretches, s.t)
                    },
                    ons: if eclipse {
                        since_entry(&smoothed.stretches, s.t)
                    } else {
                        f64::NAN
                    },
                };
                list.push((s.t, k, o));
                any = true;
            }
        }
        if any {
            usable += 1;
        } else {
            n_unusable += 1;
        }
    }
    for v in all.iter_mut() {
        v.sort_by_key(|x| x.0);
    }
    let block = cfg.block_orbits;

    // Candidate jump times inside orbits, each moved to its best-fitting boundary.
    let mut splits = Vec::new();
    // Trial fits without clipping, so that their χ² are comparable (a misplaced step
    // would otherwise be clipped away).
    let trial_cfg = TempModelConfig {
        clip_iterations: 0,
        ..cfg.clone()
    };
    let mut cands: Vec<i64> = candidates.to_vec();
    cands.sort_unstable();
    for &c in &cands {
        let Some(k) = starts.partition_point(|&x| x <= c).checked_sub(1) else {
            continue;
        };
        if c >= orbits[k].end_tt2000_ns {
            continue;
        }
        let (a, b) = (
            c - (cfg.candidate_before_s * 1e9) as i64,
            c + (cfg.candidate_after_s * 1e9) as i64,
        );
        let ts: Vec<i64> = all[0].iter().filter(|x| x.1 == k).map(|x| x.0).collect();
        let mut best: Option<(f64, i64)> = None;
        for w in ts.windows(2) {
            let tb = w[0] / 2 + w[1] / 2;
            if tb < a || tb > b {
                continue;
            }
            let mut sp = splits.clone();
            sp.push(tb);
            sp.sort_unstable();
            let prep = Prepared::new(orbits, &all, &sp);
            let (lo, hi) = window_range(n, k, block.max(2));
            let c0 = prep.first_cell[lo];
            let np = prep.first_cell[hi + 1] - c0;
            let Ok(f) = fit_window(&prep, lo, hi, &|q| q - c0, np, None, &trial_cfg) else {
                continue;
            };
            let chi2 = f[0].chi2 + f[1].chi2;
            if best.is_none_or(|(x, _)| chi2 < x) {
                best = Some((chi2, tb));
            }
        }
        if let Some((_, tb)) = best {
            splits.push(tb);
            splits.sort_unstable();
        }
    }
    let prep = Prepared::new(orbits, &all, &splits);
    let cells = &prep.cells;
    let nc = cells.len();
    let has_data: Vec<usize> = (0..nc).filter(|&c| prep.has_data(c)).collect();

    // Pass 1: per-cell levels, test each boundary between consecutive data cells.
    let mut boundary_tests = Vec::new();
    let mut jump_after: Vec<usize> = Vec::new(); // cell index p: jump between p and next data cell
    for w in has_data.windows(2) {
        let (p, q) = (w[0], w[1]);
        let (lo, hi) = window_range(n, cells[p].orbit, block.max(2));
        let (lo, hi) = (lo.min(cells[p].orbit), hi.max(cells[q].orbit));
        let c0 = prep.first_cell[lo];
        let np = prep.first_cell[hi + 1] - c0;
        let Ok(f) = fit_window(&prep, lo, hi, &|k| k - c0, np, None, cfg) else {
            continue;
        };
        let (Some(d0), Some(d1)) = (
            f[0].level_diff(p - c0, q - c0),
            f[1].level_diff(p - c0, q - c0),
        ) else {
            continue;
        };
        let d = [d0.0, d1.0];
        let sigma = [d0.1, d1.1];
        let jump = (0..2)
            .any(|a| d[a].abs() >= cfg.jump_min_nt && d[a].abs() > cfg.jump_nsigma * sigma[a]);
        if jump {
            jump_after.push(p);
        }
        boundary_tests.push(BoundaryTest {
            t: cells[p].t1,
            orbit_before: orbits[cells[p].orbit].number,
            orbit_after: orbits[cells[q].orbit].number,
            d,
            sigma,
            jump,
        });
    }
    // Segments: cell k is in segment (number of jumps after cells < k).
    let seg_of_cell: Vec<usize> = (0..nc)
        .map(|k| jump_after.iter().filter(|&&p| p < k).count())
        .collect();
    let n_seg = jump_after.len() + 1;

    // Jump sizes from a segment-level fit around each jump.
    let mut jumps = Vec::new();
    for &p in &jump_after {
        let q = *has_data.iter().find(|&&k| k > p).unwrap_or(&p);
        let (lo, hi) = window_range(n, cells[p].orbit, block.max(2));
        let (lo, hi) = (lo.min(cells[p].orbit), hi.max(cells[q].orbit));
        let s0 = seg_of_cell[prep.first_cell[lo]];
        let np = seg_of_cell[prep.first_cell[hi + 1] - 1] - s0 + 1;
        let drift = cfg.fit_drift.then_some(cells[p].t1);
        let Ok(f) = fit_window(&prep, lo, hi, &|k| seg_of_cell[k] - s0, np, drift, cfg) else {
            continue;
        };
        let (sp, sq) = (seg_of_cell[p] - s0, seg_of_cell[q] - s0);
        let mut d = [f64::NAN; 2];
        let mut sigma = [f64::NAN; 2];
        for a in 0..2 {
            if let Some((v, s)) = f[a].level_diff(sp, sq) {
                d[a] = v;
                sigma[a] = s;
            }
        }
        jumps.push(Jump {
            t: cells[p].t1,
            orbit_before: orbits[cells[p].orbit].number,
            orbit_after: orbits[cells[q].orbit].number,
            d,
            sigma,
        });
    }

    // Final windows, centred every `block_stride` orbits, segment levels.
    let mut centres: Vec<usize> = (0..n).step_by(cfg.block_stride).collect();
    if *centres.last().unwrap() != n - 1 {
        centres.push(n - 1);
    }
    let mut windows = Vec::new();
    let mut skipped_windows = Vec::new();
    for &c in &centres {
        let (lo, hi) = window_range(n, c, block);
        let s0 = seg_of_cell[prep.first_cell[lo]];
        let np = seg_of_cell[prep.first_cell[hi + 1] - 1] - s0 + 1;
        let t_centre =
            orbits[c].start_tt2000_ns + (orbits[c].end_tt2000_ns - orbits[c].start_tt2000_ns) / 2;
        let drift = cfg.fit_drift.then_some(t_centre);
        let f = match fit_window(&prep, lo, hi, &|k| seg_of_cell[k] - s0, np, drift, cfg) {
            Ok(f) => f,
            Err(_) => {
                skipped_windows.push(orbits[c].number);
                continue;
            }
        };
        // Level of every global segment: its own, or the nearest fitted one's.
        let levels = (0..n_seg)
            .map(|s| {
                let mut out = [0.0; 2];
                for a in 0..2 {
                    let lv = &f[a].levels;
                    let local = s.saturating_sub(s0).min(np - 1);
                    let best = (0..np)
                        .filter(|&p| lv[p].is_some())
                        .min_by_key(|&p| p.abs_diff(local))
                        .and_then(|p| lv[p]);
                    out[a] = best.unwrap_or(0.0);
                }
                out
            })
            .collect();
        let [f0, f1] = f;
        windows.push(WindowFit {
            first_orbit: orbits[lo].number,
            last_orbit: orbits[hi].number,
            t_centre,
            drift: [f0.drift, f1.drift],
            n_used: [f0.n_used, f1.n_used],
            n_clipped: [f0.n_clipped, f1.n_clipped],
            chi_red: [f0.chi_red, f1.chi_red],
            a: [f0.a, f1.a],
            e: [f0.e, f1.e],
            r: [f0.r, f1.r],
            s: [f0.s, f1.s],
            levels,
        });
    }
    if windows.is_empty() {
        return Err(TempModelError::NoData {
            usable,
            need: cfg.min_window_points,
            block,
        });
    }
    let mut model = TempModel {
        config: cfg.clone(),
        smoothed,
        jumps,
        boundary_tests,
        windows,
        n_unusable,
        skipped_windows,
        seams: Vec::new(),
        grid: grid::NodeGrid::default(),
    };
    model.seams = model.make_seams();
    model.grid = model.build_grid();
    Ok(model)
}

/// Evaluation state for increasing times (any order is still correct, just slower).
struct EvalCursor {
    temp: thermal::Cursor,
    stretch: usize,
    seg: usize,
    win: usize,
    seam: usize,
}

impl TempModel {
    /// The segment (number of jumps at or before t) of time t.
    pub fn segment_at(&self, t: Tt2000) -> usize {
        self.jumps.iter().filter(|j| j.t <= t.0).count()
    }

    /// One seam per eclipse edge where the raw model steps; each ramp stays within
    /// half the gap to the neighbouring edge or jump, so ramps never overlap and never
    /// cross a jump.
    fn make_seams(&self) -> Vec<Seam> {
        let ramp = (self.config.seam_ramp_s * 1e9) as i64;
        if ramp <= 0 {
            return Vec::new();
        }
        let mut edges: Vec<i64> = self
            .smoothed
            .stretches
            .iter()
            .flat_map(|s| [s.0, s.1])
            .collect();
        edges.sort_unstable();
        edges.dedup();
        let mut fences: Vec<i64> = edges.iter().copied().chain(self.jump_times()).collect();
        fences.sort_unstable();
        fences.dedup();
        let mut seams = Vec::new();
        for &tb in &edges {
            let k = fences.partition_point(|&f| f < tb);
            let prev = k.checked_sub(1).map(|i| fences[i]);
            let next = fences.get(k + 1).copied();
            let before = prev.map_or(ramp, |p| ramp.min((tb - p) / 2));
            let after = next.map_or(ramp, |n| ramp.min((n - tb) / 2));
            if before <= 0 || after <= 0 {
                continue;
            }
            let [a, b] = self.eval_exact(&[tb - 1, tb]);
            let half = [0.5 * (a[1] - a[0]), 0.5 * (b[1] - b[0])];
            if half.iter().all(|h| h.is_finite()) {
                seams.push(Seam {
                    t: tb,
                    half,
                    before_ns: before,
                    after_ns: after,
                });
            }
        }
        seams
    }

    fn jump_times(&self) -> impl Iterator<Item = i64> + '_ {
        self.jumps.iter().map(|j| j.t)
    }

    /// o1(t), o2(t) at the given times, nT (NaN where T_S is not covered): the
    /// model at its nodes, linear in between ([`grid`]). O(len) for sorted times.
    pub fn eval(&self, t: &[i64]) -> [Vec<f64>; 2] {
        self.grid.eval(t)
    }

    /// The model itself at the given times (the branches of T_S(t), the time terms,
    /// the blend of the windows), not through its nodes; [`TempModel::eval`] differs
    /// from it by the blend's curvature between nodes only. O(len) for sorted times.
    pub fn eval_exact(&self, t: &[i64]) -> [Vec<f64>; 2] {
        let jt: Vec<i64> = self.jump_times().collect();
        let st_start: Vec<i64> = self.smoothed.stretches.iter().map(|s| s.0).collect();
        let centres: Vec<i64> = self.windows.iter().map(|w| w.t_centre).collect();
        let seam_t: Vec<i64> = self.seams.iter().map(|s| s.t).collect();
        let mut c = EvalCursor {
            temp: thermal::Cursor::default(),
            stretch: 0,
            seg: 0,
            win: 0,
            seam: 0,
        };
        let mut o1 = Vec::with_capacity(t.len());
        let mut o2 = Vec::with_capacity(t.len());
        for &x in t {
            let mut v = self.eval_one(&mut c, &jt, &st_start, &centres, x);
            // Seams: the one just before x (its after-ramp) and the one after (before-ramp).
            let k = count_le(&seam_t, x, &mut c.seam);
            for s in [k.checked_sub(1), Some(k)].into_iter().flatten() {
                if let Some(s) = self.seams.get(s) {
                    let d = s.correction(x);
                    v[0] += d[0];
                    v[1] += d[1];
                }
            }
            o1.push(v[0]);
            o2.push(v[1]);
        }
        [o1, o2]
    }

    /// o1, o2 at one time.
    pub fn eval_at(&self, t: Tt2000) -> [f64; 2] {
        let r = self.eval(&[t.0]);
        [r[0][0], r[1][0]]
    }

    /// The time a sample's switch-transient term takes, as the fit computes it: s since
    /// the start of the last eclipse stretch for an eclipse-branch sample, since its end
    /// otherwise (NaN: no stretch before t).
    pub fn switch_time(&self, t: Tt2000, eclipse: bool) -> f64 {
        let t = t.0;
        if eclipse {
            since_entry(&self.smoothed.stretches, t)
        } else {
            since_exit(&self.smoothed.stretches, t)
        }
    }

    /// Whether the time mapping uses the eclipse branch at `t`.
    pub fn is_eclipse(&self, t: Tt2000) -> bool {
        let t = t.0;
        let k = self.smoothed.stretches.partition_point(|s| s.0 <= t);
        k > 0 && t < self.smoothed.stretches[k - 1].1
    }

    #[inline]
    fn eval_one(
        &self,
        c: &mut EvalCursor,
        jt: &[i64],
        st_start: &[i64],
        centres: &[i64],
        t: i64,
    ) -> [f64; 2] {
        let temp = self.smoothed.eval_with(&mut c.temp, t);
        if temp.is_nan() {
            return [f64::NAN; 2];
        }
        let k = count_le(st_start, t, &mut c.stretch);
        let eclipse = k > 0 && t < self.smoothed.stretches[k - 1].1;
        let rec = if k > 0 && !eclipse {
            (t - self.smoothed.stretches[k - 1].1) as f64 * 1e-9
        } else if eclipse {
            (t - self.smoothed.stretches[k - 1].0) as f64 * 1e-9
        } else {
            f64::NAN
        };
        let seg = count_le(jt, t, &mut c.seg);
        let nc = count_le(centres, t, &mut c.win);
        let m = self.windows.len();
        let mut out = [0.0; 2];
        for (axis, o) in out.iter_mut().enumerate() {
            *o = if nc == 0 || nc == m {
                self.windows[nc.min(m - 1)].value_rec(axis, t, temp, eclipse, rec, seg)
            } else {
                let (w0, w1) = (&self.windows[nc - 1], &self.windows[nc]);
                let w = (t - w0.t_centre) as f64 / (w1.t_centre - w0.t_centre) as f64;
                (1.0 - w) * w0.value_rec(axis, t, temp, eclipse, rec, seg)
                    + w * w1.value_rec(axis, t, temp, eclipse, rec, seg)
            };
        }
        out
    }

    /// Times of the forced discontinuities of o(t), sorted: the jumps and the eclipse
    /// entries and exits without a seam. At such a time tb the model changes between
    /// t < tb and t ≥ tb.
    pub fn breaks(&self) -> Vec<i64> {
        let mut b: Vec<i64> = self.jump_times().collect();
        for s in &self.smoothed.stretches {
            for e in [s.0, s.1] {
                if !self.seams.iter().any(|x| x.t == e) {
                    b.push(e);
                }
            }
        }
        b.sort_unstable();
        b.dedup();
        b
    }
}
