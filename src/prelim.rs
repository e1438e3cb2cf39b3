//! The original method (the preliminary calibration behind L2pre): per orbit, the
//! mean of the good dynamic offsets in the region of interest; with fewer than a
//! minimum count, the previous orbit's value (the prior's for the first orbit).

use crate::offsets::IntervalRow;
use crate::sensor::CalParams;
use crate::table::{CalRow, CalTable};
use crate::time::Tt2000;
use crate::types::FieldRange;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrelimConfig {
    /// Fewest good ROI intervals for an orbit's own mean.
    pub min_intervals: usize,
}

impl Default for PrelimConfig {
    fn default() -> Self {
        PrelimConfig { min_intervals: 5 }
    }
}

/// Where an orbit's value came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    Own,
    PreviousOrbit,
    Prior,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct OrbitConstant {
    pub orbit: i64,
    pub start: i64,
    pub o: [f64; 2],
    pub n_good: usize,
    pub source: Source,
}

/// Orbit-constant offsets for orbits given as (number, start) in time order.
pub fn orbit_constant(
    orbits: &[(i64, i64)],
    rows: &[IntervalRow],
    prior_o: [f64; 2],
    cfg: &PrelimConfig,
) -> Vec<OrbitConstant> {
    let mut prev = (prior_o, Source::Prior);
    orbits
        .iter()
        .map(|&(orbit, start)| {
            let good: Vec<&IntervalRow> = rows
                .iter()
                .filter(|r| {
                    r.orbit == orbit && r.good && r.roi && r.o.iter().all(|x| x.is_finite())
                })
                .collect();
            let n = good.len();
            let (o, source) = if n >= cfg.min_intervals.max(1) {
                let m = |k: usize| good.iter().map(|r| r.o[k]).sum::<f64>() / n as f64;
                ([m(0), m(1)], Source::Own)
            } else if prev.1 == Source::Prior {
                (prev.0, Source::Prior)
            } else {
                (prev.0, Source::PreviousOrbit)
            };
            prev = (
                o,
                if source == Source::Prior {
                    Source::Prior
                } else {
                    Source::Own
                },
            );
            OrbitConstant {
                orbit,
                start,
                o,
                n_good: n,
                source,
            }
        })
        .collect()
}

/// The preliminary table: one low-range row per orbit (step semantics), the other
/// parameters and the high range from the prior row in force at each orbit start.
pub fn table(
    prior: &CalTable,
    values: &[OrbitConstant],
    header: Vec<(String, String)>,
) -> CalTable {
    let mut rows = Vec::new();
    for v in values {
        let base: CalParams = prior
            .row_at_or_first(FieldRange::Low, Tt2000(v.start))
            .map(|r| r.params)
            .unwrap_or(CalParams::IDENTITY);
        let mut p = base;
        p.o[0] = v.o[0];
        p.o[1] = v.o[1];
        rows.push(CalRow {
            valid_from: Tt2000(v.start),
            range: FieldRange::Low,
            params: p,
            sigma: None,
        });
    }
    rows.extend(prior.rows_of(FieldRange::High).cloned());
    CalTable { header, rows }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(orbit: i64, o: f64, good: bool, roi: bool) -> IntervalRow {
        IntervalRow {
            t_center: 0,
            t_start: 0,
            t_end: 0,
            o: [o, -o],
            sigma: [0.01; 2],
            good,
            reason: 0,
            temp_sensor: 0.0,
            dtemp_dt: 0.0,
            orbit,
            roi,
            range: 0,
            n_samples: 0,
            n_spins: 0,
            harmonics: None,
        }
    }

    #[test]
    fn mean_of_good_roi_and_fallback() {
        let mut rows = vec![];
        for k in 0..6 {
            rows.push(row(1, 1.0 + k as f64 * 0.1, true, true));
        }
        rows.push(row(1, 99.0, false, true));
        rows.push(row(1, 99.0, true, false));
        rows.push(row(2, 5.0, true, true));
        let v = orbit_constant(
            &[(0, 0), (1, 10), (2, 20)],
            &rows,
            [0.3, 0.4],
            &PrelimConfig::default(),
        );
        assert_eq!((v[0].o, v[0].source), ([0.3, 0.4], Source::Prior));
        assert!((v[1].o[0] - 1.25).abs() < 1e-12 && v[1].source == Source::Own && v[1].n_good == 6);
        assert_eq!((v[2].o, v[2].source), (v[1].o, Source::PreviousOrbit));
    }
}
