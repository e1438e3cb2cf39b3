//! Compression of o1(t), o2(t) at every sample into table knots for linear
//! interpolation, with a guaranteed maximum deviation (L∞) at every sample.
//!
//! Algorithm (connected piecewise-linear L∞ approximation, both components sharing
//! knots, knots at sample times): a segment starting at knot time t₀ is the line
//! v(t) = a + b (t − t₀) per component. Its feasible set is the convex polygon of (a, b)
//! with a in the interval I reachable from the previous segment and
//! |a + b (t_i − t₀) − y_i| ≤ ε for every sample taken so far; each new sample clips the
//! polygon by two half-planes. When either component's polygon would become empty the
//! segment ends at the previous sample t_e, and the next segment starts there with I =
//! {a + b (t_e − t₀) : (a, b) in the polygon} (the full set of reachable knot values, not
//! one chosen value as in the plain swing filter). After the last segment the knot
//! values are chosen backwards: the last segment takes its polygon's vertex mean, every
//! earlier one the middle of the chord of its polygon on which its end value equals the
//! next segment's start value (non-empty because that value lies in the projection).
//!
//! Forced breaks (jumps, eclipse entry/exit) at tb split the samples into t < tb and
//! t ≥ tb. The piece before ends with a knot at tb − 1 ns on its last line and the piece
//! after starts with a knot at tb on its first line, so the table reproduces the
//! discontinuity within 1 ns.
//!
//! Pins ([`Compressor::with_pins`]): a knot the table must have at time t with exactly
//! the value v. The final table is made of blocks of days compressed one by one
//! (pipeline::tables); two neighbouring blocks both pin the same value at
//! their shared edge, so each ends (starts) with that knot and the assembled table is
//! continuous there although neither compression saw the other's samples. A pin is
//! taken as a sample of tolerance ε·[`PIN_TOLERANCE_REL`], and every other sample's
//! tolerance shrinks by as much; after the backward pass the knot at t (inserted if
//! the segments put none there) is set to v exactly. That moves the table by at most
//! the pin's tolerance, which the samples' shrunk tolerance leaves room for.
//!
//! Guarantee: every finite sample is within ε·(1 − `margin`) of the table in exact
//! arithmetic; the result is checked with [`max_deviation`] and an error is returned
//! if rounding ever broke the bound. Non-finite samples are skipped (not constrained).

use serde::{Deserialize, Serialize};

/// Settings of the table compression.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CompressConfig {
    /// Largest deviation of the table from o(t) at any sample, nT (default 0.010).
    pub tolerance_nt: f64,
    /// Relative margin kept against rounding (default 1e-6).
    pub margin: f64,
    /// How far a final table's stored σ may lie above the model's (`table::sigma`).
    pub sigma: SigmaBound,
}

impl CompressConfig {
    /// How far a pin's value may lie from o(t) at a sample at the pin's time for the
    /// bound to hold there (ε = tolerance·(1 − margin)).
    pub fn pin_reach(&self) -> f64 {
        self.tolerance_nt * (1.0 - self.margin)
    }
}

impl Default for CompressConfig {
    fn default() -> Self {
        CompressConfig {
            tolerance_nt: 0.010,
            margin: 1e-6,
            sigma: SigmaBound::default(),
        }
    }
}

/// How a final table's σ is made and stored (docs/temperature-model.md §12).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SigmaBound {
    /// The rows' envelope of the model's σ lies at most `rel`·σ + `abs_nt` above it,
    /// or, where that is less, at most at `free_nt` (defaults 0.5, 0.003 nT and 0.04
    /// nT: below `free_nt` a σ may be overstated rather than cost a row; it stays below
    /// the flag's threshold) ...
    pub rel: f64,
    pub abs_nt: f64,
    pub free_nt: f64,
    /// ... and each row adds the compression's part in quadrature: `dev_scale` times
    /// the rms of the table's deviation from o(t) over the row's two segments
    /// (default 0.7).
    pub dev_scale: f64,
    /// A point's tolerance is √(tolerance_nt² + (widen·σ_model)²), at most
    /// (1 + `widen_max`)·tolerance_nt: the table need not follow o(t) more closely
    /// than o(t) knows itself (defaults 2 and 0.12).
    pub widen: f64,
    pub widen_max: f64,
}

impl Default for SigmaBound {
    fn default() -> Self {
        SigmaBound {
            rel: 0.5,
            abs_nt: 0.003,
            free_nt: 0.04,
            dev_scale: 0.7,
            widen: 2.0,
            widen_max: 0.12,
        }
    }
}

impl SigmaBound {
    /// The most an envelope of the target σ may store at a point: the largest S with
    /// √(S² + f²) ≤ (1 + rel)·√(target² + f²) + abs_nt, f the part added in
    /// quadrature afterwards (the bound holds on the total σ the row will carry).
    pub fn upper(&self, target: f64, f: f64) -> f64 {
        let total = ((1.0 + self.rel) * target.hypot(f) + self.abs_nt).max(self.free_nt);
        (total * total - f * f).max(target * target).sqrt()
    }
}

/// One table row: O1, O2 at `t` (TT2000 ns), linearly interpolated between rows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Knot {
    pub t: i64,
    pub o: [f64; 2],
}

/// A knot the table must have: at `t` with exactly the value `o` (module text).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pin {
    pub t: i64,
    pub o: [f64; 2],
}

/// Tolerance of a pin, relative to ε: tight enough that setting the knot to the exact
/// value afterwards costs nothing measurable, loose enough for the polygon clipping
/// (a band of 2·10⁻⁹ nT at the default tolerance).
pub const PIN_TOLERANCE_REL: f64 = 1e-7;

#[derive(Clone, Debug, PartialEq)]
pub struct Compressed {
    pub knots: Vec<Knot>,
    /// Samples skipped for a non-finite value.
    pub skipped: usize,
    /// [`max_deviation`] of the result, nT.
    pub max_deviation: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CompressError {
    #[error("compress: {t} times, {o1} O1 and {o2} O2 values")]
    Length { t: usize, o1: usize, o2: usize },
    #[error("compress: sample times decrease at index {index}")]
    NotSorted { index: usize },
    #[error("compress: tolerance must be finite and > 0, margin in [0, 0.5)")]
    Config,
    #[error("compress: samples at the same time {t} differ by more than twice the tolerance")]
    Infeasible { t: i64 },
    #[error("compress: rounding broke the bound: max deviation {dev} nT > {tol} nT")]
    Bound { dev: f64, tol: f64 },
    #[error(
        "compress: pin at {t}: a non-finite value, or another pin at that time with another value"
    )]
    Pin { t: i64 },
}

type Pt = (f64, f64);

/// Clips convex polygon `p` to lo ≤ a + b·tau ≤ hi into `out`.
fn clip(p: &[Pt], tau: f64, lo: f64, hi: f64, out: &mut Vec<Pt>, tmp: &mut Vec<Pt>) {
    let half = |src: &[Pt], dst: &mut Vec<Pt>, f: &dyn Fn(Pt) -> f64| {
        dst.clear();
        let n = src.len();
        for i in 0..n {
            let (p, q) = (src[i], src[(i + 1) % n]);
            let (fp, fq) = (f(p), f(q));
            if fp >= 0.0 {
                dst.push(p);
            }
            if (fp >= 0.0) != (fq >= 0.0) {
                let s = fp / (fp - fq);
                dst.push((p.0 + s * (q.0 - p.0), p.1 + s * (q.1 - p.1)));
            }
        }
        // Drop near-duplicate consecutive vertices.
        dst.dedup_by(|b, a| (b.0 - a.0).abs() <= 1e-15 && (b.1 - a.1).abs() <= 1e-21);
    };
    half(p, tmp, &|v: Pt| v.0 + v.1 * tau - lo);
    half(tmp, out, &|v: Pt| hi - v.0 - v.1 * tau);
}

/// Most vertices kept per polygon. Removing a vertex of a convex polygon shrinks it, so
/// pruning keeps every kept point feasible (it can only cost rows, never the bound);
/// without it dense sampling (16 S/s) grows polygons of hundreds of nearly collinear
/// vertices and the clipping cost with them.
const MAX_VERTICES: usize = 16;

/// Removes the vertices spanning the smallest triangles until `MAX_VERTICES` remain.
fn prune(p: &mut Vec<Pt>) {
    while p.len() > MAX_VERTICES {
        let n = p.len();
        let area = |i: usize| {
            let (a, b, c) = (p[(i + n - 1) % n], p[i], p[(i + 1) % n]);
            ((b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1)).abs()
        };
        let k = (0..n)
            .min_by(|&i, &j| area(i).total_cmp(&area(j)))
            .unwrap_or(0);
        p.remove(k);
    }
}

fn project(p: &[Pt], tau: f64) -> (f64, f64) {
    p.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            let x = v.0 + v.1 * tau;
            (lo.min(x), hi.max(x))
        })
}

/// A point of polygon `p` with a + b·tau = v (the middle of that chord).
fn chord_point(p: &[Pt], tau: f64, v: f64) -> Pt {
    let n = p.len();
    let g = |q: Pt| q.0 + q.1 * tau - v;
    let mut pts: Vec<Pt> = Vec::with_capacity(4);
    for i in 0..n {
        let (a, b) = (p[i], p[(i + 1) % n]);
        let (ga, gb) = (g(a), g(b));
        if ga == 0.0 {
            pts.push(a);
        }
        if (ga < 0.0 && gb > 0.0) || (ga > 0.0 && gb < 0.0) {
            let s = ga / (ga - gb);
            pts.push((a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1)));
        }
    }
    let (b_mid, found) = if pts.is_empty() {
        // Rounding: v sits on the edge of the projection; take the nearest vertex.
        let q = p
            .iter()
            .copied()
            .min_by(|x, y| g(*x).abs().total_cmp(&g(*y).abs()))
            .unwrap_or((v, 0.0));
        (q.1, false)
    } else {
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), q| {
                (l.min(q.1), h.max(q.1))
            });
        (0.5 * (lo + hi), true)
    };
    let _ = found;
    (v - b_mid * tau, b_mid)
}

fn centre(p: &[Pt]) -> Pt {
    let n = p.len() as f64;
    let s = p.iter().fold((0.0, 0.0), |s, q| (s.0 + q.0, s.1 + q.1));
    (s.0 / n, s.1 / n)
}

/// A closed segment: start time, end time, feasible polygons (or, for a segment of
/// samples at one time only, the feasible value intervals).
struct Seg {
    t0: i64,
    t_end: i64,
    poly: [Vec<Pt>; 2],
    iv: [(f64, f64); 2],
}

/// The piece being compressed: samples since the last forced break, the closed
/// segments and the open one.
struct Piece {
    segs: Vec<Seg>,
    t0: i64,
    iv: [(f64, f64); 2],
    poly: [Vec<Pt>; 2],
    have_poly: bool,
    t_last: i64,
    trial: [Vec<Pt>; 2],
    tmp: Vec<Pt>,
    /// Time of the first knot (the previous break, or the first sample).
    start: i64,
    /// The next forced break, if any: the piece ends before it.
    lim: Option<i64>,
    /// Time of the last sample taken.
    t_end_sample: i64,
}

fn secs(dt: i64) -> f64 {
    dt as f64 * 1e-9
}

impl Piece {
    fn new(t: i64, y: [f64; 2], eps: f64, start: i64, lim: Option<i64>) -> Piece {
        Piece {
            segs: Vec::new(),
            t0: t,
            iv: [(y[0] - eps, y[0] + eps), (y[1] - eps, y[1] + eps)],
            poly: [Vec::with_capacity(16), Vec::with_capacity(16)],
            have_poly: false,
            t_last: t,
            trial: [Vec::with_capacity(16), Vec::with_capacity(16)],
            tmp: Vec::with_capacity(16),
            start,
            lim,
            t_end_sample: t,
        }
    }

    /// Takes one more sample (time not before the previous one).
    fn push(&mut self, t: i64, y: [f64; 2], eps: f64) -> Result<(), CompressError> {
        if t != self.t0 {
            self.push_later(t, y, eps);
            return Ok(());
        }
        // At the open segment's start (a repeated time): only the start values narrow.
        self.t_end_sample = t;
        let Piece {
            iv,
            poly,
            have_poly,
            trial,
            tmp,
            ..
        } = self;
        if *have_poly {
            let mut ok = true;
            for c in 0..2 {
                clip(&poly[c], 0.0, y[c] - eps, y[c] + eps, &mut trial[c], tmp);
                ok &= !trial[c].is_empty();
            }
            if !ok {
                return Err(CompressError::Infeasible { t });
            }
            std::mem::swap(poly, trial);
        } else {
            for c in 0..2 {
                iv[c] = (iv[c].0.max(y[c] - eps), iv[c].1.min(y[c] + eps));
                if iv[c].0 > iv[c].1 {
                    return Err(CompressError::Infeasible { t });
                }
            }
        }
        Ok(())
    }

    /// Takes a sample later than the open segment's start: always feasible (a new
    /// segment starts where the polygon would empty).
    fn push_later(&mut self, t: i64, y: [f64; 2], eps: f64) {
        self.t_end_sample = t;
        let Piece {
            segs,
            t0,
            iv,
            poly,
            have_poly,
            t_last,
            trial,
            tmp,
            ..
        } = self;
        loop {
            let tau = secs(t - *t0);
            if !*have_poly {
                for c in 0..2 {
                    let (lo, hi) = iv[c];
                    let (ylo, yhi) = (y[c] - eps, y[c] + eps);
                    poly[c].clear();
                    poly[c].extend_from_slice(&[
                        (lo, (ylo - lo) / tau),
                        (hi, (ylo - hi) / tau),
                        (hi, (yhi - hi) / tau),
                        (lo, (yhi - lo) / tau),
                    ]);
                }
                *have_poly = true;
                *t_last = t;
                return;
            }
            let mut ok = true;
            for c in 0..2 {
                clip(&poly[c], tau, y[c] - eps, y[c] + eps, &mut trial[c], tmp);
                ok &= trial[c].len() >= 3;
            }
            if ok {
                std::mem::swap(poly, trial);
                prune(&mut poly[0]);
                prune(&mut poly[1]);
                *t_last = t;
                return;
            }
            // Close the segment at t_last; the next starts there.
            let te = secs(*t_last - *t0);
            let next_iv = [project(&poly[0], te), project(&poly[1], te)];
            segs.push(Seg {
                t0: *t0,
                t_end: *t_last,
                poly: [std::mem::take(&mut poly[0]), std::mem::take(&mut poly[1])],
                iv: *iv,
            });
            *t0 = *t_last;
            *iv = next_iv;
            *have_poly = false;
            // The sample is retried against the new segment (tau > 0 since t > t_last).
        }
    }

    /// Closes the piece: knots appended to `out`, the first moved to `start` and the
    /// last to the piece's end along their lines.
    fn finish(mut self, out: &mut Vec<Knot>) {
        let end = match self.lim {
            Some(l) => l - 1,
            None => self.t_end_sample,
        };
        let start = self.start;
        let mut segs = std::mem::take(&mut self.segs);
        segs.push(Seg {
            t0: self.t0,
            t_end: self.t_last,
            poly: if self.have_poly {
                [
                    std::mem::take(&mut self.poly[0]),
                    std::mem::take(&mut self.poly[1]),
                ]
            } else {
                [Vec::new(), Vec::new()]
            },
            iv: self.iv,
        });
        // Backward choice of the lines.
        let mut lines: Vec<[Pt; 2]> = vec![[(0.0, 0.0); 2]; segs.len()];
        for (j, s) in segs.iter().enumerate().rev() {
            let next = lines.get(j + 1).copied();
            for (c, l) in lines[j].iter_mut().enumerate() {
                *l = match next {
                    _ if s.poly[c].is_empty() => (0.5 * (s.iv[c].0 + s.iv[c].1), 0.0),
                    None => centre(&s.poly[c]),
                    Some(n) => chord_point(&s.poly[c], secs(s.t_end - s.t0), n[c].0),
                };
            }
        }
        let val = |l: &[Pt; 2], t0: i64, t: i64| {
            let tau = secs(t - t0);
            [l[0].0 + l[0].1 * tau, l[1].0 + l[1].1 * tau]
        };
        let n0 = out.len();
        out.push(Knot {
            t: start,
            o: val(&lines[0], segs[0].t0, start),
        });
        for j in 1..segs.len() {
            out.push(Knot {
                t: segs[j].t0,
                o: [lines[j][0].0, lines[j][1].0],
            });
        }
        let last = segs.len() - 1;
        if end > out[out.len() - 1].t {
            out.push(Knot {
                t: end,
                o: val(&lines[last], segs[last].t0, end),
            });
        }
        // A knot moved to `start` may coincide with the next one only if every sample is
        // at `start`; keep times strictly increasing.
        let mut j = n0 + 1;
        while j < out.len() {
            if out[j].t <= out[j - 1].t {
                out.remove(j);
            } else {
                j += 1;
            }
        }
    }
}

/// Streaming form of [`compress`]: samples are pushed in time order, in chunks of
/// any size (a day at a time), and only the open piece's segments are held, so the
/// memory is bounded by the knots, not by the samples. The knots are the same as
/// [`compress`] gives on the concatenated samples.
pub struct Compressor {
    /// Tolerance of a sample (shrunk by a pin's when there are pins).
    eps: f64,
    /// Tolerance of a pin.
    eps_pin: f64,
    breaks: Vec<i64>,
    /// Index of the first break after the open piece's first sample.
    b: usize,
    /// Sorted by time, one per time; `next_pin` is the first not yet taken.
    pins: Vec<Pin>,
    next_pin: usize,
    piece: Option<Piece>,
    /// No piece was started yet.
    first: bool,
    knots: Vec<Knot>,
    skipped: usize,
    seen: usize,
    last_t: Option<i64>,
}

impl Compressor {
    pub fn new(breaks: &[i64], cfg: &CompressConfig) -> Result<Compressor, CompressError> {
        Compressor::with_pins(breaks, &[], cfg)
    }

    /// Like [`Compressor::new`], and the table gets a knot at every pin's time with
    /// exactly its value (module text). A pin at a break belongs to the piece after it.
    pub fn with_pins(
        breaks: &[i64],
        pins: &[Pin],
        cfg: &CompressConfig,
    ) -> Result<Compressor, CompressError> {
        let tol_ok = cfg.tolerance_nt.is_finite() && cfg.tolerance_nt > 0.0;
        if !tol_ok || !(0.0..0.5).contains(&cfg.margin) {
            return Err(CompressError::Config);
        }
        let mut br: Vec<i64> = breaks.to_vec();
        br.sort_unstable();
        br.dedup();
        let mut pins = pins.to_vec();
        pins.sort_by_key(|p| p.t);
        pins.dedup();
        if let Some(p) = pins
            .iter()
            .find(|p| !(p.o[0].is_finite() && p.o[1].is_finite()))
        {
            return Err(CompressError::Pin { t: p.t });
        }
        if let Some(w) = pins.windows(2).find(|w| w[0].t == w[1].t) {
            return Err(CompressError::Pin { t: w[0].t });
        }
        let eps = cfg.pin_reach();
        let eps_pin = if pins.is_empty() {
            0.0
        } else {
            eps * PIN_TOLERANCE_REL
        };
        Ok(Compressor {
            eps: eps - eps_pin,
            eps_pin,
            breaks: br,
            b: 0,
            pins,
            next_pin: 0,
            piece: None,
            first: true,
            knots: Vec::new(),
            skipped: 0,
            seen: 0,
            last_t: None,
        })
    }

    /// Takes the next samples (times sorted, and not before the previous chunk's).
    pub fn push(&mut self, t: &[i64], o1: &[f64], o2: &[f64]) -> Result<(), CompressError> {
        self.push_widened(t, o1, o2, &[])
    }

    /// As [`Compressor::push`], each sample i with the tolerance √(ε² + widen_i²)
    /// (`widen` empty: ε everywhere; a non-finite widen_i: ε).
    pub fn push_widened(
        &mut self,
        t: &[i64],
        o1: &[f64],
        o2: &[f64],
        widen: &[f64],
    ) -> Result<(), CompressError> {
        if t.len() != o1.len()
            || t.len() != o2.len()
            || !(widen.is_empty() || widen.len() == t.len())
        {
            return Err(CompressError::Length {
                t: t.len(),
                o1: o1.len(),
                o2: o2.len(),
            });
        }
        for i in 0..t.len() {
            if self.last_t.is_some_and(|p| t[i] < p) {
                return Err(CompressError::NotSorted {
                    index: self.seen + i,
                });
            }
            self.last_t = Some(t[i]);
            // Pins up to this time first (a pin before the samples at its time).
            while let Some(&p) = self.pins.get(self.next_pin).filter(|p| p.t <= t[i]) {
                self.next_pin += 1;
                self.sample(p.t, p.o, self.eps_pin)?;
            }
            if !(o1[i].is_finite() && o2[i].is_finite()) {
                self.skipped += 1;
                continue;
            }
            let eps = match widen.get(i) {
                Some(&w) if w.is_finite() => self.eps.hypot(w),
                _ => self.eps,
            };
            self.sample(t[i], [o1[i], o2[i]], eps)?;
        }
        self.seen += t.len();
        Ok(())
    }

    fn sample(&mut self, t: i64, y: [f64; 2], eps: f64) -> Result<(), CompressError> {
        if let Some(p) = self.piece.as_mut() {
            if p.lim.is_none_or(|l| t < l) {
                return p.push(t, y, eps);
            }
        }
        self.open_piece(t, y, eps);
        Ok(())
    }

    /// A new piece: the first sample, or the first at or after the open one's break.
    fn open_piece(&mut self, t: i64, y: [f64; 2], eps: f64) {
        if let Some(p) = self.piece.take() {
            p.finish(&mut self.knots);
        }
        let br = &self.breaks;
        while self.b < br.len() && br[self.b] <= t {
            self.b += 1;
        }
        let start = if self.first || self.b == 0 {
            t
        } else {
            br[self.b - 1].max(self.knots.last().map_or(i64::MIN, |k| k.t + 1))
        };
        self.first = false;
        self.piece = Some(Piece::new(t, y, eps, start, br.get(self.b).copied()));
    }

    /// The knots, and the number of samples skipped for a non-finite value.
    pub fn finish(mut self) -> (Vec<Knot>, usize) {
        // The pins after the last sample: each later than anything taken, so feasible.
        for k in self.next_pin..self.pins.len() {
            let p = self.pins[k];
            match self.piece.as_mut() {
                Some(q) if q.lim.is_none_or(|l| p.t < l) => q.push_later(p.t, p.o, self.eps_pin),
                _ => self.open_piece(p.t, p.o, self.eps_pin),
            }
        }
        if let Some(p) = self.piece.take() {
            p.finish(&mut self.knots);
        }
        // Each pin's knot gets its exact value; the table passed within the pin's
        // tolerance of it, so a knot inserted there moves it by no more.
        for p in &self.pins {
            let k = self.knots.partition_point(|k| k.t < p.t);
            match self.knots.get_mut(k) {
                Some(x) if x.t == p.t => x.o = p.o,
                _ => self.knots.insert(k, Knot { t: p.t, o: p.o }),
            }
        }
        (self.knots, self.skipped)
    }
}

/// Compresses o1(t), o2(t) (sorted sample times) into knots with max deviation ≤
/// `cfg.tolerance_nt`, honouring the forced discontinuities `breaks` (see module text).
pub fn compress(
    t: &[i64],
    o1: &[f64],
    o2: &[f64],
    breaks: &[i64],
    cfg: &CompressConfig,
) -> Result<Compressed, CompressError> {
    if t.len() != o1.len() || t.len() != o2.len() {
        return Err(CompressError::Length {
            t: t.len(),
            o1: o1.len(),
            o2: o2.len(),
        });
    }
    let mut c = Compressor::new(breaks, cfg)?;
    if let Some(i) = t.windows(2).position(|w| w[1] < w[0]) {
        return Err(CompressError::NotSorted { index: i + 1 });
    }
    c.push(t, o1, o2)?;
    let (knots, skipped) = c.finish();
    let dev = max_deviation(&knots, t, o1, o2);
    if dev > cfg.tolerance_nt {
        return Err(CompressError::Bound {
            dev,
            tol: cfg.tolerance_nt,
        });
    }
    Ok(Compressed {
        knots,
        skipped,
        max_deviation: dev,
    })
}

/// The table's O1, O2 at `t` with the contract's linear interpolation between the
/// surrounding rows (the last row holds after the end); None before the first row.
pub fn table_at(knots: &[Knot], t: i64) -> Option<[f64; 2]> {
    let n_le = knots.partition_point(|k| k.t <= t);
    let r = knots.get(n_le.checked_sub(1)?)?;
    Some(match knots.get(n_le) {
        Some(q) => {
            let f = (t - r.t) as f64 / (q.t - r.t) as f64;
            [
                r.o[0] + f * (q.o[0] - r.o[0]),
                r.o[1] + f * (q.o[1] - r.o[1]),
            ]
        }
        None => r.o,
    })
}

/// Independent check of per-sample tolerances: the largest |table − o| − tol_i over
/// every finite sample and both components (≤ 0: every sample within its own).
pub fn max_excess(knots: &[Knot], t: &[i64], o1: &[f64], o2: &[f64], tol: &[f64]) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for i in 0..t.len().min(o1.len()).min(o2.len()).min(tol.len()) {
        let d = max_deviation(knots, &t[i..=i], &o1[i..=i], &o2[i..=i]);
        if (o1[i].is_finite() && o2[i].is_finite()) || d.is_infinite() {
            worst = worst.max(d - tol[i]);
        }
    }
    worst
}

/// Independent check: the largest |table − o| over every finite sample and both
/// components, the table evaluated with the contract's linear interpolation between
/// the surrounding rows (the last row holds after the end). Infinite if a finite
/// sample lies before the first row or the table gives a non-finite value.
pub fn max_deviation(knots: &[Knot], t: &[i64], o1: &[f64], o2: &[f64]) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..t.len().min(o1.len()).min(o2.len()) {
        if !(o1[i].is_finite() && o2[i].is_finite()) {
            continue;
        }
        let Some(v) = table_at(knots, t[i]) else {
            return f64::INFINITY;
        };
        let d = (v[0] - o1[i]).abs().max((v[1] - o2[i]).abs());
        if !d.is_finite() {
            return f64::INFINITY;
        }
        worst = worst.max(d);
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_needs_two_knots_and_step_is_honoured() {
        let t: Vec<i64> = (0..1000).map(|i| i * 1_000_000_000).collect();
        let o1: Vec<f64> = t.iter().map(|&x| 1e-12 * x as f64).collect();
        let o2: Vec<f64> = t
            .iter()
            .map(|&x| if x < 500_000_000_000 { 0.0 } else { 1.0 })
            .collect();
        let c = compress(&t, &o1, &o2, &[500_000_000_000], &CompressConfig::default()).unwrap();
        assert_eq!(c.knots.len(), 4, "{:?}", c.knots);
        assert_eq!(c.knots[1].t, 499_999_999_999);
        assert!(c.max_deviation <= 0.01);
        let none = compress(&t, &o1, &o2, &[], &CompressConfig::default()).unwrap();
        assert!(none.max_deviation <= 0.01);
    }

    /// Two blocks of one curve, each compressed alone with the shared edge pinned (the
    /// two fits differ there by 8 pT, the pin is their mean), and a pin inside a block.
    #[test]
    fn pinned_blocks_meet_exactly() {
        let cfg = CompressConfig::default();
        let s = 1_000_000_000i64;
        let f = |t: i64, d: f64| {
            let x = t as f64 * 1e-9;
            [0.3 * (x / 5000.0).sin() + d, 0.2 * (x / 3000.0).cos() - d]
        };
        let t: Vec<i64> = (0..17_280).map(|i| i * 10 * s + 3 * s).collect();
        let tb = 86_400 * s;
        let (da, db) = (0.004, -0.004);
        let v = {
            let (a, b) = (f(tb, da), f(tb, db));
            [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]
        };
        // Inside block A, between two samples, 3 pT off the curve.
        let tm = 40_000 * s + 5 * s;
        let vm = f(tm, da).map(|x| x + 0.003);
        let run = |ts: &[i64], d: f64, pins: &[Pin]| {
            let o: Vec<[f64; 2]> = ts.iter().map(|&x| f(x, d)).collect();
            let (o1, o2): (Vec<f64>, Vec<f64>) = o.iter().map(|x| (x[0], x[1])).unzip();
            let mut c = Compressor::with_pins(&[], pins, &cfg).unwrap();
            // Two chunks, the second starting after the inner pin.
            let h = ts.partition_point(|&x| x < tm + 100 * s);
            c.push(&ts[..h], &o1[..h], &o2[..h]).unwrap();
            c.push(&ts[h..], &o1[h..], &o2[h..]).unwrap();
            let (k, _) = c.finish();
            let dev = max_deviation(&k, ts, &o1, &o2);
            assert!(dev <= cfg.tolerance_nt, "{dev} nT");
            assert!(dev > 0.9 * cfg.tolerance_nt, "{dev} nT: the budget is used");
            assert!(k.windows(2).all(|w| w[0].t < w[1].t));
            k
        };
        let n = t.partition_point(|&x| x < tb);
        let edge = Pin { t: tb, o: v };
        let a = run(&t[..n], da, &[Pin { t: tm, o: vm }, edge]);
        let b = run(&t[n..], db, &[edge]);
        assert_eq!(*a.last().unwrap(), Knot { t: tb, o: v });
        assert_eq!(b[0], Knot { t: tb, o: v });
        assert!(a.contains(&Knot { t: tm, o: vm }));
        // Bit for bit, as the CSV prints them.
        assert_eq!(
            format!("{}", a.last().unwrap().o[0]),
            format!("{}", b[0].o[0])
        );
        // Unpinned, the two blocks would not meet.
        let o: Vec<[f64; 2]> = t[n..].iter().map(|&x| f(x, db)).collect();
        let (o1, o2): (Vec<f64>, Vec<f64>) = o.iter().map(|x| (x[0], x[1])).unzip();
        let free = compress(&t[n..], &o1, &o2, &[], &cfg).unwrap();
        assert_ne!(free.knots[0].o, v);
        // A pin at a break starts the piece after it; a non-finite pin is refused.
        let c = Compressor::with_pins(&[tb], &[edge], &cfg).unwrap();
        let (k, _) = c.finish();
        assert_eq!(k, vec![Knot { t: tb, o: v }]);
        let bad = Pin {
            t: 0,
            o: [f64::NAN, 0.0],
        };
        assert_eq!(
            Compressor::with_pins(&[], &[bad], &cfg).err(),
            Some(CompressError::Pin { t: 0 })
        );
    }

    #[test]
    fn bad_inputs() {
        let c = CompressConfig::default();
        assert!(compress(&[0, 1], &[0.0], &[0.0, 0.0], &[], &c).is_err());
        assert!(matches!(
            compress(&[1, 0], &[0.0, 0.0], &[0.0, 0.0], &[], &c),
            Err(CompressError::NotSorted { .. })
        ));
        assert!(matches!(
            compress(&[1, 1], &[0.0, 1.0], &[0.0, 0.0], &[], &c),
            Err(CompressError::Infeasible { .. })
        ));
        let e = compress(&[], &[], &[], &[], &c).unwrap();
        assert!(e.knots.is_empty());
        let n = compress(&[0, 1, 2], &[f64::NAN, 1.0, 1.0], &[0.0; 3], &[], &c).unwrap();
        assert_eq!(n.skipped, 1);
        assert_eq!(max_deviation(&[], &[0], &[0.0], &[0.0]), f64::INFINITY);
    }
}
