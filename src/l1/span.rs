//! A stretch of L1 data across day boundaries: an orbit needs samples from two or
//! three daily files, and its aux series from every day that reaches into it.

use super::{read_day, read_day_aux, DayFile, L1Columns, L1Errors, L1Read, L1Warning};
use crate::io::stamp::{read_stable, stamp, FileStamp};
use crate::time::Tt2000;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use std::collections::BTreeMap;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// L1 samples in [t0, t1) and aux samples in [t0 − margin, t1 + margin).
#[derive(Clone, Debug, Default)]
pub struct L1Span {
    pub spacecraft: Option<Spacecraft>,
    pub instrument: Option<Instrument>,
    pub t0: i64,
    pub t1: i64,
    pub sensor1_azimuth_deg: f64,
    /// The series of the span (`span.epoch` through `Deref`).
    pub columns: L1Columns,
    /// The daily files read, in time order.
    pub sources: Vec<PathBuf>,
    pub warnings: Vec<L1Warning>,
    pub n_fill: usize,
    /// Field samples in the files of the days that lie wholly inside [t0, t1).
    pub own_samples: usize,
    /// Of those, samples outside [t0, t1) (none in a file that passed validation).
    pub dropped_outside: usize,
}

impl std::ops::Deref for L1Span {
    type Target = L1Columns;
    fn deref(&self) -> &L1Columns {
        &self.columns
    }
}

impl std::ops::DerefMut for L1Span {
    fn deref_mut(&mut self) -> &mut L1Columns {
        &mut self.columns
    }
}

/// Aux samples: (time, owned by the file's own day, value).
type AuxRows<T> = Vec<(i64, bool, T)>;

fn merge<T: Copy>(rows: &mut AuxRows<T>) -> (Vec<i64>, Vec<T>) {
    // Sort by time, own-day samples first, then keep one sample per time.
    rows.sort_by(|a, b| a.0.cmp(&b.0).then(b.1.cmp(&a.1)));
    rows.dedup_by_key(|r| r.0);
    rows.iter().map(|r| (r.0, r.2)).unzip()
}

/// Which aux samples (hk, sun, state) of one day's file are used: those of its
/// own day, and those of its 10 min margins that fall in a neighbouring day
/// without a file of its own. Within a day that has its own file only that file
/// counts, so that a neighbour's margin that disagrees with it is never
/// interleaved with it (two sun-pulse trains would make a wrong spin phase).
pub struct AuxFilter {
    own: (i64, i64),
    margin: i64,
    prev_has_file: bool,
    next_has_file: bool,
}

impl AuxFilter {
    pub fn new(days: &BTreeMap<NaiveDate, DayFile>, date: NaiveDate, margin_ns: i64) -> Self {
        let own0 = Tt2000::from_date(date).map_or(i64::MIN, |t| t.0);
        let own1 = date
            .succ_opt()
            .and_then(|n| Tt2000::from_date(n).ok())
            .map_or(i64::MAX, |t| t.0);
        let has = |d: Option<NaiveDate>| d.is_some_and(|d| days.contains_key(&d));
        AuxFilter {
            own: (own0, own1),
            margin: margin_ns,
            prev_has_file: has(date.pred_opt()),
            next_has_file: has(date.succ_opt()),
        }
    }

    pub fn keep(&self, t: i64) -> bool {
        let (a, b) = self.own;
        if t >= a && t < b {
            true
        } else if t < a {
            !self.prev_has_file && t >= a.saturating_sub(self.margin)
        } else {
            !self.next_has_file && t < b.saturating_add(self.margin)
        }
    }
}

/// Pulses of one file within another's day should be that day's own pulses too:
/// the first of `margin` (inside the span of `own`) with no own pulse within
/// `PULSE_MATCH_NS`, if any.
fn mismatch(margin: &[i64], own: &[i64]) -> Option<i64> {
    let (Some(&a), Some(&b)) = (own.first(), own.last()) else {
        return None;
    };
    margin.iter().copied().find(|&m| {
        if m < a - PULSE_MATCH_NS || m > b + PULSE_MATCH_NS {
            return false;
        }
        let k = own.partition_point(|&x| x < m);
        let near = [k.checked_sub(1), Some(k)]
            .into_iter()
            .flatten()
            .filter_map(|i| own.get(i))
            .map(|&x| (x - m).abs())
            .min()
            .unwrap_or(i64::MAX);
        near > PULSE_MATCH_NS
    })
}

/// Two files' copies of one sun pulse agree to within this (1 % of a spin).
const PULSE_MATCH_NS: i64 = 200_000_000;

/// Recently read whole days, shared by the spans of one stage: consecutive orbits
/// share the day their boundary falls in, and each would read it again. Entries
/// are keyed by path and [`stamp`](crate::io::stamp::stamp), so a file rewritten
/// since is read afresh; at most `capacity` days are held, the least recently
/// used leaving first.
pub struct DayCache {
    capacity: usize,
    entries: Mutex<VecDeque<(PathBuf, FileStamp, Arc<L1Read>)>>,
}

impl DayCache {
    pub fn new(capacity: usize) -> DayCache {
        DayCache {
            capacity,
            entries: Mutex::new(VecDeque::new()),
        }
    }

    /// The validated day at `path`, from the cache or read (and then kept).
    fn read(&self, path: &Path) -> Result<Arc<L1Read>, L1Errors> {
        if let (Some(st), Ok(mut e)) = (stamp(path), self.entries.lock()) {
            if let Some(i) = e.iter().position(|(p, s, _)| p == path && *s == st) {
                let hit = e.remove(i).expect("index from position");
                let r = Arc::clone(&hit.2);
                e.push_back(hit);
                return Ok(r);
            }
        }
        let (r, st) = read_stable(path, || read_day(path).map(Arc::new))?;
        if let (Some(st), Ok(mut e)) = (st, self.entries.lock()) {
            if self.capacity > 0 {
                e.retain(|(p, _, _)| p != path);
                while e.len() >= self.capacity {
                    e.pop_front();
                }
                e.push_back((path.to_path_buf(), st, Arc::clone(&r)));
            }
        }
        Ok(r)
    }
}

/// Load [t0, t1) from the chosen daily files of one spacecraft and instrument.
/// Days without a file are gaps, not errors; a file that fails validation is an error.
pub fn load_span(
    days: &BTreeMap<NaiveDate, DayFile>,
    t0: Tt2000,
    t1: Tt2000,
    aux_margin_s: f64,
) -> Result<L1Span, L1Errors> {
    load_span_cached(days, t0, t1, aux_margin_s, None)
}

/// [`load_span`], taking whole days from `cache` where it holds them.
pub fn load_span_cached(
    days: &BTreeMap<NaiveDate, DayFile>,
    t0: Tt2000,
    t1: Tt2000,
    aux_margin_s: f64,
    cache: Option<&DayCache>,
) -> Result<L1Span, L1Errors> {
    let margin = (aux_margin_s * 1e9) as i64;
    let mut s = L1Span {
        t0: t0.0,
        t1: t1.0,
        ..Default::default()
    };
    let (Ok(d0), Ok(d1)) = (
        Tt2000(t0.0 - margin).utc_date(),
        Tt2000(t1.0 + margin).utc_date(),
    ) else {
        return Ok(s);
    };
    let mut hk: AuxRows<(f32, f32)> = Vec::new();
    let mut sun: AuxRows<()> = Vec::new();
    let mut st: AuxRows<([f64; 3], [f64; 3])> = Vec::new();
    let mut alpha: Option<f64> = None;
    // Per file: its day's start, its own pulses, its margin pulses (boundary check).
    let mut pulses: Vec<(i64, Vec<i64>, Vec<i64>, PathBuf)> = Vec::new();
    for (date, f) in days.range(d0..=d1) {
        let own0 = Tt2000::from_date(*date).map(|t| t.0).unwrap_or(i64::MIN);
        let own1 = date
            .succ_opt()
            .and_then(|n| Tt2000::from_date(n).ok())
            .map(|t| t.0)
            .unwrap_or(i64::MAX);
        // A day that only the aux margins reach: its field samples (all inside its
        // own day once validated) are not needed, and are most of the file.
        let r = if own1 <= t0.0 || own0 >= t1.0 {
            Arc::new(read_day_aux(&f.path)?)
        } else if let Some(c) = cache {
            c.read(&f.path)?
        } else {
            Arc::new(read_day(&f.path)?)
        };
        let d = &r.day;
        let own = |t: i64| t >= own0 && t < own1;
        s.spacecraft = Some(d.spacecraft);
        s.instrument = Some(d.instrument);
        if let Some(a) = alpha {
            if (a - d.sensor1_azimuth_deg).abs() > 1e-9 {
                s.warnings.push(L1Warning {
                    file: f.path.clone(),
                    variable: "sensor1_azimuth_deg".into(),
                    rule: super::WarnRule::AuxCoverage,
                    detail: format!(
                        "{} differs from {a} of the previous day; the first value is used",
                        d.sensor1_azimuth_deg
                    ),
                });
            }
        } else {
            alpha = Some(d.sensor1_azimuth_deg);
        }
        let lo = d.epoch.partition_point(|&t| t < t0.0);
        let hi = d.epoch.partition_point(|&t| t < t1.0);
        if own0 >= t0.0 && own1 <= t1.0 {
            s.own_samples += d.epoch.len();
            s.dropped_outside += d.epoch.len() - (hi - lo);
        }
        s.n_fill += d.b_123[lo..hi]
            .iter()
            .filter(|b| b.iter().any(|&x| x <= -1e30))
            .count();
        s.epoch.extend_from_slice(&d.epoch[lo..hi]);
        s.b_123.extend_from_slice(&d.b_123[lo..hi]);
        s.range.extend_from_slice(&d.range[lo..hi]);
        let used = AuxFilter::new(days, *date, margin);
        let inside = |t: i64| t >= t0.0 - margin && t < t1.0 + margin && used.keep(t);
        for (i, &t) in d.hk_epoch.iter().enumerate() {
            if inside(t) {
                hk.push((t, own(t), (d.temp_sensor[i], d.temp_electronics[i])));
            }
        }
        for &t in &d.sun_epoch {
            if inside(t) {
                sun.push((t, own(t), ()));
            }
        }
        let (mine, other): (Vec<i64>, Vec<i64>) = d.sun_epoch.iter().partition(|&&t| own(t));
        pulses.push((own0, mine, other, f.path.clone()));
        for (i, &t) in d.state_epoch.iter().enumerate() {
            if inside(t) {
                st.push((t, own(t), (d.pos_gse[i], d.spin_axis_gse[i])));
            }
        }
        s.warnings.extend(r.warnings.iter().cloned());
        s.sources.push(f.path.clone());
    }
    s.sensor1_azimuth_deg = alpha.unwrap_or(0.0);
    let (t, v) = merge(&mut hk);
    s.hk_epoch = t;
    (s.temp_sensor, s.temp_electronics) = v.into_iter().unzip();
    s.sun_epoch = merge(&mut sun).0;
    for w in pulses.windows(2) {
        let ((a0, own_a, margin_a, path_a), (b0, own_b, margin_b, path_b)) = (&w[0], &w[1]);
        let adjacent = matches!(
            (Tt2000(*a0).utc_date(), Tt2000(*b0).utc_date()),
            (Ok(x), Ok(y)) if x.succ_opt() == Some(y)
        );
        if !adjacent || *b0 < t0.0 - margin || *b0 > t1.0 + margin {
            continue;
        }
        let bad = mismatch(margin_a, own_b).or_else(|| mismatch(margin_b, own_a));
        if let Some(t) = bad {
            // Two trains disagree: the interval across the boundary mixes them, and
            // its phase is wrong though its length may look fine. Make it a gap.
            let k = s.sun_epoch.partition_point(|&x| x < *b0);
            let lo = k.saturating_sub(1);
            let hi = (k + 1).min(s.sun_epoch.len());
            s.sun_epoch.drain(lo..hi);
            s.warnings.push(L1Warning {
                file: path_b.clone(),
                variable: "sun_epoch".into(),
                rule: super::WarnRule::NeighbourMismatch,
                detail: format!(
                    "this file and the previous day's ({}) disagree on the sun pulse at {}: \
                     the spin across their boundary is flagged",
                    path_a.display(),
                    Tt2000(t)
                ),
            });
        }
    }
    let (t, v) = merge(&mut st);
    s.state_epoch = t;
    (s.pos_gse, s.spin_axis_gse) = v.into_iter().unzip();
    Ok(s)
}
