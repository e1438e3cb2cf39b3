//! Thermal zoning: the dT_S/dt stretches, the eclipses they confirm, T_S smoothed
//! with its window cut at those eclipses' edges, and the eclipse drive built on it.

use super::response::{Drive, DriveSpec};
use super::thermal::{self, Smoothed};
use super::{FitInputs, ModelEclipse, TempModelConfig, TempModelError};
use crate::shadow::Eclipse;

/// The smoothed T_S and the eclipses the model uses.
pub(super) struct Zoning {
    pub(super) smoothed: Smoothed,
    /// Every eclipse and whether it drives the response, sorted.
    pub(super) eclipses: Vec<ModelEclipse>,
    /// dT_S/dt stretches that no geometric eclipse explains.
    pub(super) unmatched_stretches: Vec<(i64, i64)>,
    /// The shadows of the thermal eclipses.
    thermal_ecl: Vec<Eclipse>,
}

impl Zoning {
    /// The dT_S/dt stretches (the poster's criterion), then the eclipses they confirm;
    /// T_S is smoothed again with its window cut at those eclipses' edges.
    pub(super) fn of(
        hk_t: &[i64],
        hk_temp: &[f32],
        inputs: &FitInputs,
        cfg: &TempModelConfig,
    ) -> Result<Zoning, TempModelError> {
        let own_cache;
        let cache = match inputs.smooth_cache {
            Some(c) => c,
            None => {
                own_cache = thermal::SmoothCache::default();
                &own_cache
            }
        };
        let smooth = |edges: Option<&[i64]>| cache.smooth_zoned(hk_t, hk_temp, &cfg.thermal, edges);
        // Without an ephemeris the stretches are the eclipses and T_S is cut there; with
        // one, the stretches alone first (T_S is cut at the eclipses they confirm).
        let unzoned = match inputs.eclipses {
            None => Some(smooth(None)?),
            Some(_) => None,
        };
        let first_stretches = match &unzoned {
            Some(sm) => sm.stretches.clone(),
            None => cache.stretches(hk_t, hk_temp, &cfg.thermal)?,
        };
        let (eclipses, unmatched_stretches) =
            model_eclipses(inputs.eclipses, &first_stretches, cfg.eclipse_match_s);
        let thermal_ecl: Vec<Eclipse> = eclipses
            .iter()
            .filter(|e| e.thermal)
            .map(|e| e.shadow.clone())
            .collect();
        let mut zone_edges: Vec<i64> = thermal_ecl
            .iter()
            .flat_map(|e| [e.half_light_entry(), e.half_light_exit()])
            .collect();
        zone_edges.sort_unstable();
        let smoothed = match unzoned {
            Some(sm) => sm,
            None => smooth(Some(&zone_edges))?,
        };
        Ok(Zoning {
            smoothed,
            eclipses,
            unmatched_stretches,
            thermal_ecl,
        })
    }

    /// The eclipse drive of the thermal eclipses, about T_ref: the mean smoothed T_S
    /// rounded to 0.1 °C.
    pub(super) fn drive(&self, cfg: &TempModelConfig) -> Drive {
        let finite: Vec<f64> = self
            .smoothed
            .t_s
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        let t_ref = if finite.is_empty() {
            0.0
        } else {
            (finite.iter().sum::<f64>() / finite.len() as f64 * 10.0).round() / 10.0
        };
        let thermal_st: Vec<Option<(i64, i64)>> = self
            .eclipses
            .iter()
            .filter(|e| e.thermal)
            .map(|e| if e.from_ephemeris { e.stretch } else { None })
            .collect();
        Drive::with(
            &self.thermal_ecl,
            &thermal_st,
            &self.smoothed,
            &DriveSpec {
                eclipse_terms: cfg.response_terms,
                rate_terms: cfg.response_rate_terms,
                t_ref,
                hinges: cfg.cooling_hinges_degc_s.clone(),
                margin_s: cfg.cooling_margin_s,
            },
        )
    }
}

/// The eclipses the model uses: the geometric ones, each marked thermal when a
/// dT_S/dt stretch overlaps it (widened by `match_s`), and the stretches no eclipse
/// explains; without an ephemeris, a sharp eclipse per stretch.
fn model_eclipses(
    geo: Option<&[Eclipse]>,
    stretches: &[(i64, i64)],
    match_s: f64,
) -> (Vec<ModelEclipse>, Vec<(i64, i64)>) {
    let Some(geo) = geo else {
        let e = stretches
            .iter()
            .map(|&(a, b)| ModelEclipse {
                shadow: Eclipse {
                    start: a,
                    end: b,
                    umbra: Some((a, b)),
                    min_illumination: 0.0,
                    profile: vec![(a, 1.0), (a, 0.0), (b, 0.0), (b, 1.0)],
                    truncated: false,
                },
                stretch: Some((a, b)),
                thermal: true,
                from_ephemeris: false,
            })
            .collect();
        return (e, Vec::new());
    };
    let m = (match_s * 1e9) as i64;
    let mut used = vec![false; stretches.len()];
    let mut out: Vec<ModelEclipse> = geo
        .iter()
        .map(|g| {
            let k = stretches
                .iter()
                .position(|s| s.0 < g.end + m && s.1 > g.start - m);
            if let Some(k) = k {
                used[k] = true;
            }
            ModelEclipse {
                shadow: g.clone(),
                stretch: k.map(|k| stretches[k]),
                thermal: k.is_some(),
                from_ephemeris: true,
            }
        })
        .collect();
    out.sort_by_key(|e| e.shadow.start);
    let unmatched = stretches
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(s, _)| *s)
        .collect();
    (out, unmatched)
}
