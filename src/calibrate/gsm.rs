//! GSE → GSM: rotation about the common X axis (Earth–Sun line) that brings GSE Z
//! into the plane of X and the geomagnetic dipole axis (Hapgood 1992,
//! Planet. Space Sci. 40:711, T3 = <−ψ, X>).
//!
//! The formulas follow, equation by equation, what pySPEDAS 2.x `cotrans`
//! (`cotrans_lib.tgsegsm_vect`, `csundir_vect`, `cdipdir`; the same as IDL SPEDAS
//! `cotrans_lib.pro`) computes, so that our GSM agrees with it to rounding:
//!
//! * Sun direction, Greenwich mean sidereal time and obliquity from the low-precision
//!   solar ephemeris of Russell (1971, Cosmic Electrodyn. 2:184) as in `csundir`:
//!   with `dj` days from 1900-01-00 12:00 UT, `fday` the UT fraction of the day,
//!   `gst = (279.690983 + 0.9856473354·dj + 360·fday + 180) mod 360`,
//!   `vl = (279.696678 + 0.9856473354·dj) mod 360`, `g = (358.475845 + 0.985600267·dj) mod 360`,
//!   `slong = vl + (1.91946 − 0.004789·T)·sin g + 0.020094·sin 2g` (T = dj/36525),
//!   `obliq = 23.45229 − 0.0130125·T`, aberration `pre = 0.005686 − 0.025e-4·T` (degrees),
//!   declination and right ascension of the Sun at longitude `slong − pre`.
//! * Dipole axis in GEO from the first-degree IGRF-14 Gauss coefficients
//!   (g10, g11, h11) of the epoch, linearly interpolated between the 5-yearly models
//!   (DGRF up to 2020, IGRF 2025) with the fractional year `year + (doy − 1)/365.25`,
//!   and extrapolated after 2025 with the IGRF-14 secular variation; the date is
//!   clamped to 1965 … 2030 and the dipole is constant over a UTC day, as in `cdipdir`.
//! * The dipole is rotated to GEI by GST; with S the Sun direction and E the
//!   ecliptic pole (0, −sin ε, cos ε) in GEI, cos ψ = E·D/|D×S|, sin ψ = E·(D×S)/|D×S|,
//!   and GSM = (X, cos ψ·Y + sin ψ·Z, −sin ψ·Y + cos ψ·Z).

use super::CalibrateError;
use crate::sensor::{Mat3, Vec3};
use crate::time::Tt2000;
use chrono::{Datelike, Timelike};
use std::f64::consts::PI;

/// First-degree IGRF-14 coefficients (nT): (epoch year, g10, g11, h11); DGRF up to
/// 2020, IGRF 2025 (IAGA Working Group V-MOD, IGRF-14, 2024).
pub const IGRF14_DIPOLE: [(i32, f64, f64, f64); 13] = [
    (1965, -30334.0, -2119.0, 5776.0),
    (1970, -30220.0, -2068.0, 5737.0),
    (1975, -30100.0, -2013.0, 5675.0),
    (1980, -29992.0, -1956.0, 5604.0),
    (1985, -29873.0, -1905.0, 5500.0),
    (1990, -29775.0, -1848.0, 5406.0),
    (1995, -29692.0, -1784.0, 5306.0),
    (2000, -29619.4, -1728.2, 5186.1),
    (2005, -29554.63, -1669.05, 5077.99),
    (2010, -29496.57, -1586.42, 4944.26),
    (2015, -29441.46, -1501.77, 4795.99),
    (2020, -29403.41, -1451.37, 4653.35),
    (2025, -29350.0, -1410.3, 4545.5),
];

/// IGRF-14 secular variation 2025–2030 (nT/yr) of g10, g11, h11.
pub const IGRF14_SV_2025: (f64, f64, f64) = (12.6, 10.0, -21.5);

const MIN_YEAR: i32 = 1965;
const MAX_YEAR: i32 = 2030;

/// Unit vector of the (northward) geomagnetic dipole axis in GEO for a UTC day
/// (`year`, day of year `doy` starting at 1).
pub fn dipole_geo(year: i32, doy: u32) -> Vec3 {
    let last = IGRF14_DIPOLE[IGRF14_DIPOLE.len() - 1].0;
    // Base model: the 5-year epoch at or before the year, kept inside the table.
    let y0 = (year - year.rem_euclid(5)).clamp(MIN_YEAR, MAX_YEAR - 5);
    let yc = year.clamp(MIN_YEAR, MAX_YEAR);
    let frac_year = yc as f64 + (doy as f64 - 1.0) / 365.25;
    let idx = ((y0 - MIN_YEAR) / 5) as usize;
    let (_, g0, g1, h1) = IGRF14_DIPOLE[idx.min(IGRF14_DIPOLE.len() - 1)];
    let (g10, g11, h11) = if y0 + 5 <= last {
        let (_, ga, gb, hb) = IGRF14_DIPOLE[idx + 1];
        let f2 = (frac_year - y0 as f64) / 5.0;
        let f1 = 1.0 - f2;
        (g0 * f1 + ga * f2, g1 * f1 + gb * f2, h1 * f1 + hb * f2)
    } else {
        let f3 = frac_year - last as f64;
        let (dg10, dg11, dh11) = IGRF14_SV_2025;
        (g0 + dg10 * f3, g1 + dg11 * f3, h1 + dh11 * f3)
    };
    // The dipole moment points along −(g11, h11, g10); its northern axis is the negative.
    let g10 = -g10;
    let sq = g11 * g11 + h11 * h11;
    let sqq = sq.sqrt();
    let sqr = (g10 * g10 + sq).sqrt();
    let s10 = -h11 / sqq;
    let c10 = -g11 / sqq;
    let st0 = sqq / sqr;
    let ct0 = g10 / sqr;
    [st0 * c10, st0 * s10, ct0]
}

/// Sun direction and sidereal time of a UTC instant (Russell 1971 / `csundir`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunDir {
    /// Greenwich mean sidereal time, rad.
    pub gst: f64,
    /// Ecliptic longitude of the Sun, rad.
    pub slong: f64,
    /// Right ascension, rad.
    pub sra: f64,
    /// Declination, rad.
    pub sdec: f64,
    /// Obliquity of the ecliptic, rad.
    pub obliq: f64,
}

/// `year`, day of year (1-based) and UTC seconds of the day (may exceed 86400 inside
/// a leap second).
pub fn sun_direction(year: i32, doy: u32, sec_of_day: f64) -> SunDir {
    let pisd = PI / 180.0;
    let fday = sec_of_day / 86400.0;
    // Integer division truncates toward zero, as numpy's trunc of the quotient does.
    let jj = 365 * (year as i64 - 1900) + (year as i64 - 1901) / 4 + doy as i64;
    let dj = jj as f64 - 0.5 + fday;
    let gst = (279.690983 + 0.9856473354 * dj + 360.0 * fday + 180.0).rem_euclid(360.0) * pisd;
    let vl = (279.696678 + 0.9856473354 * dj).rem_euclid(360.0);
    let t = dj / 36525.0;
    let g = (358.475845 + 0.985600267 * dj).rem_euclid(360.0) * pisd;
    let slong = (vl + (1.91946 - 0.004789 * t) * g.sin() + 0.020094 * (2.0 * g).sin()) * pisd;
    let obliq = (23.45229 - 0.0130125 * t) * pisd;
    let (sob, cob) = obliq.sin_cos();
    let pre = (0.005686 - 0.025e-4 * t) * pisd;
    let slp = slong - pre;
    let sind = sob * slp.sin();
    let cosd = (1.0 - sind * sind).sqrt();
    let sc = sind / cosd;
    let sdec = sc.atan();
    let sra = PI - ((cob / sob) * sc).atan2(-slp.cos() / cosd);
    SunDir {
        gst,
        slong,
        sra,
        sdec,
        obliq,
    }
}

/// (cos ψ, sin ψ) of the GSE → GSM rotation about X, for a UTC day and second of day,
/// given that day's dipole axis in GEO.
pub fn gsm_angle(year: i32, doy: u32, sec_of_day: f64, dipole: Vec3) -> (f64, f64) {
    let s = sun_direction(year, doy, sec_of_day);
    let (sgst, cgst) = s.gst.sin_cos();
    let gs = [
        s.sra.cos() * s.sdec.cos(),
        s.sra.sin() * s.sdec.cos(),
        s.sdec.sin(),
    ];
    let ge = [0.0, -s.obliq.sin(), s.obliq.cos()];
    let gm = [
        dipole[0] * cgst - dipole[1] * sgst,
        dipole[0] * sgst + dipole[1] * cgst,
        dipole[2],
    ];
    let gmgs = [
        gm[1] * gs[2] - gm[2] * gs[1],
        gm[2] * gs[0] - gm[0] * gs[2],
        gm[0] * gs[1] - gm[1] * gs[0],
    ];
    let r = (gmgs[0] * gmgs[0] + gmgs[1] * gmgs[1] + gmgs[2] * gmgs[2]).sqrt();
    let c = (ge[0] * gm[0] + ge[1] * gm[1] + ge[2] * gm[2]) / r;
    let s = (ge[0] * gmgs[0] + ge[1] * gmgs[1] + ge[2] * gmgs[2]) / r;
    (c, s)
}

/// The rotation matrix for (cos ψ, sin ψ): v_GSM = R · v_GSE.
pub fn rotation_about_x(c: f64, s: f64) -> Mat3 {
    [[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]]
}

/// UTC calendar parts of a TT2000 instant: (year, day of year, seconds of day).
pub fn utc_parts(t: Tt2000) -> Result<(i32, u32, f64), CalibrateError> {
    let u = t.to_utc().map_err(|e| CalibrateError::Time(t.0, e))?;
    let sod = u.num_seconds_from_midnight() as f64 + u.nanosecond() as f64 * 1e-9;
    Ok((u.year(), u.ordinal(), sod))
}

/// The GSE → GSM matrix at a TT2000 instant: v_GSM = M · v_GSE.
pub fn gse_to_gsm_matrix(t: Tt2000) -> Result<Mat3, CalibrateError> {
    let (y, d, sod) = utc_parts(t)?;
    let (c, s) = gsm_angle(y, d, sod, dipole_geo(y, d));
    Ok(rotation_about_x(c, s))
}

/// Rotate one GSE vector to GSM at `t`.
pub fn gse_to_gsm(t: Tt2000, v: Vec3) -> Result<Vec3, CalibrateError> {
    Ok(crate::sensor::mat_vec(&gse_to_gsm_matrix(t)?, v))
}

/// Rotate a series of GSE vectors to GSM with the clock used inside `calibrate`
/// (leap-free windows, ψ at whole UTC seconds interpolated): within 2e-10 of
/// [`gse_to_gsm`], fastest for increasing times.
pub fn gse_to_gsm_series(epoch: &[i64], gse: &[Vec3]) -> Result<Vec<Vec3>, CalibrateError> {
    super::check_len("gse", gse.len(), epoch.len())?;
    let mut out = Vec::with_capacity(epoch.len());
    let mut clk = GsmClock::new(true);
    for (&t, g) in epoch.iter().zip(gse) {
        let (c, s) = clk.angle(t)?;
        out.push([g[0], c * g[1] + s * g[2], -s * g[1] + c * g[2]]);
    }
    Ok(out)
}

const NS: i64 = 1_000_000_000;
const NS_PER_DAY: i64 = 86_400 * NS;

/// TT2000 of the first instant of each leap-table entry (`time::LEAP_SECONDS`).
fn leap_entry_starts() -> &'static [i64] {
    static STARTS: std::sync::OnceLock<Vec<i64>> = std::sync::OnceLock::new();
    STARTS.get_or_init(|| {
        crate::time::LEAP_SECONDS
            .iter()
            .filter_map(|&(y, m, _)| chrono::NaiveDate::from_ymd_opt(y, m, 1))
            .filter_map(|d| Tt2000::from_date(d).ok().map(|t| t.0))
            .collect()
    })
}

/// Evaluates the GSE → GSM rotation for many times without the calendar code per
/// sample. TAI − UTC is constant between leap seconds: the clock finds, from the
/// leap-second table, the window around a time in which it holds (ending one second
/// before the next table entry, i.e. before a possible inserted second) and converts
/// TT2000 to UTC by one subtraction inside it. A time inside a leap second takes the
/// exact calendar path.
///
/// With `interpolate`, (cos ψ, sin ψ) is evaluated exactly at whole UTC seconds and
/// interpolated linearly in between, then renormalised. ψ is smooth (|ψ''| ≲ 1e-9
/// rad/s², the daily wobble of the dipole), so the interpolation error is below
/// ~2e-10, far under the 1e-6 agreement with pySPEDAS. Both nodes use the dipole of
/// the sample's own UTC day, so the once-a-day dipole step of `cdipdir` is kept
/// exactly. Without it every time is evaluated exactly (the better choice for sparse
/// times such as 30-s state samples).
pub(crate) struct GsmClock {
    /// UTC ns since 1970 = TT2000 − `shift`, valid for t in [`lo`, `hi`).
    shift: i64,
    lo: i64,
    hi: i64,
    day: i64,
    year: i32,
    doy: u32,
    dipole: Vec3,
    /// Whole second of the day of node 0; nodes at `sec` and `sec + 1`.
    sec: i64,
    node: [(f64, f64); 2],
    interpolate: bool,
}

impl GsmClock {
    pub(crate) fn new(interpolate: bool) -> Self {
        GsmClock {
            shift: 0,
            lo: 0,
            hi: 0,
            day: i64::MIN,
            year: 0,
            doy: 0,
            dipole: [0.0; 3],
            sec: i64::MIN,
            node: [(1.0, 0.0); 2],
            interpolate,
        }
    }

    /// Set the leap-free window around t; false if t is inside a leap second.
    fn locate(&mut self, t: i64) -> Result<bool, CalibrateError> {
        let u = Tt2000(t).to_utc().map_err(|e| CalibrateError::Time(t, e))?;
        if u.nanosecond() >= NS as u32 {
            return Ok(false);
        }
        let starts = leap_entry_starts();
        let k = starts.partition_point(|&s| s <= t);
        self.lo = if k == 0 { i64::MIN } else { starts[k - 1] };
        self.hi = starts.get(k).map_or(i64::MAX, |&s| s - NS);
        if t >= self.hi {
            return Ok(false); // the last second before an entry: maybe inserted
        }
        self.shift = t - (u.and_utc().timestamp() * NS + u.nanosecond() as i64);
        self.day = i64::MIN;
        Ok(true)
    }

    /// (cos ψ, sin ψ) at TT2000 `t`.
    pub(crate) fn angle(&mut self, t: i64) -> Result<(f64, f64), CalibrateError> {
        if (t < self.lo || t >= self.hi) && !self.locate(t)? {
            let (y, d, sod) = utc_parts(Tt2000(t))?;
            return Ok(gsm_angle(y, d, sod, dipole_geo(y, d)));
        }
        let unix_ns = t - self.shift;
        let day = unix_ns.div_euclid(NS_PER_DAY);
        let sod_ns = unix_ns.rem_euclid(NS_PER_DAY);
        if day != self.day {
            let date = chrono::DateTime::from_timestamp(day * 86_400, 0)
                .ok_or(CalibrateError::Time(
                    t,
                    crate::time::TimeError::OutOfRange(t),
                ))?
                .date_naive();
            self.day = day;
            self.year = date.year();
            self.doy = date.ordinal();
            self.dipole = dipole_geo(self.year, self.doy);
            self.sec = i64::MIN;
        }
        if !self.interpolate {
            return Ok(gsm_angle(
                self.year,
                self.doy,
                sod_ns as f64 * 1e-9,
                self.dipole,
            ));
        }
        let sec = sod_ns / NS;
        if sec != self.sec {
            let at = |k: i64| gsm_angle(self.year, self.doy, k as f64, self.dipole);
            self.node = if self.sec != i64::MIN && sec == self.sec + 1 {
                [self.node[1], at(sec + 1)]
            } else {
                [at(sec), at(sec + 1)]
            };
            self.sec = sec;
        }
        let w = (sod_ns - sec * NS) as f64 * 1e-9;
        let [(c0, s0), (c1, s1)] = self.node;
        let (c, s) = (c0 + w * (c1 - c0), s0 + w * (s1 - s0));
        let r = (c * c + s * s).sqrt();
        Ok((c / r, s / r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dipole_is_unit_and_tilted_about_10_degrees() {
        for y in [1965, 2000, 2015, 2020, 2024, 2025, 2026, 2031] {
            let d = dipole_geo(y, 100);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            assert!((n - 1.0).abs() < 1e-14);
            let tilt = d[2].acos().to_degrees();
            assert!((8.5..12.0).contains(&tilt), "{y}: {tilt}");
        }
        // Continuity at a model epoch.
        let a = dipole_geo(2019, 366);
        let b = dipole_geo(2020, 1);
        assert!((a[2] - b[2]).abs() < 1e-6);
    }

    #[test]
    fn fast_clock_matches_calendar_path() {
        let t0 = Tt2000::parse_utc("2016-12-31T20:00:00Z").unwrap().0;
        let t1 = Tt2000::parse_utc("2016-12-31T23:59:50Z").unwrap().0;
        let mut clk = GsmClock::new(true);
        let mut t = t0;
        let mut worst = 0.0f64;
        while t <= t1 {
            let (c, s) = clk.angle(t).unwrap();
            let m = gse_to_gsm_matrix(Tt2000(t)).unwrap();
            assert!((c - m[1][1]).abs() < 2e-10 && (s - m[1][2]).abs() < 2e-10);
            worst = worst.max((c - m[1][1]).abs()).max((s - m[1][2]).abs());
            t += 997_654_321;
        }
        println!("GsmClock vs exact: max difference of cos/sin ψ {worst:.2e}");
        assert!(worst > 0.0 || t1 == t0);
        // Through the leap second: the inserted second and the one before take the
        // calendar path, the rest the fast one; both agree with the exact matrix.
        let t2 = Tt2000::parse_utc("2017-01-01T00:00:10Z").unwrap().0;
        let mut t = t1;
        while t <= t2 {
            let (c, s) = clk.angle(t).unwrap();
            let m = gse_to_gsm_matrix(Tt2000(t)).unwrap();
            assert!(
                (c - m[1][1]).abs() < 2e-10 && (s - m[1][2]).abs() < 2e-10,
                "{t}"
            );
            t += NS / 16;
        }
        // Going back in time works too.
        let (c, s) = clk.angle(t0).unwrap();
        let m = gse_to_gsm_matrix(Tt2000(t0)).unwrap();
        assert!((c - m[1][1]).abs() < 2e-10 && (s - m[1][2]).abs() < 2e-10);
    }

    #[test]
    fn fast_clock_keeps_the_daily_dipole_step() {
        let t0 = Tt2000::parse_utc("2017-03-04T23:59:00Z").unwrap().0;
        let t1 = Tt2000::parse_utc("2017-03-05T00:01:00Z").unwrap().0;
        let mut clk = GsmClock::new(true);
        let mut t = t0;
        while t <= t1 {
            let (c, s) = clk.angle(t).unwrap();
            let m = gse_to_gsm_matrix(Tt2000(t)).unwrap();
            assert!(
                (c - m[1][1]).abs() < 2e-10 && (s - m[1][2]).abs() < 2e-10,
                "{t} {} {}",
                c - m[1][1],
                s - m[1][2]
            );
            t += NS / 16;
        }
    }

    #[test]
    fn rotation_is_orthonormal() {
        let t = Tt2000::parse_utc("2021-03-20T09:37:00Z").unwrap();
        let m = gse_to_gsm_matrix(t).unwrap();
        let c = m[1][1];
        let s = m[1][2];
        assert!((c * c + s * s - 1.0).abs() < 1e-14);
        // The dipole tilt seen from GSE never exceeds ~35°.
        assert!(c > 0.8);
    }
}
