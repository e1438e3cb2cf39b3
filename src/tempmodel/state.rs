//! The state one pass of the fit builds phase by phase ([`super::fit_pass`]): the
//! zoning and the drive, the observations, then τ, the coupling, the jumps and the
//! windows in turn; and the model it ends in.

use super::fit::Terms;
use super::observe::Observations;
use super::response::{Drive, Lagged};
use super::zoning::Zoning;
use super::{
    grid, sigma, BoundaryTest, FitInputs, Jump, OffsetSample, TempModel, TempModelConfig,
    TempModelError, WindowFit,
};
use crate::types::Orbit;

/// One pass of the fit: its inputs, and what the phases so far have found.
pub(super) struct FitState<'a> {
    pub(super) orbits: &'a [Orbit],
    pub(super) inputs: &'a FitInputs<'a>,
    pub(super) cfg: &'a TempModelConfig,
    /// The number of orbits and the orbits per window.
    pub(super) n: usize,
    pub(super) block: usize,
    /// The orbits' starts, TT2000 ns.
    pub(super) starts: Vec<i64>,
    /// The thermal eclipses' starts (first loss of light), sorted: [`super::fit::Obs::ecl`]
    /// indexes them.
    pub(super) eclipse_starts: Vec<i64>,
    pub(super) zoning: Zoning,
    pub(super) drive: Drive,
    /// Whether the model has an eclipse response (drive terms and an eclipse).
    pub(super) with_response: bool,
    /// Whether the spin-axis coupling is fitted (asked, and some good sample has B_z).
    pub(super) with_coupling: bool,
    /// The windows' terms: the response's alone; with the coupling.
    pub(super) terms0: [Terms; 2],
    pub(super) terms_k: [Terms; 2],
    pub(super) obs: Observations,
    /// The response time constant per axis, s (NaN: no response), and its lag.
    pub(super) tau_s: [f64; 2],
    pub(super) lagged: [Option<Lagged>; 2],
    /// The spin-axis coupling per axis and its 1σ (0: not fitted).
    pub(super) coupling: [f64; 2],
    pub(super) coupling_sigma: [f64; 2],
}

impl<'a> FitState<'a> {
    /// The drive of `zoning`'s eclipses and the usable observations of `samples`.
    pub(super) fn new(
        samples: &[OffsetSample],
        orbits: &'a [Orbit],
        inputs: &'a FitInputs<'a>,
        cfg: &'a TempModelConfig,
        zoning: Zoning,
    ) -> FitState<'a> {
        let drive = zoning.drive(cfg);
        let with_response = drive.terms > 0 && !drive.is_empty();
        let starts: Vec<i64> = orbits.iter().map(|o| o.start_tt2000_ns).collect();
        let mut obs = Observations::of(
            samples,
            orbits,
            &starts,
            &zoning.smoothed,
            inputs.placed_jumps,
        );
        let mut eclipse_starts: Vec<i64> = zoning
            .eclipses
            .iter()
            .filter(|e| e.thermal)
            .map(|e| e.shadow.start)
            .collect();
        eclipse_starts.sort_unstable();
        obs.mark_eclipses(&eclipse_starts);
        let resp_terms = if with_response { drive.terms } else { 0 };
        let with_coupling = cfg.coupling && samples.iter().any(|s| s.good && s.bz.is_finite());
        let terms0 = [Terms {
            response: resp_terms,
            step: false,
            coupling: false,
            cov: false,
            eclipse_prior_nt: 0.0,
        }; 2];
        let terms_k = [Terms {
            coupling: with_coupling,
            ..terms0[0]
        }; 2];
        FitState {
            orbits,
            inputs,
            cfg,
            n: orbits.len(),
            block: cfg.block_orbits,
            starts,
            eclipse_starts,
            zoning,
            drive,
            with_response,
            with_coupling,
            terms0,
            terms_k,
            obs,
            tau_s: [f64::NAN; 2],
            lagged: [None, None],
            coupling: [0.0; 2],
            coupling_sigma: [0.0; 2],
        }
    }

    /// The model of the phases' results: its nodes, the misfit of its observations
    /// and its σ at the nodes ([`sigma`]).
    pub(super) fn into_model(
        self,
        boundary_tests: Vec<BoundaryTest>,
        jumps: Vec<Jump>,
        windows: Vec<WindowFit>,
        skipped_windows: Vec<i64>,
    ) -> Result<TempModel, TempModelError> {
        let (cfg, orbits, all, spans) = (self.cfg, self.orbits, &self.obs.all, &self.obs.spans);
        if windows.is_empty() {
            return Err(TempModelError::NoData {
                usable: self.obs.usable,
                need: cfg.min_window_points,
                block: self.block,
            });
        }
        let mut model = TempModel {
            config: cfg.clone(),
            smoothed: self.zoning.smoothed,
            jumps,
            boundary_tests,
            windows,
            n_unusable: self.obs.n_unusable,
            skipped_windows,
            eclipses: self.zoning.eclipses,
            unmatched_stretches: self.zoning.unmatched_stretches,
            tau_s: self.tau_s,
            coupling: self.coupling,
            coupling_sigma: self.coupling_sigma,
            drive: self.drive,
            lagged: self.lagged,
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
}
