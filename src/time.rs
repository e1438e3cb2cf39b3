//! TT2000 time: nanoseconds since 2000-01-01T12:00:00 TT, leap seconds included,
//! as the MMS products and the CDF library define it.
//!
//! TT2000 = (UTC seconds elapsed since 2000-01-01T12:00:00 UTC, counting leap seconds)
//! + (TAI − UTC) − 32 s + 64.184 s, since TT − TAI = 32.184 s and TAI − UTC was 32 s at J2000.
//!
//! The leap-second table ends with the 2017-01-01 leap second (TAI − UTC = 37 s).
//! To extend it, append `(year, month, TAI−UTC)` to [`LEAP_SECONDS`] for the first
//! day after the new leap second (IERS Bulletin C) and add a reference value to the
//! tests; nothing else changes.

use chrono::{Datelike, NaiveDate, NaiveDateTime, NaiveTime, Timelike};
use std::fmt;

/// TT2000 nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Tt2000(pub i64);

/// (year, month, TAI − UTC in seconds from the first day of that month).
pub const LEAP_SECONDS: &[(i32, u32, i64)] = &[
    (1972, 1, 10),
    (1972, 7, 11),
    (1973, 1, 12),
    (1974, 1, 13),
    (1975, 1, 14),
    (1976, 1, 15),
    (1977, 1, 16),
    (1978, 1, 17),
    (1979, 1, 18),
    (1980, 1, 19),
    (1981, 7, 20),
    (1982, 7, 21),
    (1983, 7, 22),
    (1985, 7, 23),
    (1988, 1, 24),
    (1990, 1, 25),
    (1991, 1, 26),
    (1992, 7, 27),
    (1993, 7, 28),
    (1994, 7, 29),
    (1996, 1, 30),
    (1997, 7, 31),
    (1999, 1, 32),
    (2006, 1, 33),
    (2009, 1, 34),
    (2012, 7, 35),
    (2015, 7, 36),
    (2017, 1, 37),
];

const NS: i64 = 1_000_000_000;
/// Unix seconds of 2000-01-01T12:00:00 UTC.
const UNIX_J2000_UTC: i64 = 946_728_000;
/// 64.184 s − 32 s: TT2000 at a UTC instant is elapsed UTC + (TAI−UTC) + this.
const TT_MINUS_TAI_MINUS_32_NS: i64 = 32_184_000_000;

/// TT2000 fill value used by CDF (and the MMS products) for an invalid time.
pub const TT2000_FILL: i64 = i64::MIN;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TimeError {
    #[error("UTC {0} is before 1972-01-01, where the leap-second table starts")]
    BeforeTable(String),
    #[error("'{0}' is not an ISO 8601 UTC time (expected e.g. 2016-04-21T03:14:15.123456789Z)")]
    Parse(String),
    #[error("TT2000 value {0} is outside the supported range")]
    OutOfRange(i64),
    #[error("UTC {0} has second 60, but no leap second ends that day")]
    NotALeapSecond(String),
}

fn tai_minus_utc(date: NaiveDate) -> Option<i64> {
    let key = (date.year(), date.month());
    LEAP_SECONDS
        .iter()
        .rev()
        .find(|(y, m, _)| (*y, *m) <= key)
        .map(|(_, _, s)| *s)
}

/// TT2000 of 00:00:00 UTC on the first day of a leap-table entry, with its offset.
fn entry_start(i: usize) -> (i64, i64) {
    let (y, m, off) = LEAP_SECONDS[i];
    let d = NaiveDate::from_ymd_opt(y, m, 1).expect("leap table dates are valid");
    let unix = d.and_time(NaiveTime::MIN).and_utc().timestamp();
    (
        (unix - UNIX_J2000_UTC + off) * NS + TT_MINUS_TAI_MINUS_32_NS,
        off,
    )
}

impl Tt2000 {
    /// From a UTC calendar time. chrono's leap-second form (nanosecond ≥ 1e9 in
    /// second 59) stands for second 60.
    pub fn from_utc(t: &NaiveDateTime) -> Result<Self, TimeError> {
        let date = t.date();
        let off = tai_minus_utc(date).ok_or_else(|| BeforeTable(t.to_string()))?;
        let nanos = t.nanosecond() as i64;
        if nanos >= NS {
            // A leap second is legal only on the last day before a table step.
            let next = date.succ_opt().and_then(tai_minus_utc);
            if next != Some(off + 1) || t.time().num_seconds_from_midnight() != 86_399 {
                return Err(TimeError::NotALeapSecond(t.to_string()));
            }
        }
        let secs = t.and_utc().timestamp();
        let total = (secs - UNIX_J2000_UTC + off)
            .checked_mul(NS)
            .and_then(|v| v.checked_add(nanos))
            .and_then(|v| v.checked_add(TT_MINUS_TAI_MINUS_32_NS))
            .ok_or(TimeError::OutOfRange(secs))?;
        Ok(Tt2000(total))
    }

    /// To UTC; a time inside a leap second comes back in chrono's leap form.
    pub fn to_utc(self) -> Result<NaiveDateTime, TimeError> {
        let first = entry_start(0).0;
        if self.0 < first {
            return Err(TimeError::BeforeTable(format!("TT2000 {}", self.0)));
        }
        let n = LEAP_SECONDS.len();
        let i = (0..n)
            .rev()
            .find(|&i| entry_start(i).0 <= self.0)
            .unwrap_or(0);
        // Inside the inserted second just before the next entry starts?
        if i + 1 < n {
            let (next_start, next_off) = entry_start(i + 1);
            if next_off == entry_start(i).1 + 1 && self.0 >= next_start - NS {
                let within = self.0 - (next_start - NS);
                let d = NaiveDate::from_ymd_opt(LEAP_SECONDS[i + 1].0, LEAP_SECONDS[i + 1].1, 1)
                    .and_then(|d| d.pred_opt())
                    .ok_or(TimeError::OutOfRange(self.0))?;
                let t = NaiveTime::from_hms_nano_opt(23, 59, 59, (NS + within) as u32)
                    .ok_or(TimeError::OutOfRange(self.0))?;
                return Ok(d.and_time(t));
            }
        }
        let off = entry_start(i).1;
        let utc_ns = self.0 - TT_MINUS_TAI_MINUS_32_NS - off * NS;
        let secs = utc_ns.div_euclid(NS) + UNIX_J2000_UTC;
        let nanos = utc_ns.rem_euclid(NS) as u32;
        chrono::DateTime::from_timestamp(secs, nanos)
            .map(|d| d.naive_utc())
            .ok_or(TimeError::OutOfRange(self.0))
    }

    /// 00:00:00 UTC of a day.
    pub fn from_date(d: NaiveDate) -> Result<Self, TimeError> {
        Self::from_utc(&d.and_time(NaiveTime::MIN))
    }

    /// The UTC day this instant falls in (a leap second belongs to the day it ends).
    pub fn utc_date(self) -> Result<NaiveDate, TimeError> {
        Ok(self.to_utc()?.date())
    }

    /// Seconds from `other` to `self` (elapsed SI seconds).
    pub fn seconds_since(self, other: Tt2000) -> f64 {
        (self.0 - other.0) as f64 * 1e-9
    }

    /// Shift by elapsed seconds.
    pub fn add_seconds(self, s: f64) -> Tt2000 {
        Tt2000(self.0 + (s * 1e9).round() as i64)
    }

    /// Parse ISO 8601 UTC: `YYYY-MM-DDTHH:MM:SS[.fffffffff][Z]`, second 60 allowed in a
    /// leap second, or a bare date `YYYY-MM-DD` (midnight).
    pub fn parse_utc(s: &str) -> Result<Self, TimeError> {
        Self::from_utc(&parse_naive(s)?)
    }

    /// ISO 8601 with nanoseconds and `Z`, e.g. `2016-12-31T23:59:60.500000000Z`.
    pub fn format_utc(self) -> Result<String, TimeError> {
        let t = self.to_utc()?;
        let nanos = t.nanosecond();
        let (sec, frac) = if nanos >= NS as u32 {
            (60, nanos - NS as u32)
        } else {
            (t.second(), nanos)
        };
        Ok(format!(
            "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:09}Z",
            t.year(),
            t.month(),
            t.day(),
            t.hour(),
            t.minute(),
            sec,
            frac
        ))
    }
}

use TimeError::BeforeTable;

fn parse_naive(s: &str) -> Result<NaiveDateTime, TimeError> {
    let err = || TimeError::Parse(s.to_string());
    let body = s.trim().trim_end_matches('Z');
    if let Ok(d) = NaiveDate::parse_from_str(body, "%Y-%m-%d") {
        return Ok(d.and_time(NaiveTime::MIN));
    }
    let (date_s, time_s) = body.split_once('T').ok_or_else(err)?;
    let date = NaiveDate::parse_from_str(date_s, "%Y-%m-%d").map_err(|_| err())?;
    let (hms, frac) = match time_s.split_once('.') {
        Some((a, b)) => (a, b),
        None => (time_s, ""),
    };
    let mut parts = hms.split(':');
    let mut next = || -> Result<u32, TimeError> {
        let p = parts.next().ok_or_else(err)?;
        if p.len() != 2 || !p.bytes().all(|c| c.is_ascii_digit()) {
            return Err(err());
        }
        p.parse().map_err(|_| err())
    };
    let (h, m, sec) = (next()?, next()?, next()?);
    if frac.len() > 9 || !frac.bytes().all(|c| c.is_ascii_digit()) {
        return Err(err());
    }
    let nanos: u32 = if frac.is_empty() {
        0
    } else {
        format!("{frac:0<9}").parse().map_err(|_| err())?
    };
    let (sec, nanos) = match sec {
        60 => (59, nanos + NS as u32),
        s => (s, nanos),
    };
    let t = NaiveTime::from_hms_nano_opt(h, m, sec, nanos).ok_or_else(err)?;
    Ok(date.and_time(t))
}

impl fmt::Display for Tt2000 {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.format_utc() {
            Ok(s) => f.write_str(&s),
            Err(_) => write!(f, "TT2000({})", self.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdflib_reference_values() {
        let cases = [
            ("2000-01-01T12:00:00Z", 64_184_000_000i64),
            ("2016-04-21T00:00:00Z", 514_468_868_184_000_000),
            ("2016-12-31T23:59:60.5Z", 536_500_868_684_000_000),
            ("2017-01-01T00:00:00Z", 536_500_869_184_000_000),
        ];
        for (s, v) in cases {
            assert_eq!(Tt2000::parse_utc(s).unwrap(), Tt2000(v), "{s}");
        }
        assert_eq!(
            Tt2000(498_272_793_048_243_059).format_utc().unwrap(),
            "2015-10-16T13:05:24.864243059Z"
        );
    }

    #[test]
    fn round_trip_through_leap_second() {
        let start = Tt2000::parse_utc("2016-12-31T23:59:58Z").unwrap().0;
        for k in 0..40 {
            let t = Tt2000(start + k * 100_000_000);
            let s = t.format_utc().unwrap();
            assert_eq!(Tt2000::parse_utc(&s).unwrap(), t, "{s}");
        }
        assert_eq!(
            Tt2000(536_500_868_684_000_000).format_utc().unwrap(),
            "2016-12-31T23:59:60.500000000Z"
        );
    }

    #[test]
    fn refuses_bad_input() {
        assert!(Tt2000::parse_utc("2015-06-30T23:59:60Z").is_ok());
        assert!(matches!(
            Tt2000::parse_utc("2016-06-29T23:59:60Z"),
            Err(TimeError::NotALeapSecond(_))
        ));
        assert!(matches!(
            Tt2000::parse_utc("1960-01-01T00:00:00Z"),
            Err(TimeError::BeforeTable(_))
        ));
        for s in [
            "",
            "2016-13-01",
            "2016-01-01T1:00:00",
            "2016-01-01T00:00:00.1234567890",
        ] {
            assert!(Tt2000::parse_utc(s).is_err(), "{s}");
        }
    }
}
