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

mod cells;
mod coupling;
mod eval;
mod jumps;
mod observe;
mod state;
mod tau;
mod windows;
mod zoning;

use crate::shadow::{Eclipse, ShadowConfig};
use crate::types::Orbit;
use jumps::Segments;
pub use pwlin::PwLinear;
use response::{Drive, Lagged, MAX_TERMS};
use serde::{Deserialize, Serialize};
pub use sigma::SigmaConfig;
use state::FitState;
pub use thermal::{Smoothed, ThermalConfig, ThermalError};
use zoning::Zoning;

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
    /// Each thermal eclipse has its own amplitude of the constant drive term, shrunk
    /// toward the window's shared one with this prior σ, nT at full drive (default
    /// 0.02; 0: one shared amplitude). An eclipse with data follows them as far as
    /// they are precise; one without keeps the shared response, and σ there the
    /// spread. (The data cannot estimate the spread itself: an eclipse's amplitude
    /// and o^A at its coldest T_S are nearly one parameter; §12.6.)
    pub eclipse_spread_nt: f64,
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
            eclipse_spread_nt: 0.02,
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
            self.eclipse_spread_nt,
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
    /// Per axis, each thermal eclipse's own amplitude of the constant drive term
    /// where the window fitted one: (from, to, u), the eclipse's start to the next
    /// thermal eclipse's, nT.
    #[serde(default)]
    pub eclipse_u: [Vec<EclipseEffect>; 2],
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
        self.ambient(axis, t, temp, seg) + self.response(axis, t, x, s)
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

    /// The eclipse response H at t for the drive terms `x` and the shadowed
    /// fraction `s`.
    #[inline]
    pub fn response(&self, axis: usize, t: i64, x: &[f64], s: f64) -> f64 {
        let mut v: f64 = self.c[axis].iter().zip(x).map(|(c, x)| c * x).sum();
        if let (Some(e), Some(&x0)) = (EclipseEffect::at(&self.eclipse_u[axis], t), x.first()) {
            v += e.u * x0;
        }
        if let Some(c) = self.step[axis] {
            v += c * s;
        }
        v
    }
}

/// One thermal eclipse's own amplitude of the constant drive term in a window
/// ([`TempModelConfig::eclipse_spread_nt`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EclipseEffect {
    /// The eclipse's start and the next thermal eclipse's, TT2000 ns.
    pub from: i64,
    pub to: i64,
    /// The amplitude beside the shared one, nT at full drive.
    pub u: f64,
    /// Its column in the window's covariance (None: prior only).
    #[serde(skip)]
    pub col: Option<usize>,
}

impl EclipseEffect {
    /// The effect in force at t, of sorted, disjoint effects.
    #[inline]
    pub fn at(v: &[EclipseEffect], t: i64) -> Option<&EclipseEffect> {
        let k = v.partition_point(|e| e.from <= t).checked_sub(1)?;
        v.get(k).filter(|e| t < e.to)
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
    /// One pass of the phases alone ([`fit`]): no residual-step candidates whatever
    /// [`TempModelConfig::residual_steps`], no fallback to one response term.
    pub single_pass: bool,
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

/// Sub-point i of n of the interval [a, b) (its centre t where the span is unknown).
#[inline]
fn sub_time(a: i64, b: i64, t: i64, i: usize, n: usize) -> i64 {
    if b <= a || n <= 1 {
        return t;
    }
    a + ((b - a) as f64 * (i as f64 + 0.5) / n as f64) as i64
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

/// Fits the temperature model: the one entry point. A pass of the phases
/// ([`fit_pass`]); then, unless [`FitInputs::single_pass`], another with the
/// candidates the residuals' steps add ([`TempModelConfig::residual_steps`]), and the
/// fallback on the eclipse drive's constant term alone where the full drive is not
/// constrained: if the fit's own σ (the covariance term) exceeds
/// [`TempModelConfig::response_fallback_nt`] anywhere, the higher powers of
/// (T_S − T_ref) extrapolate an eclipse that the data do not cover (the coldest of
/// the window, say, under wave activity). The fit with one temperature term, whose
/// response all the window's eclipses share, is then taken if its own largest σ is
/// smaller (docs/temperature-model.md §12.4).
///
/// `hk_t`/`hk_temp`: the housekeeping T_S series (TT2000 ns, °C); `orbits`: (orbit
/// number, start, end) in time order, TT2000 ns, a sample at `start` belonging to the
/// orbit.
pub fn fit_auto(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    inputs: &FitInputs,
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    if inputs.single_pass {
        return fit_pass(samples, hk_t, hk_temp, orbits, inputs, cfg);
    }
    let m = with_residual_steps(samples, hk_t, hk_temp, orbits, inputs, cfg)?;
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
    match with_residual_steps(samples, hk_t, hk_temp, orbits, inputs, &simple) {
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

/// One pass alone, no other inputs: [`fit_auto`] with [`FitInputs::single_pass`]
/// (the checks of the inputs and the synthetic histories use it).
pub fn fit(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    let one = FitInputs {
        single_pass: true,
        ..Default::default()
    };
    fit_auto(samples, hk_t, hk_temp, orbits, &one, cfg)
}

/// A pass ([`fit_pass`]), then, with [`TempModelConfig::residual_steps`], once more
/// with the candidates that the residuals' steps add (those not already within the
/// placement window of a given candidate or a placed jump, nor within an hour of a
/// found jump or an orbit boundary).
fn with_residual_steps(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    inputs: &FitInputs,
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    let m = fit_pass(samples, hk_t, hk_temp, orbits, inputs, cfg)?;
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
    fit_pass(samples, hk_t, hk_temp, orbits, &again, cfg)
}

/// One pass of the fit, phase by phase over one [`FitState`]: T_S zoned at the
/// eclipses, the usable observations, the response's τ per axis, the spin-axis
/// coupling, the jump candidates placed, the boundary tests, the jump sizes, the
/// final windows, and the model with its nodes and σ.
fn fit_pass(
    samples: &[OffsetSample],
    hk_t: &[i64],
    hk_temp: &[f32],
    orbits: &[Orbit],
    inputs: &FitInputs,
    cfg: &TempModelConfig,
) -> Result<TempModel, TempModelError> {
    cfg.validate()?;
    check_orbits(orbits)?;
    let zoning = Zoning::of(hk_t, hk_temp, inputs, cfg)?;
    let mut st = FitState::new(samples, orbits, inputs, cfg, zoning);
    st.search_tau();
    st.take_out_coupling();
    let splits = st.place_candidates();
    let prep = cells::Prepared::new(orbits, &st.obs.all, &splits);
    let (boundary_tests, jump_after) = st.test_boundaries(&prep);
    let segments = Segments::new(prep, jump_after);
    let jumps = st.jump_sizes(&segments);
    let (windows, skipped_windows) = st.final_windows(&segments);
    drop(segments);
    st.into_model(boundary_tests, jumps, windows, skipped_windows)
}

/// Orbits there, each non-empty, in time order and not overlapping.
fn check_orbits(orbits: &[Orbit]) -> Result<(), TempModelError> {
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
    Ok(())
}
