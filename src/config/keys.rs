//! The one description of every `pipeline::Config` key: its unit and meaning.
//! `fgmcal config --print-defaults` prints it beside the defaults; a test checks
//! that it names every field of `Config` and nothing else.

/// One documented key: dotted path, unit (`-` for none), what it is.
pub struct KeyDoc {
    pub key: &'static str,
    pub unit: &'static str,
    pub doc: &'static str,
}

const fn k(key: &'static str, unit: &'static str, doc: &'static str) -> KeyDoc {
    KeyDoc { key, unit, doc }
}

/// In the order printed; a table's plain keys come before its sub-tables.
pub const KEYS: &[KeyDoc] = &[
    // Orbits (src/orbit.rs).
    k("orbit.candidate_half_window_s", "s", "a perigee candidate is a state sample whose r is the minimum within +- this (a quarter of the ~24 h orbit)"),
    k("orbit.refine_half_width_s", "s", "half width of the parabola fit around the minimum of r"),
    k("orbit.min_fit_samples", "count", "fewest state samples inside the perigee fit window"),
    k("orbit.roi_min_re", "Earth radii", "region of interest: r >= this"),
    k("orbit.max_interp_gap_s", "s", "r is not interpolated across state gaps longer than this"),
    k("anchor.tt2000_ns", "TT2000 ns", "orbit numbering anchor: approximate time of a perigee"),
    k("anchor.number", "orbit number", "number of the orbit starting at the anchor perigee"),
    // Intervals of the dynamic offsets (src/offsets/intervals.rs).
    k("intervals.target_duration_s", "s", "target interval duration; intervals are whole spins ending within half a spin of this"),
    k("intervals.min_duration_fraction", "fraction", "intervals shorter than this fraction of the target are rejected (too short)"),
    k("intervals.min_spins", "spins", "fewest whole spins per interval"),
    k("intervals.gap_tolerance", "x cadence", "a sample spacing above this multiple of the cadence is a gap"),
    k("intervals.cadence_s", "s", "sample cadence; unset: each interval's own (90th percentile of its spacings, so a mix of 8 and 16 S/s is no gap)"),
    k("intervals.max_invalid_fraction", "fraction", "most invalid samples (fill or non-finite) an interval may hold"),
    k("intervals.required_range", "0 low / 1 high", "only intervals wholly in this field range; unset: any single range"),
    k("intervals.spin_period_min_s", "s", "spins shorter than this are off nominal"),
    k("intervals.spin_period_max_s", "s", "spins longer than this are off nominal"),
    k("intervals.spin_period_tolerance_s", "s", "spins differing from the interval median by more than this are off nominal"),
    // Spin-tone estimator (src/offsets/estimator.rs).
    k("estimator.nuisance", "-", "slow-field model fitted with the spin tone: \"CubicSpline\" or { PerSpinPolynomial = { degree = N } } (N <= 5)"),
    k("estimator.initial_guess", "-", "Gauss-Newton start: \"Algebraic\" (circle-centre fit) or \"Zero\" (the prior)"),
    k("estimator.tolerance_nt", "nT", "stop when the Gauss-Newton update is below this"),
    k("estimator.max_iterations", "count", "most Gauss-Newton steps"),
    k("estimator.min_spins", "spins", "fewest whole spins for an estimate"),
    k("estimator.min_bperp_nt", "nT", "reject if the median corrected spin-plane field is below this"),
    k("estimator.max_invalid_fraction", "fraction", "reject if more than this fraction of samples is non-finite"),
    k("estimator.max_gap_factor", "x cadence", "reject if a gap exceeds this multiple of the median cadence"),
    k("estimator.sigma_threshold_nt", "nT", "reject if the larger per-component sigma exceeds this"),
    k("estimator.psd_band_inner", "x spin frequency", "inner edge of the background bands of the error estimate"),
    k("estimator.psd_band_outer", "x spin frequency", "outer edge of the background bands of the error estimate"),
    k("estimator.min_psd_bins", "bins", "fewest independent frequency bins per background band"),
    k("estimator.line_nsigma", "sigma", "reject if the counter-rotating component at f_s (a wave line, which an offset has not) exceeds this many sigma (0: no check) ..."),
    k("estimator.line_min_nt", "nT", "... and this amplitude"),
    // Temperature model (src/tempmodel/).
    k("tempmodel.block_orbits", "orbits", "orbits per fit window"),
    k("tempmodel.block_stride", "orbits", "orbits between window centres (<= block_orbits / 2)"),
    k("tempmodel.a_bin_width", "degC", "knot spacing of the adiabatic branch o^A(T)"),
    k("tempmodel.a_penalty", "x mean weight", "second-difference penalty of o^A"),
    k("tempmodel.response_terms", "terms", "terms of the eclipse drive s_eff*((T_S - T_ref)/10 degC)^p, p < this (0: no eclipse response; at most 4)"),
    k("tempmodel.response_rate_terms", "terms", "eclipse drive terms in the cooling rate s_eff*(-dT_S/dt / 1e-3 degC/s)*((T_S - T_ref)/10 degC)^q, q < this (at most 2)"),
    k("tempmodel.response_tau_min_s", "s", "shortest time constant tau of the lagged eclipse response (chosen per axis by chi2)"),
    k("tempmodel.response_tau_max_s", "s", "longest tau tried"),
    k("tempmodel.response_tau_steps", "count", "log-spaced tau values tried, then refined between the best neighbours"),
    k("tempmodel.response_ridge", "x mean weight", "ridge on the response coefficients"),
    k("tempmodel.cooling_hinges_degc_s", "degC/s", "sunlit cooling faster than each of these drives the response too (hinge inputs); empty: none"),
    k("tempmodel.cooling_margin_s", "s", "... except within this of an eclipse"),
    k("tempmodel.edge_step", "bool", "offer a direct step term c_s*s(t) at the eclipse edges"),
    k("tempmodel.edge_step_min_nt", "nT", "a window keeps the step only where |c_s| >= this ..."),
    k("tempmodel.edge_step_nsigma", "sigma", "... and |c_s| > this many sigma"),
    k("tempmodel.eclipse_match_s", "s", "a geometric eclipse drives the model where a dT_S/dt stretch overlaps it, widened by this on each side"),
    k("tempmodel.coupling", "bool", "fit the spin-axis coupling kappa*B_z per axis over the history and return it to the final table as a dTheta correction"),
    k("tempmodel.clip_nsigma", "sigma", "points with |r|/sigma > this x max(1, robust scale) are dropped"),
    k("tempmodel.clip_iterations", "count", "refits after clipping"),
    k("tempmodel.min_window_points", "points", "fewest usable points for a window fit"),
    k("tempmodel.jump_min_nt", "nT", "smallest offset jump reported, on either axis"),
    k("tempmodel.jump_nsigma", "sigma", "significance a jump needs on that axis"),
    k("tempmodel.fit_drift", "bool", "fit a linear drift in time per window in the segment-level fits"),
    k("tempmodel.candidate_before_s", "s", "a jump candidate inside an orbit is placed at the best sample boundary from this long before it"),
    k("tempmodel.candidate_after_s", "s", "... to this long after it"),
    k("tempmodel.spin_step_half", "spins", "spin-period steps (jump candidates) compare this many spins on each side of a sun pulse"),
    k("tempmodel.spin_step_min_rel", "relative", "smallest relative spin-period step that is a candidate"),
    k("tempmodel.residual_steps", "-", "refit once with candidate jump times from steps in the residuals inside orbits"),
    k("tempmodel.shadow.earth_radius_km", "km", "equatorial radius of the Earth for the shadow cone"),
    k("tempmodel.shadow.atmosphere_km", "km", "height added to the Earth for the refracting and absorbing atmosphere"),
    k("tempmodel.shadow.sun_radius_km", "km", "radius of the solar photosphere"),
    k("tempmodel.shadow.max_gap_s", "s", "state vectors further apart than this are not interpolated (no eclipse edge found across)"),
    k("tempmodel.shadow.profile_step_s", "s", "spacing of the illuminated-fraction profile inside the penumbra"),
    k("tempmodel.thermal.dtdt_window_s", "s", "full width of the local-linear window for dT_S/dt"),
    k("tempmodel.thermal.temp_window_s", "s", "full width of the local-quadratic window for T_S (never crosses an eclipse-branch edge)"),
    k("tempmodel.thermal.dtdt_threshold", "degC/s", "dT_S/dt below this is the eclipse branch"),
    k("tempmodel.thermal.min_stretch_s", "s", "shortest eclipse-branch stretch, and shortest gap kept inside one"),
    k("tempmodel.thermal.min_points", "points", "fewest finite samples in a smoothing window (else NaN)"),
    k("tempmodel.thermal.max_gap_s", "s", "longest housekeeping gap bridged by interpolation"),
    // Final table compression (src/table/compress.rs).
    k("compress.tolerance_nt", "nT", "largest deviation of the final table from the model o(t) at any sample"),
    k("compress.margin", "fraction", "relative margin kept against rounding"),
    // Blocks of the final table (src/pipeline/tables_instrument.rs).
    k("tables.block_days", "days", "UTC days per block of the final table, counted from 2015-01-01; each block is fitted on its orbits and half a fit window more on each side, compressed alone and pinned to its neighbours at the shared edges"),
    // Preliminary table (src/prelim.rs).
    k("prelim.min_intervals", "intervals", "fewest good ROI intervals for an orbit's own mean (else the previous orbit's)"),
    // Calibration (src/calibrate/).
    k("calibrate.range_limit_nt", "nT", "full-scale limit [low, high] of each range, applied to |b_i| of the raw readings"),
    k("calibrate.saturation_fraction", "fraction", "a component is saturated at |b_i| >= this fraction of its range limit"),
    k("calibrate.range_change_window_s", "s", "samples within this time of a range change are flagged"),
    k("calibrate.max_pulse_gap_spins", "spins", "usable sun-pulse intervals lie within [P/g, g P] of the local spin period P"),
    k("calibrate.max_state_gap_s", "s", "longest state gap the spin axis is interpolated across"),
    k("calibrate.chunk_len", "samples", "samples per parallel work item"),
    // Products (src/products/, src/io/dataset/).
    k("products.formats", "-", "formats written: any of \"nc\", \"cdf\", \"h5\" (--format overrides)"),
    k("products.survey_instrument", "-", "the instrument L2 is made from: \"afg\" or \"dfg\""),
    k("products.write.deflate", "zlib level 0-9", "compression of NetCDF-4 and HDF5 data variables (0 = none)"),
    k("products.write.cdf_gzip", "gzip level 0-9", "compression of CDF record-varying variables (the real MMS files use 6)"),
    k("products.write.cdf_checksum", "bool", "write the optional CDF MD5 checksum"),
    // Task graph (src/pipeline/graph.rs, docs/cluster.md); not recorded in products.
    k("plan.offsets_block_orbits", "orbits", "whole orbits per offsets task of `fgmcal plan` (each orbit is independent: any size gives the same files)"),
    k("plan.fits_task_blocks", "blocks", "consecutive final-table blocks per fits task of `fgmcal plan` (each block is fitted alone: any size gives the same files)"),
    k("plan.products_block_days", "days", "UTC days per products task of `fgmcal plan` (each day is independent: any size gives the same files)"),
];
