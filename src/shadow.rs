//! Earth's shadow on the spacecraft from the ephemeris: umbra and penumbra of a
//! conical shadow cast by the Earth and its atmosphere (docs/temperature-model.md §1a).
//!
//! In GSE the Sun lies on +X at the Earth–Sun distance R(t). Seen from the spacecraft
//! at r, the Sun's disc has the apparent radius a = asin(R_sun/|s − r|) (s = R x̂),
//! the Earth's (with its atmosphere) b = asin(R_occ/|r|), and their centres are c
//! apart, cos c = −r·(s − r)/(|r||s − r|). The illuminated fraction ν is 1 for
//! c ≥ a + b (sunlight), 0 for c ≤ b − a (umbra), and in between 1 − overlap/(π a²)
//! with the overlap of the two discs (Montenbruck & Gill 2000, §3.4.2).
//!
//! Edges are the zero crossings of c − (a + b) (penumbra) and c − (b − a) (umbra) along
//! the state vectors, the position interpolated linearly between them, refined by
//! bisection to 1 ms. Pure science: slices in, structs out, no I/O.

use serde::{Deserialize, Serialize};

const NS: f64 = 1e9;

/// Shadow geometry constants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ShadowConfig {
    /// Equatorial radius of the Earth, km (WGS-84, 6378.137).
    pub earth_radius_km: f64,
    /// Height added to the Earth for the refracting and absorbing atmosphere, km
    /// (default 75: Danjon's enlargement of the shadow by 1/85 of the radius).
    pub atmosphere_km: f64,
    /// Radius of the solar photosphere, km (IAU 2015 nominal, 695 700).
    pub sun_radius_km: f64,
    /// State vectors further apart than this are not interpolated, s (default 1800).
    pub max_gap_s: f64,
    /// Spacing of the illuminated-fraction profile inside the penumbra, s (default 5).
    pub profile_step_s: f64,
}

impl Default for ShadowConfig {
    fn default() -> Self {
        ShadowConfig {
            earth_radius_km: 6378.137,
            atmosphere_km: 75.0,
            sun_radius_km: 695_700.0,
            max_gap_s: 1800.0,
            profile_step_s: 5.0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ShadowError {
    #[error("ephemeris: {times} state times but {positions} positions")]
    Length { times: usize, positions: usize },
    #[error("ephemeris: state times not increasing at index {index}")]
    NotSorted { index: usize },
    #[error("invalid shadow configuration: {0}")]
    Config(String),
}

/// One passage through the Earth's shadow.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Eclipse {
    /// First loss of sunlight (penumbra entry), TT2000 ns.
    pub start: i64,
    /// Full sunlight again (penumbra exit), TT2000 ns.
    pub end: i64,
    /// Umbra [entry, exit), TT2000 ns; None for a penumbral eclipse.
    pub umbra: Option<(i64, i64)>,
    /// Least illuminated fraction (0 with an umbra).
    pub min_illumination: f64,
    /// Illuminated fraction (t, ν) through the penumbra, sorted, from `start` (ν = 1)
    /// to `end` (ν = 1); inside the umbra ν = 0 between its two points.
    pub profile: Vec<(i64, f64)>,
    /// Whether an ephemeris gap or the ends of the ephemeris cut the eclipse (its
    /// edges there are where the data end, not the shadow's).
    pub truncated: bool,
}

impl Eclipse {
    /// Seconds from first to last loss of light.
    pub fn duration_s(&self) -> f64 {
        (self.end - self.start) as f64 / NS
    }
    /// Seconds in the umbra.
    pub fn umbra_s(&self) -> f64 {
        self.umbra.map_or(0.0, |(a, b)| (b - a) as f64 / NS)
    }
    /// Seconds in the penumbra (both sides).
    pub fn penumbra_s(&self) -> f64 {
        self.duration_s() - self.umbra_s()
    }
    /// Illuminated fraction at t (1 outside the eclipse).
    pub fn illumination(&self, t: i64) -> f64 {
        if t <= self.start || t >= self.end {
            return 1.0;
        }
        if let Some((a, b)) = self.umbra {
            if t >= a && t <= b {
                return 0.0;
            }
        }
        let p = &self.profile;
        let k = p.partition_point(|x| x.0 <= t);
        if k == 0 || k >= p.len() {
            return 1.0;
        }
        let (t0, v0) = p[k - 1];
        let (t1, v1) = p[k];
        if t1 == t0 {
            return v1;
        }
        v0 + (v1 - v0) * (t - t0) as f64 / (t1 - t0) as f64
    }
    /// The time the illuminated fraction first falls to one half (the mid-penumbra on
    /// the way in), or `start` for an eclipse that never gets that dark.
    pub fn half_light_entry(&self) -> i64 {
        half_crossing(self.profile.iter().copied()).unwrap_or(self.start)
    }
    /// The time it last rises through one half (mid-penumbra on the way out).
    pub fn half_light_exit(&self) -> i64 {
        half_crossing(self.profile.iter().rev().copied()).unwrap_or(self.end)
    }
}

fn half_crossing(mut it: impl Iterator<Item = (i64, f64)>) -> Option<i64> {
    let mut prev = it.next()?;
    for p in it {
        if (prev.1 - 0.5) * (p.1 - 0.5) <= 0.0 && prev.1 != p.1 {
            let f = (prev.1 - 0.5) / (prev.1 - p.1);
            return Some(prev.0 + ((p.0 - prev.0) as f64 * f).round() as i64);
        }
        prev = p;
    }
    None
}

/// Earth–Sun distance, km, at TT2000 `t` (Astronomical Almanac low-precision formula).
pub fn sun_distance_km(t: i64) -> f64 {
    let d = t as f64 / NS / 86_400.0;
    let g = (357.529 + 0.985_600_28 * d).to_radians();
    (1.000_14 - 0.016_71 * g.cos() - 0.000_14 * (2.0 * g).cos()) * 149_597_870.7
}

/// The two shadow functions at a GSE position: (c − (a + b), c − (b − a)) in rad
/// (negative inside the penumbra-or-umbra and inside the umbra) and ν.
fn geometry(r: [f64; 3], sun_km: f64, cfg: &ShadowConfig) -> (f64, f64, f64) {
    let s = [sun_km - r[0], -r[1], -r[2]];
    let ds = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    let dr = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let occ = cfg.earth_radius_km + cfg.atmosphere_km;
    if dr <= occ {
        // Inside the occulting sphere (below the atmosphere's top): call it dark.
        return (-1.0, -1.0, 0.0);
    }
    let a = (cfg.sun_radius_km / ds).asin();
    let b = (occ / dr).asin();
    let cosc = -(r[0] * s[0] + r[1] * s[1] + r[2] * s[2]) / (dr * ds);
    let c = cosc.clamp(-1.0, 1.0).acos();
    let nu = if c >= a + b {
        1.0
    } else if c <= b - a {
        0.0
    } else if c <= a - b {
        // The Earth inside the solar disc (not reached beyond ~1.4 million km).
        1.0 - (b * b) / (a * a)
    } else {
        let x = (c * c + a * a - b * b) / (2.0 * c);
        let y = (a * a - x * x).max(0.0).sqrt();
        let area = a * a * (x / a).clamp(-1.0, 1.0).acos()
            + b * b * ((c - x) / b).clamp(-1.0, 1.0).acos()
            - c * y;
        (1.0 - area / (std::f64::consts::PI * a * a)).clamp(0.0, 1.0)
    };
    (c - (a + b), c - (b - a), nu)
}

/// The ephemeris as a function of time (linear interpolation of the state vectors).
struct Track<'a> {
    t: &'a [i64],
    pos: &'a [[f64; 3]],
}

impl Track<'_> {
    /// Position at t inside the step [t[i], t[i + 1]].
    fn at(&self, i: usize, t: i64) -> [f64; 3] {
        let (t0, t1) = (self.t[i], self.t[i + 1]);
        let f = (t - t0) as f64 / (t1 - t0) as f64;
        let (p, q) = (self.pos[i], self.pos[i + 1]);
        [
            p[0] + f * (q[0] - p[0]),
            p[1] + f * (q[1] - p[1]),
            p[2] + f * (q[2] - p[2]),
        ]
    }
    fn geom(&self, i: usize, t: i64, cfg: &ShadowConfig) -> (f64, f64, f64) {
        geometry(self.at(i, t), sun_distance_km(t), cfg)
    }
}

/// Every eclipse along the ephemeris `(state_t, pos_gse)` (TT2000 ns, GSE km), in time
/// order. Non-finite positions are dropped; a stretch between states more than
/// `max_gap_s` apart is not interpolated (an eclipse cut by it is `truncated`).
pub fn eclipses(
    state_t: &[i64],
    pos_gse: &[[f64; 3]],
    cfg: &ShadowConfig,
) -> Result<Vec<Eclipse>, ShadowError> {
    if state_t.len() != pos_gse.len() {
        return Err(ShadowError::Length {
            times: state_t.len(),
            positions: pos_gse.len(),
        });
    }
    if let Some(i) = state_t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(ShadowError::NotSorted { index: i + 1 });
    }
    let ok = |v: f64| v.is_finite() && v > 0.0;
    let atmosphere_ok = cfg.atmosphere_km.is_finite() && cfg.atmosphere_km >= 0.0;
    let all_ok = ok(cfg.earth_radius_km)
        && ok(cfg.sun_radius_km)
        && ok(cfg.max_gap_s)
        && atmosphere_ok
        && ok(cfg.profile_step_s);
    if !all_ok {
        return Err(ShadowError::Config(
            "radii, max_gap_s and profile_step_s must be > 0, atmosphere_km ≥ 0".into(),
        ));
    }
    let (t, pos): (Vec<i64>, Vec<[f64; 3]>) = state_t
        .iter()
        .zip(pos_gse)
        .filter(|(_, p)| p.iter().all(|v| v.is_finite()))
        .map(|(&t, &p)| (t, p))
        .unzip();
    let track = Track { t: &t, pos: &pos };
    let max_gap = (cfg.max_gap_s * NS) as i64;
    let step = (cfg.profile_step_s * NS) as i64;
    // Root of component `k` of the geometry in [a, b] of step i (signs differ).
    let root = |i: usize, mut a: i64, mut b: i64, k: usize| {
        let f = |x: i64| {
            let g = track.geom(i, x, cfg);
            if k == 0 {
                g.0
            } else {
                g.1
            }
        };
        let sa = f(a) < 0.0;
        while b - a > 1_000_000 {
            let m = a + (b - a) / 2;
            if (f(m) < 0.0) == sa {
                a = m;
            } else {
                b = m;
            }
        }
        a + (b - a) / 2
    };
    let mut out = Vec::new();
    // The eclipse being built: start, umbra start, umbra intervals, truncated.
    struct Open {
        start: i64,
        umbra_start: Option<i64>,
        umbra: Option<(i64, i64)>,
        truncated: bool,
        steps: Vec<usize>,
    }
    let mut open: Option<Open> = None;
    let finish = |o: Open, end: i64, truncated: bool, out: &mut Vec<Eclipse>| {
        let umbra = o.umbra.or(o.umbra_start.map(|a| (a, end)));
        // Profile: every `step` through the penumbra (and the umbra edges).
        let mut prof: Vec<(i64, f64)> = vec![(o.start, if o.truncated { f64::NAN } else { 1.0 })];
        let mut min_nu: f64 = 1.0;
        for &i in &o.steps {
            let (a, b) = (t[i].max(o.start), t[i + 1].min(end));
            let mut x = a - a.rem_euclid(step) + step;
            while x < b {
                let in_umbra = umbra.is_some_and(|(u0, u1)| x > u0 && x < u1);
                if !in_umbra {
                    let nu = track.geom(i, x, cfg).2;
                    min_nu = min_nu.min(nu);
                    prof.push((x, nu));
                }
                x += step;
            }
        }
        if let Some((u0, u1)) = umbra {
            prof.push((u0, 0.0));
            prof.push((u1, 0.0));
            min_nu = 0.0;
        }
        prof.push((end, if truncated { f64::NAN } else { 1.0 }));
        prof.sort_by_key(|p| p.0);
        prof.dedup_by_key(|p| p.0);
        for p in prof.iter_mut() {
            if p.1.is_nan() {
                p.1 = 1.0;
            }
        }
        out.push(Eclipse {
            start: o.start,
            end,
            umbra,
            min_illumination: min_nu,
            profile: prof,
            truncated: o.truncated || truncated,
        });
    };
    for i in 0..t.len().saturating_sub(1) {
        let (t0, t1) = (t[i], t[i + 1]);
        if t1 - t0 > max_gap {
            if let Some(o) = open.take() {
                finish(o, t0, true, &mut out);
            }
            continue;
        }
        let g0 = track.geom(i, t0, cfg);
        let g1 = track.geom(i, t1, cfg);
        if (i == 0 || t0 - t[i - 1] > max_gap) && g0.0 < 0.0 {
            open = Some(Open {
                start: t0,
                umbra_start: (g0.1 < 0.0).then_some(t0),
                umbra: None,
                truncated: true,
                steps: Vec::new(),
            });
        }
        // Events inside the step, in time order.
        let mut ev: Vec<(i64, u8)> = Vec::new(); // 0 pen in, 1 umb in, 2 umb out, 3 pen out
        if (g0.0 < 0.0) != (g1.0 < 0.0) {
            ev.push((root(i, t0, t1, 0), if g1.0 < 0.0 { 0 } else { 3 }));
        }
        if (g0.1 < 0.0) != (g1.1 < 0.0) {
            ev.push((root(i, t0, t1, 1), if g1.1 < 0.0 { 1 } else { 2 }));
        }
        ev.sort();
        if let Some(o) = open.as_mut() {
            o.steps.push(i);
        }
        for (x, kind) in ev {
            match kind {
                0 => {
                    open = Some(Open {
                        start: x,
                        umbra_start: None,
                        umbra: None,
                        truncated: false,
                        steps: vec![i],
                    })
                }
                1 => {
                    if let Some(o) = open.as_mut() {
                        o.umbra_start = Some(x);
                    }
                }
                2 => {
                    if let Some(o) = open.as_mut() {
                        let a = o.umbra_start.take().unwrap_or(o.start);
                        o.umbra = Some((a, x));
                    }
                }
                _ => {
                    if let Some(o) = open.take() {
                        finish(o, x, false, &mut out);
                    }
                }
            }
        }
    }
    if let (Some(o), Some(&last)) = (open.take(), t.last()) {
        finish(o, last, true, &mut out);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight pass behind the Earth at 12 RE along −X, offset `y` km from the
    /// axis, at `v` km/s along +Y.
    fn pass(y0: f64, v: f64) -> (Vec<i64>, Vec<[f64; 3]>) {
        let t: Vec<i64> = (0..1200)
            .map(|k| 600_000_000_000_000 + k * 30_000_000_000)
            .collect();
        let p = t
            .iter()
            .map(|&x| {
                let s = (x - t[600]) as f64 / NS;
                [-76_454.0, y0 + v * s, 0.0]
            })
            .collect();
        (t, p)
    }

    #[test]
    fn central_pass_has_symmetric_penumbrae() {
        let cfg = ShadowConfig::default();
        let (t, p) = pass(0.0, 1.0);
        let e = eclipses(&t, &p, &cfg).unwrap();
        assert_eq!(e.len(), 1);
        let e = &e[0];
        let (u0, u1) = e.umbra.unwrap();
        // Umbra half-width at x = −76 454 km: R_occ − |x| (R_sun − R_occ)/R_sun-distance.
        let d = sun_distance_km(t[600]);
        let occ = cfg.earth_radius_km + cfg.atmosphere_km;
        let half = occ - 76_454.0 * (cfg.sun_radius_km - occ) / d;
        let got = (u1 - u0) as f64 / NS / 2.0;
        assert!(
            (got - half).abs() < 2.0,
            "umbra half-width {got} s vs {half}"
        );
        let pen_in = (u0 - e.start) as f64 / NS;
        let pen_out = (e.end - u1) as f64 / NS;
        assert!((pen_in - pen_out).abs() < 0.01, "{pen_in} {pen_out}");
        // Penumbra width ≈ 2 |x| tan(a) at this distance.
        let w = 2.0 * 76_454.0 * cfg.sun_radius_km / d;
        assert!((pen_in - w).abs() < 0.02 * w, "penumbra {pen_in} s vs {w}");
        assert!((e.illumination((e.start + u0) / 2) - 0.5).abs() < 0.1);
        assert_eq!(e.illumination(t[600]), 0.0);
        assert_eq!(e.illumination(t[0]), 1.0);
        let h = e.half_light_entry();
        assert!(h > e.start && h < u0);
        assert!(!e.truncated);
    }

    #[test]
    fn grazing_pass_is_penumbral_and_sunward_is_lit() {
        let cfg = ShadowConfig::default();
        let (t, p) = pass(0.0, 1.0);
        let e = eclipses(&t, &p, &cfg).unwrap();
        let (t2, mut p2) = pass(0.0, 0.0);
        // Offset across the track by the umbra radius + 100 km: penumbra only.
        let (u0, u1) = e[0].umbra.unwrap();
        let half = (u1 - u0) as f64 / NS / 2.0;
        for q in p2.iter_mut() {
            q[2] = half + 100.0;
        }
        for (k, q) in p2.iter_mut().enumerate() {
            q[1] = (k as f64 - 600.0) * 30.0;
        }
        let g = eclipses(&t2, &p2, &cfg).unwrap();
        assert_eq!(g.len(), 1);
        assert!(g[0].umbra.is_none() && g[0].min_illumination > 0.0);
        assert!(g[0].min_illumination < 0.5, "{}", g[0].min_illumination);
        let lit: Vec<[f64; 3]> = p2.iter().map(|q| [-q[0], q[1], 0.0]).collect();
        assert!(eclipses(&t2, &lit, &cfg).unwrap().is_empty());
    }

    #[test]
    fn gaps_truncate_and_bad_input_errs() {
        let cfg = ShadowConfig::default();
        let (mut t, p) = pass(0.0, 1.0);
        // Remove the states around the eclipse entry: the eclipse starts at the gap.
        for x in t.iter_mut().skip(560) {
            *x += 4_000_000_000_000;
        }
        let e = eclipses(&t, &p, &cfg).unwrap();
        assert!(e.iter().any(|e| e.truncated));
        assert!(matches!(
            eclipses(&t[..3], &p[..2], &cfg),
            Err(ShadowError::Length { .. })
        ));
        assert!(matches!(
            eclipses(&[2, 1], &p[..2], &cfg),
            Err(ShadowError::NotSorted { index: 1 })
        ));
    }
}
