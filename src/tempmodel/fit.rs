//! The penalised least-squares fit of one window of orbits, one sensor axis:
//!
//! y_i = ⟨A(T)⟩_i + Σ_p c_p ⟨x_p⟩_i + c_s ⟨s⟩_i + L_{p(i)} + r·days_i + noise(σ_i),
//!
//! ⟨·⟩_i the mean over the sample's interval (its dynamic offset is a mean over it),
//! A a linear B-spline on knots every `a_bin_width` °C, x_p the lagged eclipse drive
//! terms ([`super::response`]), s the shadowed fraction (the optional step term), L_p
//! a free level per piece (orbit or segment) with the first piece fixed at 0, r an
//! optional drift. The objective is Σ (y_i − ŷ_i)²/σ_i² + λ_A w̄ Σ (Δ²a)² + small
//! ridges, w̄ the mean weight, solved through the normal equations (Cholesky), with
//! iterated clipping of outliers.

use super::pwlin::{PwLinear, Spd};
use super::response::MAX_TERMS;
use super::TempModelConfig;

/// Points per interval at which T_S and the drive are averaged.
pub const NSUB: usize = 8;

/// One usable offset sample, one axis.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Obs {
    /// T_S at the interval's sub-points (`nsub` of them).
    pub temps: [f64; NSUB],
    pub nsub: usize,
    pub y: f64,
    pub w: f64,
    pub piece: usize,
    /// Time from the window's reference, days (used with the drift term).
    pub days: f64,
    /// Interval means of the lagged drive terms and of the shadowed fraction.
    pub x: [f64; MAX_TERMS],
    pub s: f64,
    /// Mean spin-axis field over the interval, nT (0 where unknown).
    pub bz: f64,
    /// The thermal eclipse whose drive the interval feels (the last to start before
    /// it; [`NO_ECLIPSE`]: none).
    pub ecl: u32,
}

/// [`Obs::ecl`] of an interval before every thermal eclipse.
pub const NO_ECLIPSE: u32 = u32::MAX;

/// What the window's design holds besides A, levels and drift.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Terms {
    /// Lagged drive terms (0: no eclipse response).
    pub response: usize,
    /// The direct step term c_s·s(t).
    pub step: bool,
    /// The spin-axis coupling κ·B_z.
    pub coupling: bool,
    /// Also the covariance of the parameters a prediction takes ([`ParamCov`]): the
    /// final windows' fits, whose σ the table carries.
    pub cov: bool,
    /// Prior σ of each eclipse's own amplitude of the constant drive term, nT (0: no
    /// per-eclipse amplitudes; [`TempModelConfig::eclipse_spread_nt`]).
    pub eclipse_prior_nt: f64,
}

/// The covariance of the parameters that o(t) takes (A, the drive terms, the step,
/// the levels, the drift; not κ, which o(t) does not hold), and where each sits.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ParamCov {
    /// Parameters (rows and columns of `m`).
    pub n: usize,
    /// A's knots are columns 0..ma.
    pub ma: usize,
    /// Column of each lagged drive term (None: not active in the window).
    pub resp: Vec<Option<usize>>,
    pub step: Option<usize>,
    /// Column of each piece's level (None: no data there, or the first piece with
    /// data, whose level is fixed at 0).
    pub level: Vec<Option<usize>>,
    pub drift: Option<usize>,
    /// Column of each eclipse's own amplitude (by [`Obs::ecl`]), and its prior σ, nT.
    pub eclipse: Vec<(u32, usize)>,
    pub eclipse_prior_nt: f64,
    /// N⁻¹·max(1, χ²/dof), n × n, row-major (N the penalised normal matrix: the
    /// penalty acts as a prior, so unconstrained parts keep a large variance).
    pub m: Vec<f64>,
}

impl ParamCov {
    /// gᵀ·M·g for a sparse design row g of (column, value).
    pub fn quad(&self, g: &[(usize, f64)]) -> f64 {
        let mut v = 0.0;
        for &(i, a) in g {
            let row = &self.m[i * self.n..(i + 1) * self.n];
            for &(j, b) in g {
                v += a * b * row[j];
            }
        }
        v.max(0.0)
    }
}

#[derive(Clone, Debug)]
pub(crate) struct AxisFit {
    pub a: PwLinear,
    /// Coefficients of the lagged drive terms, nT (empty: none).
    pub c: Vec<f64>,
    /// Each eclipse's own amplitude of the constant drive term, by [`Obs::ecl`], nT.
    pub eclipse_u: Vec<(u32, f64)>,
    /// The step term and its 1σ, nT (None: not fitted).
    pub step: Option<(f64, f64)>,
    /// The spin-axis coupling κ and its 1σ (None: not fitted).
    pub coupling: Option<(f64, f64)>,
    /// Level per piece (None: no data in that piece).
    pub levels: Vec<Option<f64>>,
    /// Linear drift in time, nT/day (0 without the drift term).
    pub drift: f64,
    /// Covariance of the levels (P×P, scaled by max(1, χ²/dof)); NaN where no level.
    pub level_cov: Vec<f64>,
    pub n_used: usize,
    pub n_clipped: usize,
    /// √(χ²/dof) of the used points.
    pub chi_red: f64,
    /// χ² of the used points.
    pub chi2: f64,
    /// Σ min(z², clip_nsigma²) over every point: comparable between fits whatever
    /// they clipped (used to choose τ).
    pub loss: f64,
    /// With [`Terms::cov`]: the parameters' covariance.
    pub cov: Option<ParamCov>,
}

pub(crate) enum FitFail {
    TooFew,
    Singular,
}

fn a_knots(temps: impl Iterator<Item = f64>, h: f64) -> Vec<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in temps {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let k0 = (lo / h).floor();
    let mut k1 = (hi / h).ceil();
    if k1 <= k0 {
        k1 = k0 + 1.0;
    }
    let m = (k1 - k0).round() as usize + 1;
    (0..m).map(|j| (k0 + j as f64) * h).collect()
}

/// The A part of each observation's design row: the mean of its sub-points' linear
/// B-spline weights on `knots`, one entry per column.
#[derive(Default)]
struct ARows {
    knots: Vec<f64>,
    entries: Vec<(usize, f64)>,
    /// Observation i's entries are `entries[start[i]..start[i + 1]]`.
    start: Vec<usize>,
}

impl ARows {
    fn new(obs: &[Obs], knots: Vec<f64>) -> Self {
        let ma = knots.len();
        let mut entries = Vec::with_capacity(obs.len() * 3);
        let mut start = Vec::with_capacity(obs.len() + 1);
        let mut row: Vec<(usize, f64)> = Vec::with_capacity(2 * NSUB);
        for o in obs {
            start.push(entries.len());
            row.clear();
            let f = 1.0 / o.nsub as f64;
            for &tt in &o.temps[..o.nsub] {
                let (j, w) = PwLinear::basis(&knots, tt);
                row.push((j, f * (1.0 - w)));
                if ma > 1 {
                    row.push((j + 1, f * w));
                }
            }
            // Merge the entries of one column from several sub-points.
            row.sort_unstable_by_key(|e| e.0);
            row.dedup_by(|b, a| {
                if a.0 == b.0 {
                    a.1 += b.1;
                    true
                } else {
                    false
                }
            });
            entries.extend_from_slice(&row);
        }
        start.push(entries.len());
        ARows {
            knots,
            entries,
            start,
        }
    }

    fn row(&self, i: usize) -> &[(usize, f64)] {
        &self.entries[self.start[i]..self.start[i + 1]]
    }
}

/// The columns of one iteration's normal equations: A's knots, the drive terms the
/// window's samples feel, the step, the coupling, the levels of the pieces with data
/// (the first of them fixed at 0), the drift.
struct Columns {
    ma: usize,
    /// The drive terms with a column, the first at `r0`.
    active_r: Vec<usize>,
    mr: usize,
    /// 1 with a step column (at `s0`), with a coupling column (at `k0`).
    ms: usize,
    mk: usize,
    r0: usize,
    s0: usize,
    k0: usize,
    /// Each eclipse's own amplitude column (sorted by eclipse), and its prior weight.
    ecol: Vec<(u32, usize)>,
    e_prior_w: f64,
    /// Pieces with data, and the column of each one's level.
    has: Vec<bool>,
    col: Vec<Option<usize>>,
    dcol: Option<usize>,
    np: usize,
}

impl Columns {
    fn new(
        obs: &[Obs],
        used: &[usize],
        ma: usize,
        n_pieces: usize,
        drift: bool,
        terms: Terms,
    ) -> Self {
        // Response columns only for the terms the window's samples feel.
        let active_r: Vec<usize> = (0..terms.response)
            .filter(|&p| used.iter().any(|&i| obs[i].x[p].abs() > 1e-9))
            .collect();
        let mr = active_r.len();
        let ms = usize::from(terms.step && used.iter().any(|&i| obs[i].s > 1e-6));
        let mk = usize::from(terms.coupling && used.iter().any(|&i| obs[i].bz != 0.0));
        let r0 = ma;
        let s0 = r0 + mr;
        let k0 = s0 + ms;
        // Per-eclipse amplitudes of the constant drive term, where the window fits it.
        let mut ecol: Vec<(u32, usize)> = Vec::new();
        if terms.eclipse_prior_nt > 0.0 && active_r.first() == Some(&0) {
            let mut e: Vec<u32> = used
                .iter()
                .filter(|&&i| obs[i].ecl != NO_ECLIPSE && obs[i].x[0].abs() > 1e-9)
                .map(|&i| obs[i].ecl)
                .collect();
            e.sort_unstable();
            e.dedup();
            ecol = e
                .into_iter()
                .enumerate()
                .map(|(j, e)| (e, k0 + mk + j))
                .collect();
        }
        // Level columns: pieces with data, the first of them fixed at 0.
        let mut has = vec![false; n_pieces];
        for &i in used {
            has[obs[i].piece] = true;
        }
        let mut col: Vec<Option<usize>> = vec![None; n_pieces];
        let mut np = ma + mr + ms + mk + ecol.len();
        let mut first = true;
        for p in 0..n_pieces {
            if has[p] {
                if first {
                    first = false;
                } else {
                    col[p] = Some(np);
                    np += 1;
                }
            }
        }
        let dcol = drift.then(|| {
            np += 1;
            np - 1
        });
        Columns {
            ma,
            active_r,
            mr,
            ms,
            mk,
            r0,
            s0,
            k0,
            e_prior_w: if ecol.is_empty() {
                0.0
            } else {
                terms.eclipse_prior_nt.powi(-2)
            },
            ecol,
            has,
            col,
            dcol,
            np,
        }
    }

    /// The design row of `o`, whose A entries are `a_row`.
    fn design(&self, o: &Obs, a_row: &[(usize, f64)], row: &mut Vec<(usize, f64)>) {
        row.clear();
        row.extend_from_slice(a_row);
        for (j, &p) in self.active_r.iter().enumerate() {
            row.push((self.r0 + j, o.x[p]));
        }
        if self.ms == 1 {
            row.push((self.s0, o.s));
        }
        if self.mk == 1 {
            row.push((self.k0, o.bz));
        }
        if let Ok(j) = self.ecol.binary_search_by_key(&o.ecl, |e| e.0) {
            row.push((self.ecol[j].1, o.x[0]));
        }
        if let Some(c) = self.col[o.piece] {
            row.push((c, 1.0));
        }
        if let Some(c) = self.dcol {
            row.push((c, o.days));
        }
    }
}

/// One iteration's solution: the factored normal matrix, the parameters, every
/// point's normalised residual, χ² and √(χ²/dof) of the used points.
struct Solved {
    nm: Spd,
    x: Vec<f64>,
    z: Vec<f64>,
    chi2: f64,
    chi_red: f64,
    n_used: usize,
}

pub(crate) fn fit_axis(
    obs: &[Obs],
    n_pieces: usize,
    drift: bool,
    terms: Terms,
    cfg: &TempModelConfig,
) -> Result<AxisFit, FitFail> {
    let mut active = vec![true; obs.len()];
    let mut iter = 0;
    // The A entries of every observation's row, kept while the knots stay the same
    // (they change only when clipping moves the temperature range).
    let mut a_rows = ARows::default();
    loop {
        let used: Vec<usize> = (0..obs.len()).filter(|&i| active[i]).collect();
        if used.len() < cfg.min_window_points.max(3) {
            return Err(FitFail::TooFew);
        }
        let ak = a_knots(
            used.iter()
                .flat_map(|&i| obs[i].temps[..obs[i].nsub].iter().copied()),
            cfg.a_bin_width,
        );
        if a_rows.knots != ak {
            a_rows = ARows::new(obs, ak.clone());
        }
        let cols = Columns::new(obs, &used, ak.len(), n_pieces, drift, terms);
        let sol = solve(obs, &used, &active, &a_rows, &cols, cfg)?;
        let mut az: Vec<f64> = used.iter().map(|&i| sol.z[i].abs()).collect();
        az.sort_by(f64::total_cmp);
        let mad = 1.4826 * az[az.len() / 2];
        let lim = cfg.clip_nsigma * mad.max(1.0);
        let new_active: Vec<bool> = sol.z.iter().map(|v| v.abs() <= lim).collect();
        let changed = new_active != active;
        if changed && iter < cfg.clip_iterations {
            active = new_active;
            iter += 1;
            continue;
        }
        return Ok(finish(obs.len(), ak, &cols, sol, n_pieces, terms, cfg));
    }
}

/// The penalised normal equations of the points `used`, solved, and the residuals of
/// every point (clipped ones may come back).
fn solve(
    obs: &[Obs],
    used: &[usize],
    active: &[bool],
    a_rows: &ARows,
    cols: &Columns,
    cfg: &TempModelConfig,
) -> Result<Solved, FitFail> {
    let (ma, np) = (cols.ma, cols.np);
    let (r0, mr, ms, mk) = (cols.r0, cols.mr, cols.ms, cols.mk);
    let mut nm = Spd::zeros(np);
    let mut rhs = vec![0.0; np];
    let mut wsum = 0.0;
    let mut row: Vec<(usize, f64)> = Vec::with_capacity(2 * NSUB + 8);
    for &i in used {
        let o = &obs[i];
        cols.design(o, a_rows.row(i), &mut row);
        for &(r, xr) in &row {
            rhs[r] += o.w * xr * o.y;
            for &(c, xc) in &row {
                nm.add(r, c, o.w * xr * xc);
            }
        }
        wsum += o.w;
    }
    let wbar = wsum / used.len() as f64;
    // Second-difference penalty on A (uniform knots).
    nm.add_second_difference(0, ma, cfg.a_penalty * wbar);
    for j in 0..ma {
        nm.add(j, j, 1e-9 * wbar);
    }
    for j in r0..r0 + mr + ms + mk {
        nm.add(j, j, cfg.response_ridge * wbar);
    }
    // Each eclipse's amplitude is shrunk toward the window's shared one (prior 0,
    // σ the eclipses' spread): an eclipse without data keeps the shared response.
    for &(_, c) in &cols.ecol {
        nm.add(c, c, cols.e_prior_w);
    }
    if let Some(c) = cols.dcol {
        nm.add(c, c, 1e-9 * wbar);
    }
    if !nm.factor() {
        return Err(FitFail::Singular);
    }
    let x = nm.solve(&rhs);
    if x.iter().any(|v| !v.is_finite()) {
        return Err(FitFail::Singular);
    }
    let mut z = vec![0.0; obs.len()];
    let mut chi2 = 0.0;
    for (i, o) in obs.iter().enumerate() {
        cols.design(o, a_rows.row(i), &mut row);
        let pred: f64 = row.iter().map(|&(c, v)| v * x[c]).sum();
        z[i] = (o.y - pred) * o.w.sqrt();
        if active[i] {
            chi2 += z[i] * z[i];
        }
    }
    let dof = used.len() as f64 - np as f64;
    let chi_red = if dof > 0.0 { (chi2 / dof).sqrt() } else { 1.0 };
    Ok(Solved {
        nm,
        x,
        z,
        chi2,
        chi_red,
        n_used: used.len(),
    })
}

/// The converged fit: the parameters, the covariances (N⁻¹ columns of the level
/// parameters, the step and the coupling; all of them with [`Terms::cov`]), the loss.
fn finish(
    n_obs: usize,
    ak: Vec<f64>,
    cols: &Columns,
    sol: Solved,
    n_pieces: usize,
    terms: Terms,
    cfg: &TempModelConfig,
) -> AxisFit {
    let (ma, np, r0, s0, k0) = (cols.ma, cols.np, cols.r0, cols.s0, cols.k0);
    let (ms, mk, mr, dcol) = (cols.ms, cols.mk, cols.mr, cols.dcol);
    let (has, col, active_r) = (&cols.has, &cols.col, &cols.active_r);
    let Solved {
        nm,
        x,
        z,
        chi2,
        chi_red,
        n_used,
    } = sol;
    let s2 = chi_red.max(1.0).powi(2);
    let inv_col = |c: usize| {
        let mut e = vec![0.0; np];
        e[c] = 1.0;
        nm.solve(&e)
    };
    let mut cov = vec![f64::NAN; n_pieces * n_pieces];
    let cols_p: Vec<(usize, usize)> = (0..n_pieces)
        .filter_map(|p| col[p].map(|c| (p, c)))
        .collect();
    let fixed = (0..n_pieces).find(|&p| has[p] && col[p].is_none());
    for &(p, c) in &cols_p {
        let v = inv_col(c);
        for &(q, d) in &cols_p {
            cov[p * n_pieces + q] = v[d] * s2;
        }
        if let Some(f) = fixed {
            cov[p * n_pieces + f] = 0.0;
            cov[f * n_pieces + p] = 0.0;
        }
    }
    if let Some(f) = fixed {
        cov[f * n_pieces + f] = 0.0;
    }
    let step = (ms == 1).then(|| (x[s0], (inv_col(s0)[s0] * s2).max(0.0).sqrt()));
    let coupling = (mk == 1).then(|| (x[k0], (inv_col(k0)[k0] * s2).max(0.0).sqrt()));
    let levels = (0..n_pieces)
        .map(|p| {
            if !has[p] {
                None
            } else {
                Some(col[p].map_or(0.0, |c| x[c]))
            }
        })
        .collect();
    let cap = cfg.clip_nsigma * cfg.clip_nsigma;
    let loss = z.iter().map(|v| (v * v).min(cap)).sum();
    let mut c = vec![0.0; if mr == 0 { 0 } else { terms.response }];
    for (j, &p) in active_r.iter().enumerate() {
        c[p] = x[r0 + j];
    }
    let eclipse_u = cols.ecol.iter().map(|&(e, k)| (e, x[k])).collect();
    let param_cov = terms.cov.then(|| {
        let mut m = vec![0.0; np * np];
        for k in 0..np {
            for (i, v) in inv_col(k).into_iter().enumerate() {
                m[i * np + k] = v * s2;
            }
        }
        let mut resp = vec![None; terms.response];
        for (j, &p) in active_r.iter().enumerate() {
            resp[p] = Some(r0 + j);
        }
        ParamCov {
            n: np,
            ma,
            resp,
            step: (ms == 1).then_some(s0),
            level: col.clone(),
            drift: dcol,
            eclipse: cols.ecol.clone(),
            eclipse_prior_nt: terms.eclipse_prior_nt,
            m,
        }
    });
    AxisFit {
        a: PwLinear {
            knots: ak,
            coef: x[..ma].to_vec(),
        },
        c,
        eclipse_u,
        step,
        coupling,
        levels,
        drift: dcol.map_or(0.0, |c| x[c]),
        level_cov: cov,
        n_used,
        n_clipped: n_obs - n_used,
        chi_red,
        chi2,
        loss,
        cov: param_cov,
    }
}

impl AxisFit {
    /// Level difference L_q − L_p and its standard deviation.
    pub fn level_diff(&self, p: usize, q: usize) -> Option<(f64, f64)> {
        let n = self.levels.len();
        let (lp, lq) = (self.levels[p]?, self.levels[q]?);
        let c = |i: usize, j: usize| self.level_cov[i * n + j];
        let var = c(p, p) + c(q, q) - 2.0 * c(p, q);
        Some((lq - lp, var.max(0.0).sqrt()))
    }
}
