//! The switches that make the simulated sky harder than the default one (docs/simulator.md,
//! "Hard realism"). Each item is off by default, so a run without them writes the same
//! bytes as before they existed; `hard` turns every one on.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which of the hard-realism items a run simulates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(default)]
pub struct Realism {
    /// The prior's ten non-offset parameters are off: gains by 0.5–1.5·10⁻³, angles
    /// (dTheta, dPhi and U3 as sines) by 0.01–0.05°, random signs.
    pub prior_errors: bool,
    /// Sun pulses jittered by N(0, 3 ms) and one in ~2000 missing.
    pub pulse_jitter: bool,
    /// A conical shadow of the Earth and its atmosphere with a penumbra (the
    /// illuminated fraction drives the cooling), instead of a sharp umbra.
    pub penumbra: bool,
    /// Earth IR and albedo heating near perigee, whose after-cooling comes close to
    /// the −0.0005 °C/s eclipse threshold.
    pub albedo: bool,
    /// Narrow-band compressional wave packets (Pc3–Pc4, 10–80 mHz) around active
    /// periods, some within ±5 mHz of the spin frequency.
    pub waves: bool,
    /// 1x: eclipses of up to 3.5 h whose centre moves toward apogee through the run.
    pub long_eclipses: bool,
    /// The true sensor's observable non-offset parameters (gain ratio, orthogonality,
    /// dTheta, U3) move linearly with the sensor temperature and slowly with time
    /// (`drift.rs`). Left out of the events file when off, so older runs keep their bytes.
    #[serde(skip_serializing_if = "is_false")]
    pub param_drift: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Realism {
    pub const HARD: Realism = Realism {
        prior_errors: true,
        pulse_jitter: true,
        penumbra: true,
        albedo: true,
        waves: true,
        long_eclipses: true,
        param_drift: true,
    };
    /// Item names as `--realism` takes them, in this order.
    pub const ITEMS: [&'static str; 7] = [
        "prior_errors",
        "pulse_jitter",
        "penumbra",
        "albedo",
        "waves",
        "long_eclipses",
        "param_drift",
    ];

    fn flags(&self) -> [bool; 7] {
        [
            self.prior_errors,
            self.pulse_jitter,
            self.penumbra,
            self.albedo,
            self.waves,
            self.long_eclipses,
            self.param_drift,
        ]
    }

    fn set(&mut self, item: &str) -> bool {
        let f = match item {
            "prior_errors" => &mut self.prior_errors,
            "pulse_jitter" => &mut self.pulse_jitter,
            "penumbra" => &mut self.penumbra,
            "albedo" => &mut self.albedo,
            "waves" => &mut self.waves,
            "long_eclipses" => &mut self.long_eclipses,
            "param_drift" => &mut self.param_drift,
            _ => return false,
        };
        *f = true;
        true
    }

    /// Whether every item is off.
    pub fn is_easy(&self) -> bool {
        self.flags().iter().all(|f| !f)
    }
}

impl FromStr for Realism {
    type Err = String;
    /// `easy` (nothing), `hard` (everything) or a comma-separated list of items.
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "easy" | "" => return Ok(Realism::default()),
            "hard" => return Ok(Realism::HARD),
            _ => {}
        }
        let mut r = Realism::default();
        for item in s.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            if !r.set(item) {
                return Err(format!(
                    "'{item}' is not a realism item (expected easy, hard or a list of {})",
                    Realism::ITEMS.join(", ")
                ));
            }
        }
        Ok(r)
    }
}

impl fmt::Display for Realism {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_easy() {
            return f.write_str("easy");
        }
        if *self == Realism::HARD {
            return f.write_str("hard");
        }
        let on: Vec<&str> = Realism::ITEMS
            .iter()
            .zip(self.flags())
            .filter(|(_, on)| *on)
            .map(|(n, _)| *n)
            .collect();
        f.write_str(&on.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_print() {
        assert_eq!("hard".parse::<Realism>().unwrap(), Realism::HARD);
        assert!("easy".parse::<Realism>().unwrap().is_easy());
        let r: Realism = "penumbra, waves".parse().unwrap();
        assert!(r.penumbra && r.waves && !r.albedo);
        assert_eq!(r.to_string(), "penumbra,waves");
        assert_eq!(r.to_string().parse::<Realism>().unwrap(), r);
        assert_eq!(Realism::HARD.to_string(), "hard");
        assert!("penumbra,nope".parse::<Realism>().is_err());
        let r: Realism = "param_drift".parse().unwrap();
        assert!(r.param_drift && !r.prior_errors && !Realism::default().param_drift);
        // Off, the item is not written (events files of older runs keep their bytes).
        let json = serde_json::to_string(&Realism::default()).unwrap();
        assert!(!json.contains("param_drift"), "{json}");
        assert_eq!(
            serde_json::from_str::<Realism>(&json).unwrap(),
            Realism::default()
        );
        let json = serde_json::to_string(&Realism::HARD).unwrap();
        assert_eq!(
            serde_json::from_str::<Realism>(&json).unwrap(),
            Realism::HARD
        );
    }
}
