//! Names from the field: spacecraft, instrument, field range, data version.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// One orbit, `[start, end)` between consecutive perigees (found by `orbit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Orbit {
    /// Orbit number.
    pub number: i64,
    /// Perigee at the start, TT2000 ns.
    pub start_tt2000_ns: i64,
    /// Next perigee, TT2000 ns (exclusive).
    pub end_tt2000_ns: i64,
}

impl Orbit {
    /// Whether TT2000 time `t` (ns) falls inside the orbit.
    pub fn contains(&self, t: i64) -> bool {
        t >= self.start_tt2000_ns && t < self.end_tt2000_ns
    }
}

/// One of the four MMS spacecraft.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Spacecraft(u8);

impl Spacecraft {
    pub const ALL: [Spacecraft; 4] = [Spacecraft(1), Spacecraft(2), Spacecraft(3), Spacecraft(4)];

    pub fn new(n: u8) -> Option<Self> {
        (1..=4).contains(&n).then_some(Spacecraft(n))
    }
    pub fn number(self) -> u8 {
        self.0
    }
}

impl fmt::Display for Spacecraft {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "mms{}", self.0)
    }
}

impl FromStr for Spacecraft {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        s.strip_prefix("mms")
            .and_then(|n| n.parse::<u8>().ok())
            .and_then(Spacecraft::new)
            .ok_or_else(|| format!("'{s}' is not a spacecraft (expected mms1, mms2, mms3 or mms4)"))
    }
}

/// The two fluxgate magnetometers of each spacecraft.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Instrument {
    Afg,
    Dfg,
}

impl Instrument {
    pub const ALL: [Instrument; 2] = [Instrument::Afg, Instrument::Dfg];
    pub fn as_str(self) -> &'static str {
        match self {
            Instrument::Afg => "afg",
            Instrument::Dfg => "dfg",
        }
    }
}

impl fmt::Display for Instrument {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Instrument {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "afg" => Ok(Instrument::Afg),
            "dfg" => Ok(Instrument::Dfg),
            _ => Err(format!("'{s}' is not an instrument (expected afg or dfg)")),
        }
    }
}

/// Field range of the magnetometer (`range` in L1: 0 low, 1 high).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FieldRange {
    Low,
    High,
}

impl FieldRange {
    pub fn from_code(c: u8) -> Option<Self> {
        match c {
            0 => Some(FieldRange::Low),
            1 => Some(FieldRange::High),
            _ => None,
        }
    }
    pub fn code(self) -> u8 {
        self as u8
    }
    pub fn as_str(self) -> &'static str {
        match self {
            FieldRange::Low => "low",
            FieldRange::High => "high",
        }
    }
}

impl FromStr for FieldRange {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "low" => Ok(FieldRange::Low),
            "high" => Ok(FieldRange::High),
            _ => Err(format!("'{s}' is not a range (expected low or high)")),
        }
    }
}

/// A calibration table's kind, as its `kind` header line names it: the original
/// method's orbit-constant table, or the temperature model's final one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TableKind {
    Preliminary,
    Final,
}

impl TableKind {
    pub fn as_str(self) -> &'static str {
        match self {
            TableKind::Preliminary => "preliminary",
            TableKind::Final => "final",
        }
    }
}

impl fmt::Display for TableKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Data version X.Y.Z, compared numerically.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Version(pub u32, pub u32, pub u32);

impl fmt::Display for Version {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}", self.0, self.1, self.2)
    }
}

impl FromStr for Version {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("'{s}' is not a version X.Y.Z");
        let mut it = s.split('.');
        let mut next = || -> Result<u32, String> {
            let p = it.next().ok_or_else(bad)?;
            if p.is_empty() || !p.bytes().all(|c| c.is_ascii_digit()) {
                return Err(bad());
            }
            p.parse().map_err(|_| bad())
        };
        let v = Version(next()?, next()?, next()?);
        if it.next().is_some() {
            return Err(bad());
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn versions_compare_numerically() {
        let a: Version = "1.10.0".parse().unwrap();
        let b: Version = "1.9.3".parse().unwrap();
        assert!(a > b);
        assert!("1.2".parse::<Version>().is_err());
        assert!("1.2.x".parse::<Version>().is_err());
        assert_eq!("mms3".parse::<Spacecraft>().unwrap().to_string(), "mms3");
        assert!("mms5".parse::<Spacecraft>().is_err());
    }
}
