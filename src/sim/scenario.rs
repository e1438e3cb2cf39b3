//! Scenarios where the data are thin (docs/simulator.md, "Thin data"): storms placed on
//! the run's own eclipses, so that few or no 15-min intervals are good where the
//! temperature model is hardest to constrain (issue 31). Off by default: a run without a
//! scenario writes the same bytes as before scenarios existed.
//!
//! A storm is an active period (the compressional and transverse fluctuations of
//! [`super::fluct`], plus its wave packets when `waves` is on) whose start and end are
//! given relative to an eclipse edge of the first simulated spacecraft (the active
//! periods are shared by the four spacecraft, and their eclipses lie within seconds of
//! each other).

use super::fluct::ActivePeriod;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

const HOUR_NS: f64 = 3.6e12;

/// Which eclipse of the run (those whose first loss of light lies in the run).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EclipsePick {
    First,
    Last,
    /// The k-th (0-based) eclipse of the run.
    Index(usize),
}

/// A time relative to an eclipse: its first loss of light (entry) or full light again
/// (exit), plus hours; or the end of the run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Mark {
    Entry(f64),
    Exit(f64),
    RunEnd,
    RunStart,
}

/// An active period placed on an eclipse.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Storm {
    pub eclipse: EclipsePick,
    pub from: Mark,
    pub to: Mark,
    /// Envelope scale of the active fluctuations (the random periods draw 0.7–1.5).
    pub intensity: f64,
}

/// What a scenario changes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Scenario {
    /// Its name, as `--scenario` takes it ("none": nothing changes).
    pub name: String,
    /// 1x with `long_eclipses`: the apogee aligns with the anti-Sun direction this many
    /// days after the start (the eclipses grow until then); None: the default geometry.
    pub eclipse_peak_day: Option<f64>,
    pub storms: Vec<Storm>,
    /// The run's last perigee has an offset jump (the last orbit then has a level of
    /// its own, fed by its few good intervals only).
    pub last_perigee_jump: bool,
}

impl Scenario {
    /// `thin-ends`: the archive ends a few hours after its longest eclipse, with storms
    /// over most of those hours (a quiet half hour 2 h after the exit leaves a few good
    /// intervals); storms after the first eclipse's exit (the archive's start); and one
    /// eclipse inside a storm from 1 h before entry to 1 h after exit (no good interval
    /// in it at all).
    pub fn thin_ends(days: u32) -> Scenario {
        let mid = (days as usize / 2).max(1);
        Scenario {
            name: "thin-ends".into(),
            eclipse_peak_day: Some(days as f64 + 4.5),
            last_perigee_jump: true,
            storms: vec![
                Storm {
                    eclipse: EclipsePick::Last,
                    from: Mark::Entry(0.3),
                    to: Mark::Exit(2.0),
                    intensity: 1.2,
                },
                Storm {
                    eclipse: EclipsePick::Last,
                    from: Mark::Exit(2.5),
                    to: Mark::RunEnd,
                    intensity: 1.2,
                },
                Storm {
                    eclipse: EclipsePick::First,
                    from: Mark::Exit(-0.3),
                    to: Mark::Exit(3.0),
                    intensity: 1.2,
                },
                Storm {
                    eclipse: EclipsePick::Index(mid),
                    from: Mark::Entry(-1.0),
                    to: Mark::Exit(1.0),
                    intensity: 1.2,
                },
            ],
        }
    }

    /// Whether it changes nothing.
    pub fn is_none(&self) -> bool {
        self.eclipse_peak_day.is_none() && self.storms.is_empty() && !self.last_perigee_jump
    }

    /// The storms as active periods, for the run's eclipses `(first loss of light,
    /// full light)` sorted, the run being [t_start, t_end). A storm whose eclipse the
    /// run does not have is left out (and named in the log).
    pub fn active_periods(
        &self,
        eclipses: &[(i64, i64)],
        t_start: i64,
        t_end: i64,
    ) -> Vec<ActivePeriod> {
        let inside: Vec<(i64, i64)> = eclipses
            .iter()
            .copied()
            .filter(|e| e.0 >= t_start && e.0 < t_end)
            .collect();
        let mut out = Vec::new();
        for s in &self.storms {
            let e = match s.eclipse {
                EclipsePick::First => inside.first(),
                EclipsePick::Last => inside.last(),
                EclipsePick::Index(k) => inside.get(k),
            };
            let Some(&(entry, exit)) = e else {
                tracing::warn!(scenario = %self.name, ?s.eclipse, "the run has no such eclipse: storm left out");
                continue;
            };
            let at = |m: Mark| match m {
                Mark::Entry(h) => entry + (h * HOUR_NS) as i64,
                Mark::Exit(h) => exit + (h * HOUR_NS) as i64,
                Mark::RunEnd => t_end,
                Mark::RunStart => t_start,
            };
            let (a, b) = (at(s.from).max(t_start), at(s.to).min(t_end));
            if b > a {
                out.push(ActivePeriod {
                    start_tt2000: a,
                    end_tt2000: b,
                    intensity: s.intensity,
                });
            }
        }
        out
    }
}

impl FromStr for Scenario {
    type Err = String;
    /// `none` or `thin-ends` (sized for a run of `days`: see [`Scenario::named`]).
    fn from_str(s: &str) -> Result<Self, String> {
        Scenario::named(s, 0)
    }
}

impl Scenario {
    /// The scenario of that name for a run of `days` days.
    pub fn named(s: &str, days: u32) -> Result<Scenario, String> {
        match s.trim() {
            "" | "none" => Ok(Scenario::default()),
            "thin-ends" => Ok(Scenario::thin_ends(days)),
            x => Err(format!(
                "'{x}' is not a scenario (expected none or thin-ends)"
            )),
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.is_none() { "none" } else { &self.name })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn storms_follow_their_eclipses() {
        let h = HOUR_NS as i64;
        let s = Scenario::thin_ends(5);
        // Three eclipses inside a 5-day run, one before it.
        let ecl = [
            (-10 * h, -8 * h),
            (10 * h, 13 * h),
            (34 * h, 37 * h),
            (106 * h, 109 * h),
        ];
        let a = s.active_periods(&ecl, 0, 120 * h);
        assert_eq!(a.len(), 4);
        // From 0.3 h into the last eclipse to 2 h after its exit, then to the run end
        // after a quiet half hour.
        assert_eq!(a[0].start_tt2000, 106 * h + 3 * h / 10);
        assert_eq!(a[0].end_tt2000, 111 * h);
        assert_eq!(
            (a[1].start_tt2000, a[1].end_tt2000),
            (111 * h + h / 2, 120 * h)
        );
        // The first eclipse of the run is the one at 10 h.
        assert_eq!(
            (a[2].start_tt2000, a[2].end_tt2000),
            (13 * h - 3 * h / 10, 16 * h)
        );
        // Eclipse 2 of the run (index 2) lies inside its storm.
        assert_eq!((a[3].start_tt2000, a[3].end_tt2000), (105 * h, 110 * h));
        assert!(Scenario::named("none", 5).unwrap().is_none());
        assert!(Scenario::named("thick", 5).is_err());
    }
}
