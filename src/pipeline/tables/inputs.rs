//! What the fits of a span read from the archive: the runs of low-range samples, the
//! partial orbits at its ends, and (read once for all its blocks) the offsets with
//! B_z, the jump candidates, the housekeeping and the eclipses.

use crate::l1::{read_epoch_range, read_hk, read_sun, AuxFilter, DayFile};
use crate::orbit::Orbit;
use crate::pipeline::offsets_orbit::orbit_offsets;
use crate::pipeline::plan::OrbitPlan;
use crate::pipeline::spincal_orbit::OrbitSpan;
use crate::pipeline::{InstrumentJob, PipelineError};
use crate::products::dynoff::OrbitOffsets;
use crate::table::coverage::{sample_runs, SampleRun};
use crate::table::CalTable;
use crate::tempmodel::{self, OffsetSample};
use crate::time::Tt2000;
use crate::types::FieldRange;
use chrono::NaiveDate;
use std::collections::BTreeMap;

/// The days whose files can hold samples in [a, b) (all samples lie inside their
/// file's UTC day), with a margin of `m` ns for the aux series.
pub(super) fn days_in(
    days: &BTreeMap<NaiveDate, DayFile>,
    a: i64,
    b: i64,
    m: i64,
) -> impl Iterator<Item = (&NaiveDate, &DayFile)> {
    let d0 = Tt2000(a.saturating_sub(m)).utc_date().ok();
    let d1 = Tt2000(b.saturating_add(m)).utc_date().ok();
    days.iter()
        .filter(move |(d, _)| d0.is_none_or(|x| **d >= x) && d1.is_none_or(|x| **d <= x))
}

/// The sample times (both ranges) of one day inside [a, b).
fn epochs(f: &DayFile, a: i64, b: i64) -> Result<Vec<i64>, PipelineError> {
    let (e, _) = read_epoch_range(&f.path)?;
    Ok(e.into_iter().filter(|&t| t >= a && t < b).collect())
}

/// The low-range sample times of one day inside [a, b).
pub(super) fn low_epochs(f: &DayFile, a: i64, b: i64) -> Result<Vec<i64>, PipelineError> {
    let (e, r) = read_epoch_range(&f.path)?;
    Ok(e.into_iter()
        .zip(r)
        .filter(|&(t, r)| r == 0 && t >= a && t < b)
        .map(|(t, _)| t)
        .collect())
}

/// The runs of low-range samples of `span_days` inside [a, b): those the orbits'
/// offsets recorded, and, for the times no orbit with runs covers (the ends of the
/// span, products written before runs were recorded), from the L1 files.
pub(super) fn low_range_runs(
    span_days: &[(&NaiveDate, &DayFile)],
    offsets: &[OrbitOffsets],
    extra: &[OrbitOffsets],
    a: i64,
    b: i64,
) -> Result<Vec<SampleRun>, PipelineError> {
    let mut runs: Vec<SampleRun> = Vec::new();
    let mut covered: Vec<(i64, i64)> = Vec::new();
    for o in offsets.iter().chain(extra) {
        if let Some(r) = &o.low_runs {
            covered.push((o.orbit_start, o.orbit_end));
            runs.extend(r.iter().filter(|r| r.first >= a && r.last < b));
        }
    }
    covered.sort_unstable();
    let inside = |t: i64| {
        let k = covered.partition_point(|c| c.0 <= t);
        k > 0 && t < covered[k - 1].1
    };
    for (d, f) in span_days {
        let (day0, day1) = day_bounds(**d);
        // A day wholly inside orbits with runs needs no read.
        let whole = {
            let k = covered.partition_point(|c| c.0 <= day0.max(a));
            k > 0 && covered[k - 1].1 >= day1.min(b)
        };
        if whole || (covered.len() > 1 && all_covered(&covered, day0.max(a), day1.min(b))) {
            continue;
        }
        let (e, r) = read_epoch_range(&f.path)?;
        let (e, r): (Vec<i64>, Vec<u8>) = e
            .into_iter()
            .zip(r)
            .filter(|&(t, _)| t >= a && t < b && !inside(t))
            .unzip();
        runs.extend(sample_runs(&e, &r, 0));
    }
    runs.sort_by_key(|r| r.first);
    Ok(runs)
}

/// Whether the union of the sorted, disjoint intervals covers [a, b).
fn all_covered(c: &[(i64, i64)], a: i64, b: i64) -> bool {
    let mut t = a;
    for &(x, y) in c {
        if x > t {
            break;
        }
        t = t.max(y);
        if t >= b {
            return true;
        }
    }
    t >= b
}

/// TT2000 of the start of a day and of the next.
pub(super) fn day_bounds(d: NaiveDate) -> (i64, i64) {
    let a = Tt2000::from_date(d).map_or(i64::MIN, |t| t.0);
    let b = d
        .succ_opt()
        .and_then(|x| Tt2000::from_date(x).ok())
        .map_or(i64::MAX, |t| t.0);
    (a, b)
}

/// The partial orbits of the span before the first and after the last whole orbit
/// of `plan`, where they hold more than an hour of samples: from the first sample of
/// the span to the first perigee, from the last perigee to the last sample.
pub fn partial_orbits(
    days: &BTreeMap<NaiveDate, DayFile>,
    plan: &OrbitPlan,
    limit: Option<(i64, i64)>,
) -> Result<Vec<Orbit>, PipelineError> {
    let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
    let span_days: Vec<(&NaiveDate, &DayFile)> = days_in(days, lim0, lim1, 0).collect();
    let (Some(first), Some(last)) = (plan.orbits.first(), plan.orbits.last()) else {
        return Ok(Vec::new());
    };
    // The span of the samples: the first sample of the first day with any and the
    // last of the last (the contract keeps every sample inside its file's day).
    let (mut t_first, mut t_last) = (i64::MAX, i64::MIN);
    for (_, f) in &span_days {
        if let Some(&a) = epochs(f, lim0, lim1)?.first() {
            t_first = a;
            break;
        }
    }
    for (_, f) in span_days.iter().rev() {
        if let Some(&b) = epochs(f, lim0, lim1)?.last() {
            t_last = b;
            break;
        }
    }
    const MIN_PARTIAL_NS: i64 = 3_600_000_000_000;
    let mut parts = Vec::new();
    if first.start_tt2000_ns.saturating_sub(t_first) > MIN_PARTIAL_NS {
        parts.push(Orbit {
            number: first.number - 1,
            start_tt2000_ns: t_first,
            end_tt2000_ns: first.start_tt2000_ns,
        });
    }
    if t_last.saturating_sub(last.end_tt2000_ns) > MIN_PARTIAL_NS {
        parts.push(Orbit {
            number: last.number + 1,
            start_tt2000_ns: last.end_tt2000_ns,
            end_tt2000_ns: t_last + 1,
        });
    }
    Ok(parts)
}

/// The plan's orbits and the partial end orbits (`given_extra`'s, or found from the
/// span's first and last samples), in time order: the orbits the blocks are cut from.
pub(super) fn span_orbits(
    job: &InstrumentJob,
    plan: &OrbitPlan,
    limit: Option<(i64, i64)>,
    given_extra: Option<&[OrbitOffsets]>,
) -> Result<Vec<Orbit>, PipelineError> {
    let mut orbits: Vec<Orbit> = plan.orbits.clone();
    match given_extra {
        Some(x) => orbits.extend(x.iter().map(|x| Orbit {
            number: x.orbit,
            start_tt2000_ns: x.orbit_start,
            end_tt2000_ns: x.orbit_end,
        })),
        None => orbits.extend(partial_orbits(job.days, plan, limit)?),
    }
    orbits.sort_by_key(|o| o.start_tt2000_ns);
    Ok(orbits)
}

/// What every fit of a span takes from the archive, read once: a block's fit takes
/// the part of its orbits. Each item is local (a sample's B_z, an orbit's spin-period
/// steps, a day's housekeeping), so a block's part is what reading it alone gives.
pub(super) struct SpanInputs {
    /// The plan's orbits and the partial end orbits, in time order.
    pub(super) orbits: Vec<Orbit>,
    /// Dynamic offsets of the partial orbits.
    pub(super) extra: Vec<OrbitOffsets>,
    /// Candidate jump times inside each orbit of `orbits`.
    pub(super) candidates: Vec<Vec<i64>>,
    /// The offset samples of each orbit (the offsets, then the partial orbits'), by
    /// orbit number, with B_z.
    pub(super) samples: Vec<(i64, Vec<OffsetSample>)>,
    /// Housekeeping T_S of each day of the span (and a day around it), as load_span
    /// takes them: a neighbour's margin never interleaves a day's own.
    pub(super) hk: BTreeMap<NaiveDate, (Vec<i64>, Vec<f32>)>,
    /// The eclipses along the ephemeris of the orbits.
    pub(super) eclipses: Vec<crate::shadow::Eclipse>,
    /// Each read orbit's in-flight parameters, in time order.
    pub(super) in_flight: Vec<OrbitSpan>,
    /// (interval centre, RMS despun spin-plane field nT) of the read orbits'
    /// low-range intervals with harmonics, sorted.
    pub(super) bperp: Vec<(i64, f64)>,
}

impl SpanInputs {
    /// What the fits of the orbits `need` marks (aligned with [`span_orbits`]; None:
    /// all) take; the other orbits are listed but not read.
    pub(super) fn read(
        job: &InstrumentJob,
        plan: &OrbitPlan,
        offsets: &[OrbitOffsets],
        prior: &CalTable,
        limit: Option<(i64, i64)>,
        given_extra: Option<&[OrbitOffsets]>,
        need: Option<&[bool]>,
    ) -> Result<SpanInputs, PipelineError> {
        let (days, cfg) = (job.days, job.cfg);
        let (lim0, lim1) = limit.unwrap_or((i64::MIN, i64::MAX));
        let orbits = span_orbits(job, plan, limit, given_extra)?;
        let needed = |i: usize| need.is_none_or(|m| m.get(i).copied().unwrap_or(false));
        let wanted: Vec<i64> = (0..orbits.len())
            .filter(|&i| needed(i))
            .map(|i| orbits[i].number)
            .collect();
        // The partial orbits before the first and after the last perigee get their
        // dynamic offsets too, so the model (and its jumps) covers the whole archive.
        let extra: Vec<OrbitOffsets> = match given_extra {
            Some(x) => x.to_vec(),
            None => partial_orbits(days, plan, limit)?
                .iter()
                .filter(|o| wanted.contains(&o.number))
                .filter_map(|o| orbit_offsets(days, prior, o, cfg, None).ok())
                .map(|run| run.offsets)
                .collect(),
        };
        // Candidate jump times inside orbits: steps of the spin period in the sun
        // pulses, read an orbit at a time.
        let mut candidates = Vec::with_capacity(orbits.len());
        for (i, o) in orbits.iter().enumerate() {
            if !needed(i) {
                candidates.push(Vec::new());
                continue;
            }
            let (a, b) = (o.start_tt2000_ns, o.end_tt2000_ns);
            let mut sun = Vec::new();
            for (_, f) in days_in(days, a, b, 0) {
                sun.extend(read_sun(&f.path)?.into_iter().filter(|&t| t >= a && t < b));
            }
            sun.sort_unstable();
            sun.dedup();
            candidates.push(
                tempmodel::spin::spin_period_steps(
                    &sun,
                    cfg.tempmodel.spin_step_half,
                    cfg.tempmodel.spin_step_min_rel,
                )
                .into_iter()
                .filter(|&t| t > a && t < b)
                .collect(),
            );
        }
        let mut read: Vec<&OrbitOffsets> = offsets
            .iter()
            .chain(extra.iter())
            .filter(|o| wanted.contains(&o.orbit))
            .collect();
        read.sort_by_key(|o| o.orbit_start);
        let mut in_flight = in_flight_spans(&read, prior, cfg.spincal);
        in_flight.sort_by_key(|o| o.start);
        let mut bperp: Vec<(i64, f64)> = read
            .iter()
            .flat_map(|o| o.rows.iter())
            .filter(|r| r.range == FieldRange::Low.code())
            .filter_map(|r| r.harmonics.map(|h| (r.t_center, h.bperp_nt)))
            .collect();
        bperp.sort_by_key(|x| x.0);
        let mut all: Vec<OffsetSample> = Vec::new();
        let mut groups: Vec<(i64, usize)> = Vec::new();
        for o in offsets
            .iter()
            .chain(extra.iter())
            .filter(|o| wanted.contains(&o.orbit))
        {
            groups.push((o.orbit, o.rows.len()));
            all.extend(o.rows.iter().map(|r| OffsetSample {
                t: r.t_center,
                t_start: r.t_start,
                t_end: r.t_end,
                orbit: r.orbit,
                o: r.o,
                sigma: r.sigma,
                temp: r.temp_sensor,
                dtdt: r.dtemp_dt,
                good: r.good,
                roi: r.roi,
                bz: f64::NAN,
            }));
        }
        crate::pipeline::edges::fill_bz(days, prior, &mut all)?;
        let mut rest = all.into_iter();
        let samples = groups
            .into_iter()
            .map(|(n, len)| (n, rest.by_ref().take(len).collect()))
            .collect();
        const DAY_NS: i64 = 86_400_000_000_000;
        // The span of the orbits read, and a day around it for the smoothing windows.
        let (t_first, t_last) =
            (0..orbits.len())
                .filter(|&i| needed(i))
                .fold((i64::MAX, i64::MIN), |(a, b), i| {
                    (
                        a.min(orbits[i].start_tt2000_ns),
                        b.max(orbits[i].end_tt2000_ns),
                    )
                });
        let mut hk = BTreeMap::new();
        for (date, f) in days_in(
            days,
            lim0.max(t_first.saturating_sub(DAY_NS)),
            lim1.min(t_last.saturating_add(DAY_NS)),
            DAY_NS,
        ) {
            let (t, v) = read_hk(&f.path)?;
            let keep = AuxFilter::new(days, *date, 600_000_000_000);
            let (t, v): (Vec<i64>, Vec<f32>) =
                t.into_iter().zip(v).filter(|&(x, _)| keep.keep(x)).unzip();
            hk.insert(*date, (t, v));
        }
        // The eclipses of the orbits' span, 3 days wider than what a fit keeps of
        // them (fit_on), within the whole span: as a read of every orbit gives them.
        let (g0, g1) = (
            orbits.first().map_or(i64::MAX, |o| o.start_tt2000_ns),
            orbits.last().map_or(i64::MIN, |o| o.end_tt2000_ns),
        );
        let (e0, e1) = if need.is_some() {
            (
                g0.max(t_first.saturating_sub(3 * DAY_NS)),
                g1.min(t_last.saturating_add(3 * DAY_NS)),
            )
        } else {
            (g0, g1)
        };
        let eclipses = if e0 < e1 {
            crate::pipeline::edges::eclipses_in(days, e0, e1, cfg)?
        } else {
            Vec::new()
        };
        Ok(SpanInputs {
            orbits,
            extra,
            candidates,
            samples,
            hk,
            eclipses,
            in_flight,
            bperp,
        })
    }
}

/// Each orbit's in-flight values of the low range, from its harmonics and those of
/// its neighbours within `cfg.window_orbits` (the parameters change slowly; one
/// orbit alone leaves U3 with a σ of about 1e-5, docs/spin-harmonics.md §7).
fn in_flight_spans(
    read: &[&OrbitOffsets],
    prior: &CalTable,
    cfg: crate::spincal::SpinCalConfig,
) -> Vec<OrbitSpan> {
    let within = |k: usize, n: usize| -> Vec<crate::offsets::IntervalRow> {
        let (o, half) = (read[k], n.saturating_sub(1) / 2);
        read.iter()
            .filter(|q| q.orbit.abs_diff(o.orbit) as usize <= half)
            .flat_map(|q| q.rows.iter().cloned())
            .collect()
    };
    (0..read.len())
        .map(|k| {
            let o = read[k];
            let rows = within(k, cfg.window_orbits);
            let slope_rows = within(k, cfg.slope_window_orbits.max(cfg.window_orbits));
            OrbitSpan::of_rows(
                &rows,
                &slope_rows,
                prior,
                (o.orbit_start, o.orbit_end),
                &cfg,
            )
        })
        .collect()
}
