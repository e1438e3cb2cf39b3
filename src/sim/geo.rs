//! Astronomy and frames for the simulator: the Sun's ecliptic longitude, GEI → GSE,
//! GMST, the IGRF dipole axis and the GSM axes (Hapgood 1992 conventions).
//!
//! All vectors are `[f64; 3]`; "GEI" is the geocentric equatorial inertial frame
//! (mean equator and equinox of date, precession ignored).

pub type V3 = [f64; 3];

/// Earth radius used for RE throughout (also the IGRF reference radius), km.
pub const RE_KM: f64 = 6371.2;
/// Earth's gravitational parameter GM, km³/s².
pub const MU_KM3_S2: f64 = 398_600.441_8;
pub const DAY_S: f64 = 86_400.0;
/// Solar radius and 1 AU, km (umbra cone).
pub const R_SUN_KM: f64 = 696_000.0;
pub const AU_KM: f64 = 149_597_870.7;

pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn unit(a: V3) -> V3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        a
    }
}
/// Rotate `v` about the unit axis `k` by `angle` (Rodrigues).
pub fn rotate(v: V3, k: V3, angle: f64) -> V3 {
    let (s, c) = angle.sin_cos();
    let kxv = cross(k, v);
    let kv = dot(k, v);
    [
        v[0] * c + kxv[0] * s + k[0] * kv * (1.0 - c),
        v[1] * c + kxv[1] * s + k[1] * kv * (1.0 - c),
        v[2] * c + kxv[2] * s + k[2] * kv * (1.0 - c),
    ]
}
/// Rotate by a rotation vector (axis × angle, rad).
pub fn rotate_vec(v: V3, w: V3) -> V3 {
    let a = norm(w);
    if a == 0.0 {
        v
    } else {
        rotate(v, scale(w, 1.0 / a), a)
    }
}

/// Days since J2000.0 (2000-01-01T12:00:00 TT) of a TT2000 instant: TT2000 counts
/// from exactly that epoch.
pub fn d_tt(tt2000_ns: i64) -> f64 {
    tt2000_ns as f64 * 1e-9 / DAY_S
}

/// The Sun's apparent ecliptic longitude λ and the obliquity ε (rad), low-precision
/// formulae of the Astronomical Almanac as in Hapgood (1992), accurate to ~0.01°.
pub fn sun_lon_obl(d: f64) -> (f64, f64) {
    let m = (357.528 + 0.985_600_3 * d).to_radians();
    let l = 280.460 + 0.985_647_4 * d;
    let lam = (l + 1.915 * m.sin() + 0.020 * (2.0 * m).sin()).to_radians();
    let eps = (23.439 - 0.000_000_4 * d).to_radians();
    (lam, eps)
}

/// An ecliptic-inertial vector in GEI (rotation about X by ε).
pub fn ecl_to_gei(v: V3, eps: f64) -> V3 {
    let (s, c) = eps.sin_cos();
    [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]]
}

/// The GSE axes expressed in GEI: X to the Sun, Z the ecliptic north pole, Y = Z × X.
#[derive(Clone, Copy, Debug)]
pub struct GseAxes {
    pub x: V3,
    pub y: V3,
    pub z: V3,
    /// Sun's ecliptic longitude λ, rad.
    pub lambda: f64,
    pub eps: f64,
}

impl GseAxes {
    pub fn at(d: f64) -> Self {
        let (lambda, eps) = sun_lon_obl(d);
        let x = ecl_to_gei([lambda.cos(), lambda.sin(), 0.0], eps);
        let z = ecl_to_gei([0.0, 0.0, 1.0], eps);
        let y = cross(z, x);
        GseAxes {
            x,
            y,
            z,
            lambda,
            eps,
        }
    }
    pub fn to_gse(&self, v: V3) -> V3 {
        [dot(v, self.x), dot(v, self.y), dot(v, self.z)]
    }
    pub fn from_gse(&self, v: V3) -> V3 {
        add(
            add(scale(self.x, v[0]), scale(self.y, v[1])),
            scale(self.z, v[2]),
        )
    }
}

/// Greenwich mean sidereal time (rad) from days since J2000.0 UT (Meeus 1998, eq. 12.4).
pub fn gmst(d_ut: f64) -> f64 {
    (280.460_618_37 + 360.985_647_366_29 * d_ut)
        .rem_euclid(360.0)
        .to_radians()
}

/// Degree-1 Gauss coefficients (g10, g11, h11) in nT: DGRF 2010, DGRF 2015 and
/// IGRF 2020 of IGRF-13 (Alken et al. 2021), with the 2020–2025 secular variation.
const IGRF_DIPOLE: [(f64, [f64; 3]); 3] = [
    (2010.0, [-29_496.57, -1_586.42, 4_944.26]),
    (2015.0, [-29_441.46, -1_501.77, 4_795.99]),
    (2020.0, [-29_404.8, -1_450.9, 4_652.5]),
];
const IGRF_SV_2020: [f64; 3] = [5.7, 7.4, -25.9];

/// (g10, g11, h11) at a decimal year: linear between the models, linear secular
/// variation outside (before 2010 the 2010–2015 slope).
pub fn dipole_coeffs(year: f64) -> [f64; 3] {
    let m = &IGRF_DIPOLE;
    let lerp = |a: &(f64, [f64; 3]), b: &(f64, [f64; 3]), y: f64| {
        let f = (y - a.0) / (b.0 - a.0);
        [
            a.1[0] + f * (b.1[0] - a.1[0]),
            a.1[1] + f * (b.1[1] - a.1[1]),
            a.1[2] + f * (b.1[2] - a.1[2]),
        ]
    };
    if year < m[1].0 {
        lerp(&m[0], &m[1], year)
    } else if year < m[2].0 {
        lerp(&m[1], &m[2], year)
    } else {
        let dy = year - m[2].0;
        [
            m[2].1[0] + dy * IGRF_SV_2020[0],
            m[2].1[1] + dy * IGRF_SV_2020[1],
            m[2].1[2] + dy * IGRF_SV_2020[2],
        ]
    }
}

/// The dipole at an instant: B0 (nT at 1 RE on the equator) and the unit vector of
/// the geomagnetic north pole, in GEO.
pub fn dipole_geo(d_tt: f64) -> (f64, V3) {
    let year = 2000.0 + d_tt / 365.25;
    let [g10, g11, h11] = dipole_coeffs(year);
    let b0 = (g10 * g10 + g11 * g11 + h11 * h11).sqrt();
    (b0, [-g11 / b0, -h11 / b0, -g10 / b0])
}

/// Geophysical frames at one instant, all in GSE.
#[derive(Clone, Copy, Debug)]
pub struct Frames {
    pub gse: GseAxes,
    /// Dipole strength at 1 RE (equator), nT.
    pub b0: f64,
    /// Unit geomagnetic north pole (dipole axis) in GSE.
    pub dip: V3,
    /// GSM Y and Z axes in GSE (X_GSM = X_GSE).
    pub y_gsm: V3,
    pub z_gsm: V3,
    /// Dipole tilt ψ (rad): positive when the north pole leans towards the Sun.
    pub tilt: f64,
}

impl Frames {
    /// `ut_offset_ns` = TT − UT1 (taken as TT − UTC) in ns.
    pub fn at(tt2000_ns: i64, ut_offset_ns: i64) -> Self {
        let d = d_tt(tt2000_ns);
        let gse = GseAxes::at(d);
        let (b0, dgeo) = dipole_geo(d);
        let g = gmst(d_tt(tt2000_ns - ut_offset_ns));
        let (s, c) = g.sin_cos();
        let dgei = [
            c * dgeo[0] - s * dgeo[1],
            s * dgeo[0] + c * dgeo[1],
            dgeo[2],
        ];
        let dip = gse.to_gse(dgei);
        let y_gsm = unit([0.0, dip[2], -dip[1]]);
        let z_gsm = cross([1.0, 0.0, 0.0], y_gsm);
        let tilt = dip[0].asin();
        Frames {
            gse,
            b0,
            dip,
            y_gsm,
            z_gsm,
            tilt,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sun_longitude_at_solstice_and_dipole_pole() {
        // 2016-06-20T22:34 UTC is the June solstice: λ = 90°.
        let t = crate::time::Tt2000::parse_utc("2016-06-20T22:34:00Z")
            .unwrap()
            .0;
        let (lam, _) = sun_lon_obl(d_tt(t));
        assert!((lam.to_degrees().rem_euclid(360.0) - 90.0).abs() < 0.02);
        // The 2015 geomagnetic north pole is near 80.4° N, 72.6° W.
        let (b0, p) = dipole_geo(d_tt(t) - 1.5 * 365.25);
        assert!((b0 - 29_880.0).abs() < 100.0, "{b0}");
        let lat = p[2].asin().to_degrees();
        let lon = p[1].atan2(p[0]).to_degrees();
        assert!(
            (lat - 80.4).abs() < 0.2 && (lon + 72.6).abs() < 0.5,
            "{lat} {lon}"
        );
    }
}
