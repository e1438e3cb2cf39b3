//! The shared context of a run: its days, the orbit design, the background field
//! and its activity, and the progress count.

use super::config::{Phase, SimConfig, SimError};
use super::field::FieldModel;
use super::fluct::{self, ActivePeriod, WavePacket};
use super::orbit::{self, Orbit, OrbitDesign, Orientation};
use super::{sorted_unique, DAY_NS, NS};
use crate::time::Tt2000;
use chrono::NaiveDate;
use std::path::PathBuf;
use std::sync::atomic::AtomicU64;

/// Shared context of a run.
pub(super) struct Run<'a> {
    pub(super) cfg: &'a SimConfig,
    pub(super) l1_root: PathBuf,
    pub(super) truth_root: PathBuf,
    pub(super) t_start: i64,
    pub(super) t_end: i64,
    pub(super) day_t: Vec<i64>,
    pub(super) dates: Vec<NaiveDate>,
    pub(super) ut_offset: i64,
    pub(super) design: OrbitDesign,
    pub(super) field: FieldModel,
    pub(super) actives: Vec<ActivePeriod>,
    pub(super) waves: Vec<WavePacket>,
    pub(super) total: u64,
    pub(super) done: AtomicU64,
    pub(super) progress: &'a (dyn Fn(u64, u64) + Sync),
}

impl<'a> Run<'a> {
    /// The context of a run of a checked `cfg` (`total` is set once planned).
    pub(super) fn new(
        cfg: &'a SimConfig,
        progress: &'a (dyn Fn(u64, u64) + Sync),
    ) -> Result<Run<'a>, SimError> {
        let dates: Vec<NaiveDate> = (0..=cfg.days as u64)
            .map(|d| {
                cfg.start
                    .checked_add_days(chrono::Days::new(d))
                    .ok_or_else(|| SimError::Config(format!("start + {d} days overflows")))
            })
            .collect::<Result<_, _>>()?;
        let day_t: Vec<i64> = dates
            .iter()
            .map(|&d| Tt2000::from_date(d).map(|t| t.0))
            .collect::<Result<_, _>>()?;
        let t_start = day_t[0];
        let t_end = day_t[cfg.days as usize];
        let unix = cfg
            .start
            .and_time(chrono::NaiveTime::MIN)
            .and_utc()
            .timestamp();
        let ut_offset = t_start - (unix - 946_728_000) * NS;
        let t_ref = t_start + 7 * DAY_NS / 2;
        let horizon = (t_start - DAY_NS, t_end.max(t_start + 8 * DAY_NS) + DAY_NS);
        let orientation = match cfg.phase {
            Phase::P1a => Orientation::Dayside,
            Phase::P1x => Orientation::Nightside,
        };
        let long = cfg.realism.long_eclipses.then(|| orbit::LongEclipses {
            apogee_after_ref_days: cfg
                .scenario
                .eclipse_peak_day
                .map_or(orbit::LONG_ECLIPSES.apogee_after_ref_days, |d| {
                    d - (t_ref - t_start) as f64 / DAY_NS as f64
                }),
            ..orbit::LONG_ECLIPSES
        });
        let design =
            orbit::design_with(orientation, t_ref, horizon, long).ok_or_else(|| SimError::Design {
                phase: cfg.phase,
                start: cfg.start,
                detail:
                    "no apogee direction within the 28° inclination keeps the track out of the umbra"
                        .into(),
            })?;
        let field = FieldModel::generate(cfg.seed, t_start);
        let mut actives = fluct::active_periods(cfg.seed, t_start, -1, cfg.days as i64 + 1);
        if !cfg.scenario.storms.is_empty() {
            let first = Orbit::new(
                &design,
                &orbit::tetra(sorted_unique(&cfg.spacecraft)[0].number()),
            );
            let ecl: Vec<(i64, i64)> = if cfg.realism.penumbra {
                orbit::shadow_passes(&first, t_start - DAY_NS, t_end + DAY_NS)
                    .iter()
                    .map(|p| (p.start, p.end))
                    .collect()
            } else {
                orbit::eclipses(&first, t_start - DAY_NS, t_end + DAY_NS)
            };
            actives.extend(cfg.scenario.active_periods(&ecl, t_start, t_end));
            actives.sort_by_key(|p| p.start_tt2000);
        }
        let waves = if cfg.realism.waves {
            fluct::wave_packets(cfg.seed, &actives)
        } else {
            Vec::new()
        };
        Ok(Run {
            cfg,
            l1_root: cfg.out.join("l1"),
            truth_root: cfg.out.join("truth"),
            t_start,
            t_end,
            day_t,
            dates,
            ut_offset,
            design,
            field,
            actives,
            waves,
            total: 0,
            done: AtomicU64::new(0),
            progress,
        })
    }
}
