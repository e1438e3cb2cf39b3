//! A final block's rows with their σ (docs/temperature-model.md §12): the block's
//! points compressed with each point's tolerance widened by the model's own σ there
//! (within a cap), the rows' values moved to least squares within those tolerances
//! (`table::refine`), then σ on the rows (`table::sigma`): an upper envelope of the
//! model's σ (stepping at the edges of the jumps' time spans that hold points), and
//! at each row, in quadrature, dev_scale times the rms of the table's deviation from
//! o(t) over the row's two segments.

use super::Config;
use crate::table::compress::{self, CompressError, Knot, Pin};
use crate::table::sigma::{self, SigmaError, SigmaRows};

pub(crate) enum Fail {
    Compress(CompressError),
    Sigma(SigmaError),
}

/// The compressed block: its rows with σ, and the points' widening (for the check).
pub(crate) struct CompressedBlock {
    pub rows: SigmaRows,
    t: Vec<i64>,
    widen: Vec<f64>,
}

impl CompressedBlock {
    /// The tolerance of a sample at `x`: √(tol² + widen²) at a point, `tol` elsewhere
    /// (a pin's time, where the block's own o(t) is checked against the plain bound).
    pub fn tolerance_at(&self, x: i64, tol: f64) -> f64 {
        match self.t.binary_search(&x) {
            Ok(i) if self.widen[i].is_finite() => tol.hypot(self.widen[i]),
            _ => tol,
        }
    }
}

/// What the σ of a block's rows is made from: the fit's points with the model's σ at
/// each, the spans where σ steps (open jump times, unverified orbits) and the block's
/// own span [start, end).
pub(crate) struct ModelSigma<'a> {
    pub pt: &'a [i64],
    pub sigma: [&'a [f64]; 2],
    pub spans: &'a [(i64, i64)],
    pub span: (i64, i64),
}

/// The model's σ of axis `a` at each of the sorted times `t` (NaN where `t` is not
/// one of the fit's points).
fn model_sigma(f: &ModelSigma, t: &[i64], a: usize) -> Vec<f64> {
    let mut k = 0usize;
    t.iter()
        .map(|&x| {
            while k < f.pt.len() && f.pt[k] < x {
                k += 1;
            }
            match (f.pt.get(k), f.sigma[a].get(k)) {
                (Some(&p), Some(&s)) if p == x => s,
                _ => f64::NAN,
            }
        })
        .collect()
}

/// The table's offsets at the times `t` (linear between rows, the first held before
/// the start and the last after the end).
fn table_at(knots: &[Knot], t: &[i64]) -> Vec<[f64; 2]> {
    t.iter()
        .map(|&x| compress::table_at(knots, x).unwrap_or(knots[0].o))
        .collect()
}

/// Compresses the block's samples `(t, o)` (its points, and o(t) at a stepping edge)
/// with `breaks` and `pins`, and puts σ on the rows (module text).
pub(crate) fn compress_with_sigma(
    f: &ModelSigma,
    t: &[i64],
    o: [&[f64]; 2],
    breaks: &[i64],
    pins: &[Pin],
    cfg: &Config,
) -> Result<CompressedBlock, Fail> {
    let sc = &cfg.compress.sigma;
    let sm = [model_sigma(f, t, 0), model_sigma(f, t, 1)];
    // The extra tolerance w with √(tol² + w²) = min(√(tol² + (k·σ)²), (1 + cap)·tol).
    let tol = cfg.compress.tolerance_nt;
    let w_max = tol * ((1.0 + sc.widen_max).powi(2) - 1.0).sqrt();
    let widen: Vec<f64> = (0..t.len())
        .map(|i| (sc.widen * sm[0][i].max(sm[1][i])).min(w_max))
        .collect();
    let mut comp =
        compress::Compressor::with_pins(breaks, pins, &cfg.compress).map_err(Fail::Compress)?;
    comp.push_widened(t, o[0], o[1], &widen)
        .map_err(Fail::Compress)?;
    let (knots, _) = comp.finish();
    // The rows' values that deviate least from o(t) within the same tolerances (the
    // pins keep theirs).
    let eps0 = cfg.compress.pin_reach() * (1.0 - 2.0 * compress::PIN_TOLERANCE_REL);
    let eps: Vec<f64> = widen
        .iter()
        .map(|&w| if w.is_finite() { eps0.hypot(w) } else { eps0 })
        .collect();
    let pin_t: Vec<i64> = pins.iter().map(|p| p.t).collect();
    let knots = crate::table::refine::refine(&knots, t, o, &eps, &pin_t);
    let tab = table_at(&knots, t);
    let dev: Vec<[f64; 2]> = (0..t.len())
        .map(|i| [tab[i][0] - o[0][i], tab[i][1] - o[1][i]])
        .collect();
    // σ steps at the edges of the spans that hold points (a perigee's jump span lies
    // in high range).
    let sbreaks: Vec<i64> = f
        .spans
        .iter()
        .filter(|j| t.partition_point(|&x| x < j.0) < t.partition_point(|&x| x < j.1))
        .flat_map(|j| [j.0, j.1])
        .filter(|&x| x > f.span.0 && x < f.span.1)
        .collect();
    // The envelope's limit holds on the total σ: the block's rms deviation stands in
    // for the compression part each row adds afterwards.
    let c_block = [0, 1].map(|a| {
        let v: Vec<f64> = dev.iter().map(|d| d[a]).filter(|x| x.is_finite()).collect();
        (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
    });
    let hi = [0, 1].map(|a| -> Vec<f64> {
        sm[a]
            .iter()
            .map(|&x| sc.upper(x, sc.dev_scale * c_block[a]))
            .collect()
    });
    let mut rows = sigma::sigma_rows(&knots, t, [&sm[0], &sm[1]], [&hi[0], &hi[1]], &sbreaks)
        .map_err(Fail::Sigma)?;
    sigma::add_deviation(&mut rows, t, &dev, sc.dev_scale);
    Ok(CompressedBlock {
        rows,
        t: t.to_vec(),
        widen,
    })
}
