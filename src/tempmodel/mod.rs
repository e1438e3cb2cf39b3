//! Temperature model of the spin-plane offsets O1, O2 (see `docs/temperature-model.md`).
//!
//! From the per-interval dynamic offsets ([`OffsetSample`]), the housekeeping sensor
//! temperature, the orbit boundaries and (where the ephemeris gives them) the eclipses,
//! [`fit_auto`] builds a [`TempModel`]:
//!
//! - per sensor axis and per sliding window of `block_orbits` orbits, an ambient branch
//!   o^A(T) (linear B-spline, 1 °C knots, second-difference penalty, weights 1/σ²);
//! - the eclipse response H(t): a first-order lag (one time constant τ per axis) of the
//!   cooling drive s(t)·((T_S − T_ref)/10)^p that each eclipse's shadow s = 1 − ν
//!   imposes ([`response`]), so that o^E = o^A + H is continuous at entry and exit
//!   and kinks exactly at the ephemeris edges; a direct step term c_s·s(t) where the
//!   data ask for one;
//! - discrete level jumps between consecutive orbits (free level per orbit, tested
//!   against the level uncertainty and a minimum size), after which each segment
//!   between jumps has its own level and all share one shape;
//! - the time mapping o(t) = o^A(T_S(t)) + H(t) + L_seg(t) + drift, the windows blended
//!   linearly in time between their centre orbits so that no step appears where
//!   windows meet.
//!
//! Every sample is compared with the model's mean over its interval, as the dynamic
//! offset is one. Pure science: slices in, structs out, no I/O.

pub mod fit;
pub mod grid;
pub mod pwlin;
pub mod response;
pub mod sigma;
pub mod spin;
pub mod steps;
pub mod synth;
pub mod thermal;

use crate::shadow::{Eclipse, ShadowConfig};
use crate::time::Tt2000;
use crate::types::Orbit;
use fit::{fit_axis, AxisFit, FitFail, Obs, Terms, NSUB};
pub use pwlin::PwLinear;
use response::{Drive, DriveSpec, Lagged, MAX_TERMS};
use serde::{Deserialize, Serialize};
pub use sigma::SigmaConfig;
use std::collections::HashMap;
pub use thermal::{Smoothed, ThermalConfig, ThermalError};

/// One dynamic-offset interval, as the offsets stage delivers it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OffsetSample {
    /// TT2000 ns, interval centre.
    pub t: i64,
    /// The interval [t_start, t_end), TT2000 ns; t_end ≤ t_start: unknown (the model
    /// then compares the sample with its value at `t`).
    #[serde(default)]
    pub t_start: i64,
    #[serde(default)]
    pub t_end: i64,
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
    /// Mean spin-axis field (OMB/DMPA z) over the interval, nT (NaN: unknown). It
    /// leaks into the spin-plane sensors through the error of the prior's dTheta.
    #[serde(default = "nan")]
    pub bz: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// Every parameter of the temperature model, with the defaults in [`Default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TempModelConfig {
    /// Smoothing of T_S and dT_S/dt.
    pub thermal: ThermalConfig,
    /// The Earth's shadow (eclipses from the ephemeris, [`crate::shadow`]).
    pub shadow: ShadowConfig,
    /// Orbits per fit window (default 7).
    pub block_orbits: usize,
    /// Orbits between consecutive window centres (default 1: a window per orbit).
    /// Must be ≤ block_orbits/2 so neighbouring windows overlap where they are blended.
    pub block_stride: usize,
    /// Knot spacing of o^A(T), °C (default 1).
    pub a_bin_width: f64,
    /// Second-difference penalty of o^A, in units of the mean data weight (default 1).
    pub a_penalty: f64,
    /// Terms of the eclipse drive, s·((T_S − T_ref)/10 °C)^p for p < this (default 3;
    /// 0: no eclipse response, at most 4).
    pub response_terms: usize,
    /// Where the fit's own σ exceeds this anywhere, nT, the fit is tried again with one
    /// temperature term of the drive ([`fit_auto`]; default 0.1, 0: never).
    pub response_fallback_nt: f64,
    /// Eclipse drive terms in the cooling rate, s·(−dT_S/dt / 10⁻³ °C/s)·((T_S −
    /// T_ref)/10 °C)^q for q < this (default 2, at most 2).
    pub response_rate_terms: usize,
    /// The response time constant τ is chosen per axis from this range, s ...
    pub response_tau_min_s: f64,
    pub response_tau_max_s: f64,
    /// ... on this many log-spaced values, then refined between the best neighbours
    /// (default 600–14400 s, 12).
    pub response_tau_steps: usize,
    /// Ridge on the response coefficients, in mean data weights (default 1e-6).
    pub response_ridge: f64,
    /// Sunlit cooling faster than each of these drives the response too, °C/s
    /// (hinge terms; default 2e-4, 3e-4, 4e-4; empty: no cooling drive) ...
    pub cooling_hinges_degc_s: Vec<f64>,
    /// ... except within this of an eclipse, s (default 900).
    pub cooling_margin_s: f64,
    /// Offer a direct step term c_s·s(t) at the eclipse edges, kept in a window only
    /// where |c_s| ≥ `edge_step_min_nt` and > `edge_step_nsigma` σ (default true).
    pub edge_step: bool,
    pub edge_step_min_nt: f64,
    pub edge_step_nsigma: f64,
    /// A geometric eclipse drives the response when a dT_S/dt stretch overlaps it
    /// widened by this on each side, s (default 1800).
    pub eclipse_match_s: f64,
    /// Fit the spin-axis coupling κ_i of each spin-plane sensor (the apparent offset
    /// κ_i·B_z that an error of the prior's dTheta_i leaves), one per axis for the
    /// whole history, and take it out of the offsets (default true).
    pub coupling: bool,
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
    /// Refit once with candidate jump times from steps in the residuals inside orbits
    /// (see [`steps`]), for jumps no spin-period step announced (default true).
    pub residual_steps: bool,
    /// How σ of o(t) is made ([`sigma`]).
    pub sigma: SigmaConfig,
}

impl Default for TempModelConfig {
    fn default() -> Self {
        TempModelConfig {
            thermal: ThermalConfig::default(),
            shadow: ShadowConfig::default(),
            block_orbits: 7,
            block_stride: 1,
            a_bin_width: 1.0,
            a_penalty: 1.0,
            response_terms: 3,
            response_fallback_nt: 0.1,
            response_rate_terms: 2,
            response_tau_min_s: 600.0,
            response_tau_max_s: 14_400.0,
            response_tau_steps: 12,
            response_ridge: 1e-6,
            cooling_hinges_degc_s: vec![2e-4, 3e-4, 4e-4],
            cooling_margin_s: 900.0,
            edge_step: true,
            edge_step_min_nt: 0.005,
            edge_step_nsigma: 5.0,
            eclipse_match_s: 1800.0,
            coupling: true,
            clip_nsigma: 5.0,
            clip_iterations: 3,
            min_window_points: 20,
            jump_min_nt: 0.05,
            jump_nsigma: 5.0,
            fit_drift: true,
            candidate_before_s: 3600.0,
            candidate_after_s: 900.0,
            spin_step_half: 30,
            spin_step_min_rel: 1e-4,
            residual_steps: true,
            sigma: SigmaConfig::default(),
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
        self.sigma.validate().map_err(TempModelError::Config)?;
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
            self.jump_min_nt,
            self.jump_nsigma,
            self.response_ridge,
            self.edge_step_min_nt,
            self.edge_step_nsigma,
            self.eclipse_match_s,
            self.response_fallback_nt,
        ];
        if nonneg.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return bad(
                "penalties, ridges, jump and step limits, eclipse_match_s must be finite and ≥ 0",
            );
        }
        if self.clip_nsigma.is_nan() || self.clip_nsigma <= 0.0 {
            return bad("clip_nsigma must be > 0");
        }
        if self.response_terms > 4 {
            return bad("response_terms must be ≤ 4");
        }
        if self.response_rate_terms > 2 {
            return bad("response_rate_terms must be ≤ 2");
        }
        let h = &self.cooling_hinges_degc_s;
        if h.len() + self.response_terms + self.response_rate_terms > MAX_TERMS
            || h.iter().any(|v| !(v.is_finite() && *v > 0.0))
            || !(self.cooling_margin_s.is_finite() && self.cooling_margin_s >= 0.0)
        {
            return bad("cooling_hinges_degc_s: at most 8 − response_terms − response_rate_terms values > 0; cooling_margin_s ≥ 0");
        }
        let (a, b) = (self.response_tau_min_s, self.response_tau_max_s);
        if !(a.is_finite() && b.is_finite() && a > 0.0 && b >= a) || self.response_tau_steps == 0 {
            return bad(
                "response_tau_min_s ≤ response_tau_max_s, both > 0, and response_tau_steps ≥ 1",
            );
        }
        Ok(())
    }
}

/// A detected offset jump at an orbit boundary or inside an orbit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Jump {
    /// TT2000 ns: the new level holds from here.
    pub t: i64,
    pub orbit_before: i64,
    pub orbit_after: i64,
    /// Level after − before, nT (O1, O2), from the segment-level fit.
    pub d: [f64; 2],
    /// 1σ of `d`, nT.
    pub sigma: [f64; 2],
    /// Where the jump may lie, [t_lo, t_hi): between the good intervals around it, or
    /// the span its placement to a spin leaves (σ of o(t) takes the jump there).
    #[serde(default)]
    pub t_lo: i64,
    #[serde(default)]
    pub t_hi: i64,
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
    /// Coefficients of the lagged drive terms per axis, nT (empty: no response).
    pub c: [Vec<f64>; 2],
    /// Direct step term per axis, nT (None: not kept).
    pub step: [Option<f64>; 2],
    /// Level per global segment (segments outside the window take the nearest one's).
    pub levels: Vec<[f64; 2]>,
    /// Drift per axis, nT/day, about `t_centre`.
    pub drift: [f64; 2],
    pub n_used: [usize; 2],
    pub n_clipped: [usize; 2],
    /// √(χ²/dof) per axis.
    pub chi_red: [f64; 2],
    /// The parameters' covariance per axis ([`sigma`]).
    #[serde(skip)]
    pub cov: [Option<sigma::WindowCov>; 2],
}

impl WindowFit {
    /// This window's own o_axis at t (no blending) for T_S `temp`, segment `seg`, the
    /// lagged drive terms `x` and the shadowed fraction `s` at t.
    #[inline]
    pub fn value(&self, axis: usize, t: i64, temp: f64, seg: usize, x: &[f64], s: f64) -> f64 {
        self.ambient(axis, t, temp, seg) + self.response(axis, x, s)
    }

    /// o^A(T) + level + drift: the window's value without the eclipse response.
    #[inline]
    pub fn ambient(&self, axis: usize, t: i64, temp: f64, seg: usize) -> f64 {
        self.a[axis].eval(temp) + self.level(axis, t, seg)
    }

    /// The level of segment `seg` (clamped to the window's) plus the drift at t.
    #[inline]
    pub fn level(&self, axis: usize, t: i64, seg: usize) -> f64 {
        let days = (t - self.t_centre) as f64 / DAY_NS;
        let seg = seg.min(self.levels.len().saturating_sub(1));
        self.levels.get(seg).map_or(0.0, |l| l[axis]) + self.drift[axis] * days
    }

    /// The eclipse response H for the drive terms `x` and the shadowed fraction `s`.
    #[inline]
    pub fn response(&self, axis: usize, x: &[f64], s: f64) -> f64 {
        let mut v: f64 = self.c[axis].iter().zip(x).map(|(c, x)| c * x).sum();
        if let Some(c) = self.step[axis] {
            v += c * s;
        }
        v
    }
}

/// An eclipse as the model uses it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelEclipse {
    /// The shadow passage (from the ephemeris, or a sharp one from a dT_S/dt stretch).
    pub shadow: Eclipse,
    /// The dT_S/dt stretch that overlaps it, if any.
    pub stretch: Option<(i64, i64)>,
    /// Whether it drives the response (a stretch overlaps it).
    pub thermal: bool,
    /// Whether its edges come from the ephemeris.
    pub from_ephemeris: bool,
}

/// What the fit takes besides the samples, the housekeeping and the orbits.
#[derive(Clone, Copy, Debug, Default)]
pub struct FitInputs<'a> {
    /// Candidate jump times inside orbits (spin-period steps), placed by the fit.
    pub candidates: &'a [i64],
    /// The eclipses from the ephemeris ([`crate::shadow::eclipses`]); None: sharp
    /// eclipses at the dT_S/dt stretch edges.
    pub eclipses: Option<&'a [Eclipse]>,
    /// Jump times already placed (e.g. to a spin from the spin tone): orbits are split
    /// exactly there and samples whose interval holds one are left out.
    pub placed_jumps: &'a [i64],
    /// The response time constants per axis, s, where a previous fit of the same data
    /// chose them (skips the search; NaN or None: search).
    pub tau_s: Option<[f64; 2]>,
    /// Where the T_S smoothings of earlier fits of the same housekeeping are kept
    /// (None: smooth every time).
    pub smooth_cache: Option<&'a thermal::SmoothCache>,
    /// The span each placed jump may lie in, aligned with `placed_jumps` (missing:
    /// between the good intervals around it).
    pub placed_spans: &'a [(i64, i64)],
}

/// The fitted model; evaluate it with [`TempModel::eval`].
#[derive(Clone, Debug)]
pub struct TempModel {
    pub config: TempModelConfig,
    pub smoothed: Smoothed,
    pub jumps: Vec<Jump>,
    pub boundary_tests: Vec<BoundaryTest>,
    pub windows: Vec<WindowFit>,
    /// Samples not used at all (bad, non-finite, σ ≤ 0, outside every orbit, holding
    /// a placed jump).
    pub n_unusable: usize,
    /// Windows that could not be fitted (too few points or singular), by centre orbit.
    pub skipped_windows: Vec<i64>,
    /// Every eclipse and whether it drives the response, sorted.
    pub eclipses: Vec<ModelEclipse>,
    /// dT_S/dt stretches that no geometric eclipse explains (not eclipse-branch data).
    pub unmatched_stretches: Vec<(i64, i64)>,
    /// The response time constant per axis, s (NaN: no response).
    pub tau_s: [f64; 2],
    /// The spin-axis coupling per axis, nT per nT of B_z (0: not fitted), and its 1σ.
    /// The dynamic offsets are O_i + κ_i·B_z; o(t) is O_i. The prior's dTheta_i is
    /// off by asin(κ_i/G_i) (see [`TempModel::dtheta_correction_deg`]).
    pub coupling: [f64; 2],
    pub coupling_sigma: [f64; 2],
    drive: Drive,
    lagged: [Option<Lagged>; 2],
    /// o(t) at its nodes: what [`TempModel::eval`] interpolates.
    pub grid: grid::NodeGrid,
    /// Per axis, the usable intervals' excess of squared residual over σ², by time
    /// ([`sigma`]).
    pub misfit: [Vec<sigma::MisfitPoint>; 2],
    /// Orbits whose level no jump test could check ([`sigma`]): σ is at least
    /// `sigma.unverified_nt` there.
    pub unverified: Vec<(i64, i64)>,
}

const DAY_NS: f64 = 86_400e9;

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
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn fit_window(
    prep: &Prepared,
    lo: usize,
    hi: usize,
    piece_of_cell: &dyn Fn(usize) -> usize,
    n_pieces: usize,
    drift: Option<i64>,
    terms: [Terms; 2],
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
        out.push(fit_axis(&obs, n_pieces, drift.is_some(), terms[axis], cfg)?);
    }
    let b = out.pop().unwrap();
    let a = out.pop().unwrap();
    Ok([a, b])
}

/// Fits the temperature model with jumps sought at orbit boundaries only, sharp
/// eclipses at the dT_S/dt stretches.
///
/// `hk_t`/`hk_temp`: the housekeeping T_S series (TT2000 ns, °C); `orbits`: (orbit
/// number, start, end) in time order, TT2000 ns, a sample at `start` belonging to the
/// orbit.
pub fn fit(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    fit_with(samples, hk_t, hk_temp, orbits, &FitInputs::default(), cfg)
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
    let inputs = FitInputs {
        candidates,
        ..Default::default()
    };
    fit_with(samples, hk_t, hk_temp, orbits, &inputs, cfg)
}

/// [`TempModel::dtheta_correction_deg`] for a coupling κ found elsewhere (a block of
/// the final table keeps κ, not its model).
pub fn dtheta_correction_deg(coupling: [f64; 2], g: [f64; 2]) -> [f64; 2] {
    let f = |k: f64, g: f64| {
        if k == 0.0 || g.is_nan() || g <= 0.0 {
            0.0
        } else {
            (k / g).clamp(-1.0, 1.0).asin().to_degrees()
        }
    };
    [f(coupling[0], g[0]), f(coupling[1], g[1])]
}

/// The chain's fit ([`fit_auto_once`]), falling back on the eclipse drive's constant
/// term alone where the full drive is not constrained: if the fit's own σ (the
/// covariance term) exceeds [`TempModelConfig::response_fallback_nt`] anywhere, the
/// higher powers of (T_S − T_ref) extrapolate an eclipse that the data do not cover
/// (the coldest of the window, say, under wave activity). The fit with one temperature
/// term, whose response all the window's eclipses share, is then taken if its own
/// largest σ is smaller (docs/temperature-model.md §12.4).
pub fn fit_auto(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    inputs: &FitInputs,
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    let m = fit_auto_once(samples, hk_t, hk_temp, orbits, inputs, cfg)?;
    if cfg.response_terms <= 1 || cfg.response_fallback_nt <= 0.0 {
        return Ok(m);
    }
    let worst = m.max_stat_sigma();
    if worst <= cfg.response_fallback_nt {
        return Ok(m);
    }
    let simple = TempModelConfig {
        response_terms: 1,
        ..cfg.clone()
    };
    match fit_auto_once(samples, hk_t, hk_temp, orbits, inputs, &simple) {
        Ok(s) if s.max_stat_sigma() < worst => {
            tracing::info!(
                full_nt = worst,
                simple_nt = s.max_stat_sigma(),
                "eclipse response not constrained: one temperature term"
            );
            Ok(s)
        }
        _ => Ok(m),
    }
}

/// One fit: [`fit_with`], then, with [`TempModelConfig::residual_steps`], once
/// more with the candidates that the residuals' steps add (those not already within
/// the placement window of a given candidate or a placed jump, nor within an hour of
/// a found jump or an orbit boundary).
pub fn fit_auto_once(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    inputs: &FitInputs,
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    let m = fit_with(samples, hk_t, hk_temp, orbits, inputs, cfg)?;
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
                !inputs
                    .candidates
                    .iter()
                    .any(|&x| c >= x - before && c <= x + after)
                    && !inputs.placed_jumps.iter().any(|&x| (x - c).abs() < HOUR)
                    && !m.jumps.iter().any(|j| (j.t - c).abs() < HOUR)
                    && !orbits.iter().any(|o| {
                        (o.start_tt2000_ns - c).abs() < HOUR || (o.end_tt2000_ns - c).abs() < HOUR
                    })
            })
            .collect();
    if new.is_empty() {
        return Ok(m);
    }
    let all: Vec<i64> = inputs.candidates.iter().copied().chain(new).collect();
    let again = FitInputs {
        candidates: &all,
        tau_s: inputs.tau_s.or(Some(m.tau_s)),
        ..*inputs
    };
    fit_with(samples, hk_t, hk_temp, orbits, &again, cfg)
}

/// The eclipses the model uses: the geometric ones, each marked thermal when a
/// dT_S/dt stretch overlaps it (widened by `match_s`), and the stretches no eclipse
/// explains; without an ephemeris, a sharp eclipse per stretch.
fn model_eclipses(
    geo: Option<&[Eclipse]>,
    stretches: &[(i64, i64)],
    match_s: f64,
) -> (Vec<ModelEclipse>, Vec<(i64, i64)>) {
    let Some(geo) = geo else {
        let e = stretches
            .iter()
            .map(|&(a, b)| ModelEclipse {
                shadow: Eclipse {
                    start: a,
                    end: b,
                    umbra: Some((a, b)),
                    min_illumination: 0.0,
                    profile: vec![(a, 1.0), (a, 0.0), (b, 0.0), (b, 1.0)],
                    truncated: false,
                },
                stretch: Some((a, b)),
                thermal: true,
                from_ephemeris: false,
            })
            .collect();
        return (e, Vec::new());
    };
    let m = (match_s * 1e9) as i64;
    let mut used = vec![false; stretches.len()];
    let mut out: Vec<ModelEclipse> = geo
        .iter()
        .map(|g| {
            let k = stretches
                .iter()
                .position(|s| s.0 < g.end + m && s.1 > g.start - m);
            if let Some(k) = k {
                used[k] = true;
            }
            ModelEclipse {
                shadow: g.clone(),
                stretch: k.map(|k| stretches[k]),
                thermal: k.is_some(),
                from_ephemeris: true,
            }
        })
        .collect();
    out.sort_by_key(|e| e.shadow.start);
    let unmatched = stretches
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(s, _)| *s)
        .collect();
    (out, unmatched)
}

/// Fills each observation's interval means of the lagged drive and the shadow.
fn fill_response(
    all: &mut [Vec<(i64, usize, Obs)>; 2],
    spans: &[Vec<(i64, i64)>; 2],
    drive: &Drive,
    lagged: [Option<&Lagged>; 2],
) {
    for (axis, list) in all.iter_mut().enumerate() {
        for (o, &(a, b)) in list.iter_mut().zip(&spans[axis]) {
            let (mut x, mut s) = ([0.0; MAX_TERMS], 0.0);
            if let Some(lg) = lagged[axis] {
                let n = o.2.nsub;
                for i in 0..n {
                    let t = sub_time(a, b, o.0, i, n);
                    let (xi, si) = drive.at(lg, t);
                    for p in 0..MAX_TERMS {
                        x[p] += xi[p] / n as f64;
                    }
                    s += si / n as f64;
                }
            }
            o.2.x = x;
            o.2.s = s;
        }
    }
}

/// Sub-point i of n of the interval [a, b) (its centre t where the span is unknown).
#[inline]
fn sub_time(a: i64, b: i64, t: i64, i: usize, n: usize) -> i64 {
    if b <= a || n <= 1 {
        return t;
    }
    a + ((b - a) as f64 * (i as f64 + 0.5) / n as f64) as i64
}

/// The full fit: eclipses, T_S, the response's τ per axis, jump candidates, jump tests,
/// segment levels and the final windows.
pub fn fit_with(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    inputs: &FitInputs,
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    cfg.validate()?;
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
    // The dT_S/dt stretches (the poster's criterion), then the eclipses they confirm;
    // T_S is smoothed again with its window cut at those eclipses' edges.
    let own_cache;
    let cache = match inputs.smooth_cache {
        Some(c) => c,
        None => {
            own_cache = thermal::SmoothCache::default();
            &own_cache
        }
    };
    let smooth = |edges: Option<&[i64]>| cache.smooth_zoned(hk_t, hk_temp, &cfg.thermal, edges);
    // Without an ephemeris the stretches are the eclipses and T_S is cut there; with
    // one, the stretches alone first (T_S is cut at the eclipses they confirm).
    let unzoned = match inputs.eclipses {
        None => Some(smooth(None)?),
        Some(_) => None,
    };
    let first_stretches = match &unzoned {
        Some(sm) => sm.stretches.clone(),
        None => cache.stretches(hk_t, hk_temp, &cfg.thermal)?,
    };
    let (eclipses, unmatched_stretches) =
        model_eclipses(inputs.eclipses, &first_stretches, cfg.eclipse_match_s);
    let thermal_ecl: Vec<Eclipse> = eclipses
        .iter()
        .filter(|e| e.thermal)
        .map(|e| e.shadow.clone())
        .collect();
    let mut zone_edges: Vec<i64> = thermal_ecl
        .iter()
        .flat_map(|e| [e.half_light_entry(), e.half_light_exit()])
        .collect();
    zone_edges.sort_unstable();
    let smoothed = match unzoned {
        Some(sm) => sm,
        None => smooth(Some(&zone_edges))?,
    };
    let finite: Vec<f64> = smoothed
        .t_s
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let t_ref = if finite.is_empty() {
        0.0
    } else {
        (finite.iter().sum::<f64>() / finite.len() as f64 * 10.0).round() / 10.0
    };
    let thermal_st: Vec<Option<(i64, i64)>> = eclipses
        .iter()
        .filter(|e| e.thermal)
        .map(|e| if e.from_ephemeris { e.stretch } else { None })
        .collect();
    let drive = Drive::with(
        &thermal_ecl,
        &thermal_st,
        &smoothed,
        &DriveSpec {
            eclipse_terms: cfg.response_terms,
            rate_terms: cfg.response_rate_terms,
            t_ref,
            hinges: cfg.cooling_hinges_degc_s.clone(),
            margin_s: cfg.cooling_margin_s,
        },
    );
    let with_response = drive.terms > 0 && !drive.is_empty();
    let n = orbits.len();
    let index: HashMap<i64, usize> = orbits
        .iter()
        .enumerate()
        .map(|(i, o)| (o.number, i))
        .collect();
    let starts: Vec<i64> = orbits.iter().map(|o| o.start_tt2000_ns).collect();

    // Usable observations per axis, with their orbit index and interval.
    let mut all: [Vec<(i64, usize, Obs)>; 2] = [Vec::new(), Vec::new()];
    let mut spans: [Vec<(i64, i64)>; 2] = [Vec::new(), Vec::new()];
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
        let (a, b) = if s.t_end > s.t_start {
            (s.t_start, s.t_end)
        } else {
            (s.t, s.t)
        };
        let holds_placed = inputs.placed_jumps.iter().any(|&j| j > a && j < b);
        let (Some(k), true, true, true, false) = (
            k,
            s.good,
            s.temp.is_finite(),
            dtdt.is_finite(),
            holds_placed,
        ) else {
            n_unusable += 1;
            continue;
        };
        // T_S at the interval's sub-points as the model maps it (the interval mean
        // where housekeeping is missing).
        let nsub = if b > a { NSUB } else { 1 };
        let mut temps = [s.temp; NSUB];
        for (i, tt) in temps.iter_mut().enumerate().take(nsub) {
            let v = smoothed.temp_at(Tt2000(sub_time(a, b, s.t, i, nsub)));
            if v.is_finite() {
                *tt = v;
            }
        }
        let mut any = false;
        for (axis, list) in all.iter_mut().enumerate() {
            let (y, sg) = (s.o[axis], s.sigma[axis]);
            if y.is_finite() && sg.is_finite() && sg > 0.0 {
                let o = Obs {
                    temps,
                    nsub,
                    y,
                    w: 1.0 / (sg * sg),
                    piece: 0,
                    days: 0.0,
                    x: [0.0; MAX_TERMS],
                    s: 0.0,
                    bz: if s.bz.is_finite() { s.bz } else { 0.0 },
                };
                list.push((s.t, k, o));
                spans[axis].push((a, b));
                any = true;
            }
        }
        if any {
            usable += 1;
        } else {
            n_unusable += 1;
        }
    }
    for axis in 0..2 {
        let mut idx: Vec<usize> = (0..all[axis].len()).collect();
        idx.sort_by_key(|&i| all[axis][i].0);
        all[axis] = idx.iter().map(|&i| all[axis][i]).collect();
        spans[axis] = idx.iter().map(|&i| spans[axis][i]).collect();
    }
    let block = cfg.block_orbits;
    let resp_terms = if with_response { drive.terms } else { 0 };
    let with_coupling = cfg.coupling && samples.iter().any(|s| s.good && s.bz.is_finite());
    let terms0 = [Terms {
        response: resp_terms,
        step: false,
        coupling: false,
        cov: false,
    }; 2];
    let terms_k = [Terms {
        coupling: with_coupling,
        ..terms0[0]
    }; 2];

    // The response's τ per axis: the least truncated loss of per-orbit-level window
    // fits over a log grid, refined by golden section between the best neighbours.
    let mut tau_s = [f64::NAN; 2];
    let mut lagged: [Option<Lagged>; 2] = [None, None];
    let given = inputs
        .tau_s
        .filter(|t| t.iter().all(|v| v.is_finite() && *v > 0.0));
    if let (true, Some(t)) = (with_response, given) {
        tau_s = t;
        lagged = [Some(drive.lag(t[0])), Some(drive.lag(t[1]))];
        let (l0, l1) = (lagged[0].as_ref(), lagged[1].as_ref());
        fill_response(&mut all, &spans, &drive, [l0, l1]);
    } else if with_response {
        let centres: Vec<usize> = (0..n).step_by(cfg.block_stride.max(1)).collect();
        let no_split: Vec<i64> = inputs.placed_jumps.to_vec();
        let loss_at =
            |tau: f64, all: &mut [Vec<(i64, usize, Obs)>; 2], axes: [bool; 2]| -> [f64; 2] {
                let lg = drive.lag(tau);
                fill_response(all, &spans, &drive, [Some(&lg), Some(&lg)]);
                let prep = Prepared::new(orbits, all, &no_split);
                let mut loss = [0.0; 2];
                for &c in &centres {
                    let (lo, hi) = window_range(n, c, block);
                    let c0 = prep.first_cell[lo];
                    let np = prep.first_cell[hi + 1] - c0;
                    for axis in (0..2).filter(|&a| axes[a]) {
                        let mut obs = Vec::new();
                        for cell in c0..prep.first_cell[hi + 1] {
                            obs.extend(prep.obs[axis][cell].iter().map(|(_, o)| Obs {
                                piece: cell - c0,
                                ..*o
                            }));
                        }
                        if let Ok(f) = fit_axis(&obs, np, false, terms_k[axis], cfg) {
                            loss[axis] += f.loss;
                        } else {
                            loss[axis] += 1e30;
                        }
                    }
                }
                loss
            };
        let (a, b) = (cfg.response_tau_min_s.ln(), cfg.response_tau_max_s.ln());
        let m = cfg.response_tau_steps.max(1);
        let grid: Vec<f64> = (0..m)
            .map(|k| {
                if m == 1 {
                    a
                } else {
                    a + (b - a) * k as f64 / (m - 1) as f64
                }
            })
            .collect();
        let losses: Vec<[f64; 2]> = grid
            .iter()
            .map(|&g| loss_at(g.exp(), &mut all, [true, true]))
            .collect();
        for axis in 0..2 {
            let k = (0..m)
                .min_by(|&i, &j| losses[i][axis].total_cmp(&losses[j][axis]))
                .unwrap_or(0);
            let (mut lo, mut hi) = (grid[k.saturating_sub(1)], grid[(k + 1).min(m - 1)]);
            let gr = 0.381_966_011_250_105;
            let mut x1 = lo + gr * (hi - lo);
            let mut x2 = hi - gr * (hi - lo);
            let mut ax = [false; 2];
            ax[axis] = true;
            let mut f1 = loss_at(x1.exp(), &mut all, ax)[axis];
            let mut f2 = loss_at(x2.exp(), &mut all, ax)[axis];
            for _ in 0..6 {
                if f1 <= f2 {
                    hi = x2;
                    x2 = x1;
                    f2 = f1;
                    x1 = lo + gr * (hi - lo);
                    f1 = loss_at(x1.exp(), &mut all, ax)[axis];
                } else {
                    lo = x1;
                    x1 = x2;
                    f1 = f2;
                    x2 = hi - gr * (hi - lo);
                    f2 = loss_at(x2.exp(), &mut all, ax)[axis];
                }
            }
            let best = if f1 <= f2 { x1 } else { x2 };
            let best = if losses[k][axis] < f1.min(f2) {
                grid[k]
            } else {
                best
            };
            tau_s[axis] = best.exp();
        }
        lagged = [Some(drive.lag(tau_s[0])), Some(drive.lag(tau_s[1]))];
        let (l0, l1) = (lagged[0].as_ref(), lagged[1].as_ref());
        fill_response(&mut all, &spans, &drive, [l0, l1]);
    }

    // The spin-axis coupling: κ per window (per-orbit levels, the chosen τ), their
    // weighted mean per axis (κ is a constant of the sensor), then taken out of every
    // observation: the model describes O, not O + κ·B_z.
    let mut coupling = [0.0; 2];
    let mut coupling_sigma = [0.0; 2];
    if with_coupling {
        let prep = Prepared::new(orbits, &all, inputs.placed_jumps);
        let mut acc = [(0.0, 0.0, 0usize); 2];
        for c in (0..n).step_by(cfg.block_stride.max(1)) {
            let (lo, hi) = window_range(n, c, block);
            let c0 = prep.first_cell[lo];
            let np = prep.first_cell[hi + 1] - c0;
            let Ok(f) = fit_window(&prep, lo, hi, &|q| q - c0, np, None, terms_k, cfg) else {
                continue;
            };
            for axis in 0..2 {
                if let Some((k, sg)) = f[axis].coupling {
                    if sg > 0.0 && sg.is_finite() {
                        let w = 1.0 / (sg * sg);
                        acc[axis].0 += w * k;
                        acc[axis].1 += w;
                        acc[axis].2 += 1;
                    }
                }
            }
        }
        for axis in 0..2 {
            let (sw, w, m) = acc[axis];
            if w > 0.0 {
                coupling[axis] = sw / w;
                // The windows overlap: about block_orbits/stride of them share data.
                let share = (block / cfg.block_stride.max(1)).max(1).min(m.max(1)) as f64;
                coupling_sigma[axis] = (share / w).sqrt();
            }
            for o in all[axis].iter_mut() {
                o.2.y -= coupling[axis] * o.2.bz;
            }
        }
    }

    // Candidate jump times inside orbits, each moved to its best-fitting boundary;
    // placed jumps split their orbits exactly.
    let mut splits: Vec<i64> = inputs.placed_jumps.to_vec();
    splits.sort_unstable();
    splits.dedup();
    // Trial fits without clipping, so that their χ² are comparable (a misplaced step
    // would otherwise be clipped away).
    let trial_cfg = TempModelConfig {
        clip_iterations: 0,
        ..cfg.clone()
    };
    let mut cands: Vec<i64> = inputs.candidates.to_vec();
    cands.sort_unstable();
    let (before_ns, after_ns) = (
        (cfg.candidate_before_s * 1e9) as i64,
        (cfg.candidate_after_s * 1e9) as i64,
    );
    cands.retain(|&c| {
        !inputs
            .placed_jumps
            .iter()
            .any(|&p| p >= c - before_ns && p <= c + after_ns)
    });
    for &c in &cands {
        let Some(k) = starts.partition_point(|&x| x <= c).checked_sub(1) else {
            continue;
        };
        if c >= orbits[k].end_tt2000_ns {
            continue;
        }
        let (a, b) = (c - before_ns, c + after_ns);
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
            let Ok(f) = fit_window(&prep, lo, hi, &|q| q - c0, np, None, terms0, &trial_cfg) else {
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
        let Ok(f) = fit_window(&prep, lo, hi, &|k| k - c0, np, None, terms0, cfg) else {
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
        let Ok(f) = fit_window(
            &prep,
            lo,
            hi,
            &|k| seg_of_cell[k] - s0,
            np,
            drift,
            terms0,
            cfg,
        ) else {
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
        let tb = cells[p].t1;
        let (t_lo, t_hi) = inputs
            .placed_jumps
            .iter()
            .position(|&x| x == tb)
            .and_then(|k| inputs.placed_spans.get(k).copied())
            .unwrap_or_else(|| {
                let (lo, hi) = data_bracket(&all, &spans, tb);
                // A jump at an orbit boundary is a perigee's (the plan's orbits run
                // from perigee to perigee): within the window around it.
                if tb == orbits[cells[p].orbit].end_tt2000_ns {
                    let w = (cfg.sigma.perigee_jump_s * 1e9) as i64;
                    (lo.max(tb - w), hi.min(tb + w))
                } else {
                    (lo, hi)
                }
            });
        jumps.push(Jump {
            t: tb,
            orbit_before: orbits[cells[p].orbit].number,
            orbit_after: orbits[cells[q].orbit].number,
            d,
            sigma,
            t_lo: t_lo.min(tb),
            t_hi: t_hi.max(tb),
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
        let piece = |k: usize| seg_of_cell[k] - s0;
        let with_step = [Terms {
            response: resp_terms,
            step: cfg.edge_step && with_response,
            coupling: false,
            cov: true,
        }; 2];
        let f = match fit_window(&prep, lo, hi, &piece, np, drift, with_step, cfg) {
            Ok(f) => f,
            Err(_) => {
                skipped_windows.push(orbits[c].number);
                continue;
            }
        };
        // Keep the step term on an axis only where the data ask for it.
        let keep = |a: &AxisFit| {
            a.step.is_some_and(|(v, sg)| {
                v.abs() >= cfg.edge_step_min_nt && v.abs() > cfg.edge_step_nsigma * sg
            })
        };
        let ask = [keep(&f[0]), keep(&f[1])];
        let f = if ask == [true, true] || f.iter().all(|a| a.step.is_none()) {
            f
        } else {
            let t2 = [
                Terms {
                    step: ask[0],
                    ..with_step[0]
                },
                Terms {
                    step: ask[1],
                    ..with_step[1]
                },
            ];
            match fit_window(&prep, lo, hi, &piece, np, drift, t2, cfg) {
                Ok(f) => f,
                Err(_) => {
                    skipped_windows.push(orbits[c].number);
                    continue;
                }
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
        let cov = [0, 1].map(|a| {
            f[a].cov.clone().map(|p| {
                let seg_col = (0..n_seg)
                    .map(|sg| {
                        let local = sg.saturating_sub(s0).min(np - 1);
                        (0..np)
                            .filter(|&q| f[a].levels[q].is_some())
                            .min_by_key(|&q| q.abs_diff(local))
                            .and_then(|q| p.level[q])
                    })
                    .collect();
                sigma::WindowCov { p, seg_col }
            })
        });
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
            c: [f0.c, f1.c],
            step: [f0.step.map(|x| x.0), f1.step.map(|x| x.0)],
            levels,
            cov,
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
        eclipses,
        unmatched_stretches,
        tau_s,
        coupling,
        coupling_sigma,
        drive,
        lagged,
        grid: grid::NodeGrid::default(),
        misfit: [Vec::new(), Vec::new()],
        unverified: {
            let ot: Vec<(i64, i64)> = orbits
                .iter()
                .map(|o| (o.start_tt2000_ns, o.end_tt2000_ns))
                .collect();
            let times = [0, 1].map(|a| all[a].iter().map(|o| o.0).collect::<Vec<i64>>());
            sigma::unverified_orbits(
                &ot,
                [&times[0], &times[1]],
                cfg.sigma.unverified_min_intervals,
            )
        },
    };
    model.grid = model.build_grid();
    let obs: [Vec<sigma::ObsPoint>; 2] = [0, 1].map(|a| {
        all[a]
            .iter()
            .zip(&spans[a])
            .map(|(o, &(ta, tb))| sigma::ObsPoint {
                t: o.0,
                a: ta,
                b: tb,
                y: o.2.y,
                sigma: o.2.w.sqrt().recip(),
                bz: o.2.bz,
            })
            .collect()
    });
    model.misfit = sigma::misfit_points(&model, &obs);
    model.grid.s = model.node_sigma();
    Ok(model)
}

/// The end of the last usable interval before `t` and the start of the first after
/// it (on either axis): where the data cannot tell when a jump at `t` happened.
fn data_bracket(
    all: &[Vec<(i64, usize, Obs)>; 2],
    spans: &[Vec<(i64, i64)>; 2],
    t: i64,
) -> (i64, i64) {
    let (mut lo, mut hi) = (i64::MIN, i64::MAX);
    for a in 0..2 {
        let k = all[a].partition_point(|o| o.0 < t);
        if k > 0 {
            lo = lo.max(spans[a][k - 1].1);
        }
        if k < spans[a].len() {
            hi = hi.min(spans[a][k].0);
        }
    }
    (lo.min(t), hi.max(t))
}

/// Evaluation state for increasing times (any order is still correct, just slower).
struct EvalCursor {
    temp: thermal::Cursor,
    seg: usize,
    win: usize,
}

impl TempModel {
    /// The segment (number of jumps at or before t) of time t.
    pub fn segment_at(&self, t: Tt2000) -> usize {
        self.jumps.iter().filter(|j| j.t <= t.0).count()
    }

    fn jump_times(&self) -> impl Iterator<Item = i64> + '_ {
        self.jumps.iter().map(|j| j.t)
    }

    /// The lagged drive terms and the shadowed fraction at t for one axis (zeros
    /// without a response).
    pub fn drive_at(&self, axis: usize, t: Tt2000) -> ([f64; MAX_TERMS], f64) {
        match &self.lagged[axis] {
            Some(lg) => self.drive.at(lg, t.0),
            None => ([0.0; MAX_TERMS], 0.0),
        }
    }

    /// o1(t), o2(t) at the given times, nT (NaN where T_S is not covered): the
    /// model at its nodes, linear in between ([`grid`]). O(len) for sorted times.
    pub fn eval(&self, t: &[i64]) -> [Vec<f64>; 2] {
        self.grid.eval(t)
    }

    /// The model itself at the given times (the branch of T_S(t), the lagged eclipse
    /// response, the time terms, the blend of the windows), not through its nodes;
    /// [`TempModel::eval`] differs from it by the curvature between nodes only.
    /// O(len) for sorted times.
    pub fn eval_exact(&self, t: &[i64]) -> [Vec<f64>; 2] {
        let jt: Vec<i64> = self.jump_times().collect();
        let centres: Vec<i64> = self.windows.iter().map(|w| w.t_centre).collect();
        let mut c = EvalCursor {
            temp: thermal::Cursor::default(),
            seg: 0,
            win: 0,
        };
        let mut o1 = Vec::with_capacity(t.len());
        let mut o2 = Vec::with_capacity(t.len());
        for &x in t {
            let v = self.eval_one(&mut c, &jt, &centres, x);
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

    /// The eclipse response H(t) per axis (blended like o(t)), nT.
    pub fn response_at(&self, t: i64) -> [f64; 2] {
        let mut out = [0.0; 2];
        if self.windows.is_empty() {
            return out;
        }
        let nc = self.windows.partition_point(|w| w.t_centre <= t);
        for (axis, o) in out.iter_mut().enumerate() {
            let (x, s) = self.drive_at(axis, Tt2000(t));
            *o = self.blend(nc, t, |w| w.response(axis, &x, s));
        }
        out
    }

    /// Whether t lies in a thermal eclipse between its half-light entry and exit (the
    /// eclipse branch o^E = o^A + H; the response itself acts from the first loss of
    /// light on and decays after the eclipse).
    pub fn is_eclipse(&self, t: Tt2000) -> bool {
        let t = t.0;
        self.eclipses.iter().any(|e| {
            e.thermal && t >= e.shadow.half_light_entry() && t < e.shadow.half_light_exit()
        })
    }

    #[inline]
    fn blend(&self, nc: usize, t: i64, f: impl Fn(&WindowFit) -> f64) -> f64 {
        let m = self.windows.len();
        if nc == 0 || nc == m {
            f(&self.windows[nc.min(m - 1)])
        } else {
            let (w0, w1) = (&self.windows[nc - 1], &self.windows[nc]);
            let w = (t - w0.t_centre) as f64 / (w1.t_centre - w0.t_centre) as f64;
            (1.0 - w) * f(w0) + w * f(w1)
        }
    }

    #[inline]
    fn eval_one(&self, c: &mut EvalCursor, jt: &[i64], centres: &[i64], t: i64) -> [f64; 2] {
        let temp = self.smoothed.eval_with(&mut c.temp, t);
        if temp.is_nan() {
            return [f64::NAN; 2];
        }
        let seg = count_le(jt, t, &mut c.seg);
        let nc = count_le(centres, t, &mut c.win);
        let mut out = [0.0; 2];
        for (axis, o) in out.iter_mut().enumerate() {
            let (x, s) = self.drive_at(axis, Tt2000(t));
            *o = self.blend(nc, t, |w| w.value(axis, t, temp, seg, &x, s));
        }
        out
    }

    /// Times of the forced discontinuities of o(t), sorted: the jumps, and the edges
    /// of a sharp thermal eclipse (no penumbra) where a window keeps a step term. At
    /// such a time tb the model changes between t < tb and t ≥ tb; everywhere else
    /// o(t) is continuous.
    pub fn breaks(&self) -> Vec<i64> {
        let mut b: Vec<i64> = self.jump_times().collect();
        let stepped = self
            .windows
            .iter()
            .any(|w| w.step.iter().any(|s| s.is_some()));
        if stepped {
            for e in self.eclipses.iter().filter(|e| e.thermal) {
                let sh = &e.shadow;
                if let Some((u0, u1)) = sh.umbra {
                    if u0 == sh.start {
                        b.push(sh.start);
                    }
                    if u1 == sh.end {
                        b.push(sh.end);
                    }
                }
            }
        }
        b.sort_unstable();
        b.dedup();
        b
    }

    /// What to add to the prior's dTheta_1, dTheta_2 (degrees) so that the spin-axis
    /// field no longer leaks into the spin-plane sensors, for their gains `g`.
    pub fn dtheta_correction_deg(&self, g: [f64; 2]) -> [f64; 2] {
        dtheta_correction_deg(self.coupling, g)
    }

    /// Times where o(t) may kink besides T_S's housekeeping samples: the edges of the
    /// thermal eclipses (first loss of light, umbra entry and exit, full light), sorted.
    pub fn kinks(&self) -> Vec<i64> {
        let mut k: Vec<i64> = self
            .eclipses
            .iter()
            .filter(|e| e.thermal)
            .flat_map(|e| {
                let s = &e.shadow;
                let u = s.umbra.unwrap_or((s.start, s.end));
                [s.start, u.0, u.1, s.end]
            })
            .collect();
        k.sort_unstable();
        k.dedup();
        k
    }
}
