//! Keplerian orbit of each spacecraft in GEI, its orientation per mission phase, the
//! tetrahedron, the Earth's umbra and the region of interest.
//!
//! The orbit is 1.2 × 12 RE (geocentric perigee × apogee), inclination 28° to the
//! equator, period from Kepler's third law (23.84 h). Perigee times are anchored at
//! the start of MMS orbit 479 (perigee 2016-07-01T18:07:00 UTC) for every phase and
//! start, so orbit numbers agree with the mission's. The orientation (line of apsides
//! and node) is chosen per phase from the Sun's direction 3.5 days after the start, and
//! is inertially fixed for the run, so the apogee drifts by ~1°/day in GSE.

use super::geo::{self, cross, dot, norm, rotate_vec, scale, unit, GseAxes, RE_KM, V3};
use crate::time::Tt2000;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

pub const PERIGEE_RE: f64 = 1.2;
pub const APOGEE_RE: f64 = 12.0;
pub const INCLINATION_DEG: f64 = 28.0;
/// Region of interest: fast survey at r ≥ 9 RE.
pub const ROI_RE: f64 = 9.0;
pub const ANCHOR_UTC: &str = "2016-07-01T18:07:00Z";
pub const ANCHOR_ORBIT: i64 = 479;
/// 1x: the apogee is displaced from the anti-Sun line by this fraction of the umbra
/// radius across the track at the reference apogee, so the week's eclipses vary in length.
pub const ECLIPSE_MISS_FRACTION: f64 = 0.6;
/// 1a: minimum clearance of the track from the umbra, RE.
pub const SHADOW_CLEARANCE_RE: f64 = 0.05;
/// The 1x geometry with long eclipses that move toward apogee through the run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LongEclipses {
    /// Cross-track displacement of the apogee from the anti-Sun line when they align,
    /// as a signed fraction of the umbra radius.
    pub miss_fraction: f64,
    /// The apogee points (nearly) at the anti-Sun direction this long after the
    /// reference instant (3.5 days after the start), days.
    pub apogee_after_ref_days: f64,
    /// Take the orbit normal whose track at apogee is the more inclined to the
    /// ecliptic: the shadow then moves across the track through the run, and the
    /// eclipses grow.
    pub steep: bool,
}

/// The hard-realism 1x geometry (`long_eclipses`).
/// From 2016-07-01 (mms1): a penumbral eclipse of 1.5 h, then umbrae of 1.2 h growing
/// to 3.4 h (3.8 h from first to last loss of light) on day 9, their centre moving from
/// 2.1 h before to 0.5 h after apogee (`examples/sim_eclipses.rs 0.45 3.5 1`).
pub const LONG_ECLIPSES: LongEclipses = LongEclipses {
    miss_fraction: 0.45,
    apogee_after_ref_days: 3.5,
    steep: true,
};
/// Penumbra model: the effective height of the absorbing atmosphere above RE, km.
pub const ATMOSPHERE_KM: f64 = 80.0;

/// Orbit shape and orientation shared by the four spacecraft (those of mms1).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct OrbitDesign {
    pub a_km: f64,
    pub e: f64,
    pub period_s: f64,
    /// Perigee direction and the direction of the perigee velocity, unit vectors in GEI.
    pub p_hat: V3,
    pub q_hat: V3,
    /// TT2000 of the anchor perigee (orbit `anchor_orbit`).
    pub anchor_tt2000: i64,
    pub anchor_orbit: i64,
    /// Angle between the reference apogee direction and the Sun (deg).
    pub apogee_sun_angle_deg: f64,
}

/// The small element offsets of one spacecraft (the tetrahedron).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Tetra {
    /// Time offset of the perigee, s.
    pub dt_s: f64,
    /// Rotation of the orbit about the perifocal Q axis (moves the apogee across the
    /// orbit plane), rad.
    pub rot_q_rad: f64,
    /// Eccentricity offset (radial separation at apogee a·δe).
    pub de: f64,
}

pub fn tetra(sc: u8) -> Tetra {
    let (dt_s, rot_q_rad, de) = match sc {
        1 => (0.0, 0.0, 0.0),
        2 => (25.0, 4.0e-4, 2.0e-4),
        3 => (-12.0, -3.0e-4, 5.0e-4),
        _ => (8.0, -1.0e-4, -4.0e-4),
    };
    Tetra {
        dt_s,
        rot_q_rad,
        de,
    }
}

/// The orbit of one spacecraft.
#[derive(Clone, Copy, Debug)]
pub struct Orbit {
    pub a_km: f64,
    pub e: f64,
    pub b_km: f64,
    pub n: f64,
    pub period_s: f64,
    pub p_hat: V3,
    pub q_hat: V3,
    /// TT2000 of this spacecraft's perigee of orbit `orbit0`.
    pub t_peri0: i64,
    pub orbit0: i64,
}

pub fn shape() -> (f64, f64, f64) {
    let rp = PERIGEE_RE * RE_KM;
    let ra = APOGEE_RE * RE_KM;
    let a = 0.5 * (rp + ra);
    let e = (ra - rp) / (ra + rp);
    let period = 2.0 * PI * (a * a * a / geo::MU_KM3_S2).sqrt();
    (a, e, period)
}

/// Solve Kepler's equation M = E − e sin E (Newton, Danby's start).
pub fn ecc_anomaly(m: f64, e: f64) -> f64 {
    let m = m.rem_euclid(2.0 * PI);
    let mut ea = m + 0.85 * e * m.sin().signum();
    for _ in 0..50 {
        let f = ea - e * ea.sin() - m;
        let d = f / (1.0 - e * ea.cos());
        ea -= d;
        if d.abs() < 1e-14 {
            break;
        }
    }
    ea
}

impl Orbit {
    pub fn new(design: &OrbitDesign, t: &Tetra) -> Self {
        let e = design.e + t.de;
        let a = design.a_km;
        let rot = scale(design.q_hat, t.rot_q_rad);
        let p_hat = unit(rotate_vec(design.p_hat, rot));
        let q_hat = unit(rotate_vec(design.q_hat, rot));
        Orbit {
            a_km: a,
            e,
            b_km: a * (1.0 - e * e).sqrt(),
            n: 2.0 * PI / design.period_s,
            period_s: design.period_s,
            p_hat,
            q_hat,
            t_peri0: design.anchor_tt2000 + (t.dt_s * 1e9).round() as i64,
            orbit0: design.anchor_orbit,
        }
    }

    fn since_peri0(&self, t: i64) -> f64 {
        (t - self.t_peri0) as f64 * 1e-9
    }

    /// Mean anomaly in [0, 2π).
    pub fn mean_anomaly(&self, t: i64) -> f64 {
        (self.n * self.since_peri0(t)).rem_euclid(2.0 * PI)
    }

    /// The orbit number at `t` (an orbit starts at its perigee).
    pub fn orbit_number(&self, t: i64) -> i64 {
        self.orbit0 + (self.since_peri0(t) / self.period_s).floor() as i64
    }

    /// TT2000 of the perigee that starts orbit `k`.
    pub fn perigee_time(&self, k: i64) -> i64 {
        self.t_peri0 + ((k - self.orbit0) as f64 * self.period_s * 1e9).round() as i64
    }

    /// TT2000 at which the mean anomaly of orbit `k` equals `m`.
    pub fn time_of_mean_anomaly(&self, k: i64, m: f64) -> i64 {
        self.perigee_time(k) + (m / self.n * 1e9).round() as i64
    }

    /// Position in GEI, km.
    pub fn pos_gei(&self, t: i64) -> V3 {
        let ea = ecc_anomaly(self.mean_anomaly(t), self.e);
        let (s, c) = ea.sin_cos();
        let u = self.a_km * (c - self.e);
        let v = self.b_km * s;
        [
            u * self.p_hat[0] + v * self.q_hat[0],
            u * self.p_hat[1] + v * self.q_hat[1],
            u * self.p_hat[2] + v * self.q_hat[2],
        ]
    }

    /// Position in GSE, km.
    pub fn pos_gse(&self, t: i64) -> V3 {
        GseAxes::at(geo::d_tt(t)).to_gse(self.pos_gei(t))
    }

    /// ROI intervals [entry, exit) of r ≥ `ROI_RE` overlapping [from, to).
    pub fn roi(&self, from: i64, to: i64) -> Vec<(i64, i64)> {
        let cos_e = (1.0 - ROI_RE * RE_KM / self.a_km) / self.e;
        let ea = cos_e.clamp(-1.0, 1.0).acos();
        let m_in = ea - self.e * ea.sin();
        let m_out = 2.0 * PI - m_in;
        let mut out = Vec::new();
        for k in self.orbit_number(from) - 1..=self.orbit_number(to) + 1 {
            let a = self.time_of_mean_anomaly(k, m_in);
            let b = self.time_of_mean_anomaly(k, m_out);
            if b > from && a < to {
                out.push((a, b));
            }
        }
        out
    }
}

/// Depth inside the umbra (RE, positive inside): the conical umbra behind the Earth,
/// radius 1 RE − |x| tan f, tan f = (R_sun − RE)/1 AU. Negative outside or sunward.
pub fn umbra_depth(pos_gse_km: V3) -> f64 {
    let x = pos_gse_km[0] / RE_KM;
    if x >= 0.0 {
        return -1.0;
    }
    let tanf = (geo::R_SUN_KM - RE_KM) / geo::AU_KM;
    let rho = (pos_gse_km[1] * pos_gse_km[1] + pos_gse_km[2] * pos_gse_km[2]).sqrt() / RE_KM;
    1.0 - x.abs() * tanf - rho
}

/// Earth–Sun distance at TT2000 t, km (the Sun's mean anomaly of `geo`).
pub fn sun_distance_km(t: i64) -> f64 {
    let m = (357.528 + 0.985_600_3 * geo::d_tt(t)).to_radians();
    geo::AU_KM * (1.000_14 - 0.016_71 * m.cos() - 0.000_14 * (2.0 * m).cos())
}

/// The conical shadow of the Earth and its atmosphere (radius RE + `ATMOSPHERE_KM`)
/// at a GSE position, TT2000 t: (penumbra margin, umbra margin, illuminated fraction).
/// The margins are angles (rad) between the apparent centres of the solar and the
/// terrestrial disc minus the sum (penumbra) or the difference (umbra) of their
/// apparent radii: negative inside. ν is the visible fraction of the solar disc.
pub fn shadow(pos_gse_km: V3, t: i64) -> (f64, f64, f64) {
    let to_sun = geo::sub([sun_distance_km(t), 0.0, 0.0], pos_gse_km);
    let (ds, dr) = (norm(to_sun), norm(pos_gse_km));
    let occ = RE_KM + ATMOSPHERE_KM;
    if dr <= occ {
        return (-1.0, -1.0, 0.0);
    }
    let rs = (geo::R_SUN_KM / ds).asin();
    let re = (occ / dr).asin();
    // Angle between the directions to the Sun and to the Earth's centre.
    let sep = geo::norm(cross(to_sun, pos_gse_km)).atan2(-dot(to_sun, pos_gse_km));
    let (pen, umb) = (sep - (rs + re), sep - (re - rs));
    let nu = if pen >= 0.0 {
        1.0
    } else if umb <= 0.0 {
        0.0
    } else {
        // Area of the lens where the two discs overlap (circle–circle intersection).
        let d1 = (sep * sep + rs * rs - re * re) / (2.0 * sep);
        let d2 = sep - d1;
        let seg = |r: f64, d: f64| {
            r * r * (d / r).clamp(-1.0, 1.0).acos() - d * (r * r - d * d).max(0.0).sqrt()
        };
        (1.0 - (seg(rs, d1) + seg(re, d2)) / (PI * rs * rs)).clamp(0.0, 1.0)
    };
    (pen, umb, nu)
}

/// A passage through the Earth's shadow (penumbra model): first loss of light to full
/// light, and the umbra inside it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadowPass {
    pub start: i64,
    pub end: i64,
    pub umbra: Option<(i64, i64)>,
}

/// Shadow passages overlapping [from, to) with the penumbra model, edges by bisection
/// to 1 ms on a 20-s scan (cut at `from` and `to`).
pub fn shadow_passes(orbit: &Orbit, from: i64, to: i64) -> Vec<ShadowPass> {
    const STEP: i64 = 20_000_000_000;
    let at = |t: i64| shadow(orbit.pos_gse(t), t);
    let edge = |mut a: i64, mut b: i64, umbra: bool| {
        let f = |t: i64| {
            let s = at(t);
            if umbra {
                s.1 < 0.0
            } else {
                s.0 < 0.0
            }
        };
        let sa = f(a);
        while b - a > 1_000_000 {
            let m = a + (b - a) / 2;
            if f(m) == sa {
                a = m;
            } else {
                b = m;
            }
        }
        b
    };
    let mut out = Vec::new();
    let s0 = at(from);
    let (mut in_pen, mut in_umb) = (s0.0 < 0.0, s0.1 < 0.0);
    let mut cur = in_pen.then_some(ShadowPass {
        start: from,
        end: from,
        umbra: None,
    });
    let mut umb_start = in_umb.then_some(from);
    let mut t = from;
    while t < to {
        let t2 = (t + STEP).min(to);
        let s = at(t2);
        let (pen, umb) = (s.0 < 0.0, s.1 < 0.0);
        if umb != in_umb {
            let e = edge(t, t2, true);
            if umb {
                umb_start = Some(e);
            } else if let (Some(a), Some(c)) = (umb_start.take(), cur.as_mut()) {
                c.umbra = Some((a, e));
            }
            in_umb = umb;
        }
        if pen != in_pen {
            let e = edge(t, t2, false);
            if pen {
                cur = Some(ShadowPass {
                    start: e,
                    end: e,
                    umbra: None,
                });
            } else if let Some(mut c) = cur.take() {
                c.end = e;
                out.push(c);
            }
            in_pen = pen;
        }
        t = t2;
    }
    if let Some(mut c) = cur {
        c.end = to;
        if let Some(a) = umb_start {
            c.umbra = Some((a, to));
        }
        out.push(c);
    }
    out
}

/// Eclipse (umbra) intervals [start, end) overlapping [from, to), edges found by
/// bisection to 1 ms. An interval cut by `from` or `to` starts or ends there.
pub fn eclipses(orbit: &Orbit, from: i64, to: i64) -> Vec<(i64, i64)> {
    const STEP: i64 = 20_000_000_000;
    let depth = |t: i64| umbra_depth(orbit.pos_gse(t));
    let edge = |mut a: i64, mut b: i64| {
        // depth(a) and depth(b) differ in sign.
        let sa = depth(a) > 0.0;
        while b - a > 1_000_000 {
            let m = a + (b - a) / 2;
            if (depth(m) > 0.0) == sa {
                a = m;
            } else {
                b = m;
            }
        }
        b
    };
    let mut out = Vec::new();
    let mut t = from;
    let mut inside = depth(t) > 0.0;
    let mut start = if inside { Some(from) } else { None };
    while t < to {
        let t2 = (t + STEP).min(to);
        let now = depth(t2) > 0.0;
        if now != inside {
            let e = edge(t, t2);
            if now {
                start = Some(e);
            } else if let Some(s) = start.take() {
                out.push((s, e));
            }
            inside = now;
        }
        t = t2;
    }
    if let Some(s) = start {
        out.push((s, to));
    }
    out
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orientation {
    /// Apogee on the dayside, as close to the Sun as the umbra allows.
    Dayside,
    /// Apogee near the anti-Sun line so that the track crosses the umbra.
    Nightside,
}

/// The orbit normal for an apogee direction `u` with inclination `INCLINATION_DEG`:
/// one of the two prograde solutions (`sign` ±1), or None when |dec u| > i.
fn normal_for(u: V3, sign: f64) -> Option<V3> {
    let z = [0.0, 0.0, 1.0];
    let cos_dec = (1.0 - u[2] * u[2]).sqrt();
    let cos_i = INCLINATION_DEG.to_radians().cos();
    if cos_dec < 1e-9 || cos_i > cos_dec {
        return None;
    }
    let p = unit(geo::sub(z, scale(u, u[2])));
    let q = cross(u, p);
    let cb = cos_i / cos_dec;
    let sb = (1.0 - cb * cb).max(0.0).sqrt();
    Some(unit(geo::add(scale(p, cb), scale(q, sign * sb))))
}

fn design_from(u: V3, h: V3, a: f64, e: f64, period: f64, anchor: i64, sun: V3) -> OrbitDesign {
    let p_hat = scale(u, -1.0);
    let q_hat = unit(cross(h, p_hat));
    OrbitDesign {
        a_km: a,
        e,
        period_s: period,
        p_hat,
        q_hat,
        anchor_tt2000: anchor,
        anchor_orbit: ANCHOR_ORBIT,
        apogee_sun_angle_deg: dot(u, sun).clamp(-1.0, 1.0).acos().to_degrees(),
    }
}

/// Choose the orbit orientation for a phase. `t_ref` is the reference instant (3.5 days
/// after the start); `horizon` the span the dayside orbit must keep out of the umbra.
pub fn design(orientation: Orientation, t_ref: i64, horizon: (i64, i64)) -> Option<OrbitDesign> {
    design_with(orientation, t_ref, horizon, None)
}

/// As [`design`]; with `long` the nightside apogee points at the anti-Sun direction
/// `apogee_after_ref_days` after `t_ref`, displaced across the track by
/// `miss_fraction` umbra radii: the eclipses then grow toward ~3.5 h and move toward
/// apogee through the run.
pub fn design_with(
    orientation: Orientation,
    t_ref: i64,
    horizon: (i64, i64),
    long: Option<LongEclipses>,
) -> Option<OrbitDesign> {
    let (a, e, period) = shape();
    let anchor = Tt2000::parse_utc(ANCHOR_UTC).ok()?.0;
    // Apogee time nearest t_ref.
    let half = period * 0.5e9;
    let k = (((t_ref - anchor) as f64 - half) / (period * 1e9)).round();
    let t_apo = anchor + (k * period * 1e9 + half).round() as i64;
    let axes = GseAxes::at(geo::d_tt(t_apo));
    let sun = axes.x;
    match orientation {
        Orientation::Nightside => {
            let (axes, miss_fraction, steep) = match long {
                Some(l) => {
                    let shift = (l.apogee_after_ref_days * geo::DAY_S * 1e9) as i64;
                    (
                        GseAxes::at(geo::d_tt(t_apo + shift)),
                        l.miss_fraction,
                        l.steep,
                    )
                }
                None => (axes, ECLIPSE_MISS_FRACTION, false),
            };
            let sun = axes.x;
            let u0 = scale(sun, -1.0);
            // Of the two solutions take the one whose track at apogee runs closest to
            // the ecliptic: the shadow then drifts slowly across it (a long season).
            let tangent = unit(cross(axes.z, u0));
            let mut best: Option<(f64, f64)> = None;
            for sign in [1.0, -1.0] {
                if let Some(h) = normal_for(u0, sign) {
                    let track = cross(h, u0);
                    let mut par = dot(unit(track), tangent).abs();
                    if steep {
                        par = -par;
                    }
                    if best.is_none_or(|(p, _)| par > p) {
                        best = Some((par, sign));
                    }
                }
            }
            let (_, sign) = best?;
            let h0 = normal_for(u0, sign)?;
            let miss = miss_fraction * (1.0 - APOGEE_RE * (geo::R_SUN_KM - RE_KM) / geo::AU_KM);
            let th = (miss / APOGEE_RE).asin();
            let u = unit(geo::add(scale(u0, th.cos()), scale(h0, th.sin())));
            let h = normal_for(u, sign)?;
            Some(design_from(u, h, a, e, period, anchor, sun))
        }
        Orientation::Dayside => {
            // Precompute the track geometry (independent of the orientation) over the
            // horizon, nearest-to-Earth samples first so failures show early.
            let step = 60_000_000_000i64;
            let n = ((horizon.1 - horizon.0) / step).max(1);
            let nn = 2.0 * PI / period;
            let b = a * (1.0 - e * e).sqrt();
            let mut pts: Vec<(f64, f64, f64, GseAxes)> = (0..=n)
                .map(|i| {
                    let t = horizon.0 + i * step;
                    let m = (nn * (t - anchor) as f64 * 1e-9).rem_euclid(2.0 * PI);
                    let ea = ecc_anomaly(m, e);
                    let r = a * (1.0 - e * ea.cos());
                    (
                        r,
                        a * (ea.cos() - e),
                        b * ea.sin(),
                        GseAxes::at(geo::d_tt(t)),
                    )
                })
                .collect();
            pts.sort_by(|x, y| x.0.total_cmp(&y.0));
            let e1 = unit(cross(axes.z, sun));
            let e2 = cross(sun, e1);
            for gamma_deg in 30..=90 {
                let g = (gamma_deg as f64).to_radians();
                for chi_step in 0..72 {
                    let chi = (chi_step as f64 * 5.0).to_radians();
                    let side = geo::add(scale(e1, chi.cos()), scale(e2, chi.sin()));
                    let u = unit(geo::add(scale(sun, g.cos()), scale(side, g.sin())));
                    for sign in [1.0, -1.0] {
                        let Some(h) = normal_for(u, sign) else {
                            continue;
                        };
                        let p = scale(u, -1.0);
                        let q = unit(cross(h, p));
                        let clear = pts.iter().all(|(_, cu, sv, ax)| {
                            let pos = geo::add(scale(p, *cu), scale(q, *sv));
                            umbra_depth(ax.to_gse(pos)) < -SHADOW_CLEARANCE_RE
                        });
                        if clear {
                            return Some(design_from(u, h, a, e, period, anchor, sun));
                        }
                    }
                }
            }
            None
        }
    }
}

/// Distance between two positions, km.
pub fn separation(a: V3, b: V3) -> f64 {
    norm(geo::sub(a, b))
}
