//! A stretch of L1 data across day boundaries: an orbit needs samples from two or
//! three daily files, and its aux series from every day that reaches into it.

use super::{read_day, DayFile, L1Errors, L1Warning};
use crate::time::Tt2000;
use crate::types::{Instrument, Spacecraft};
use chrono::NaiveDate;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// L1 samples in [t0, t1) and aux samples in [t0 − margin, t1 + margin).
#[derive(Clone, Debug, Default)]
pub struct L1Span {
    pub spacecraft: Option<Spacecraft>,
    pub instrument: Option<Instrument>,
    pub t0: i64,
    pub t1: i64,
    pub sensor1_azimuth_deg: f64,
    pub epoch: Vec<i64>,
    pub b_123: Vec<[f32; 3]>,
    pub range: Vec<u8>,
    pub hk_epoch: Vec<i64>,
    pub temp_sensor: Vec<f32>,
    pub temp_electronics: Vec<f32>,
    pub sun_epoch: Vec<i64>,
    pub state_epoch: Vec<i64>,
    pub pos_gse: Vec<[f64; 3]>,
    pub spin_axis_gse: Vec<[f64; 3]>,
    /// The daily files read, in time order.
    pub sources: Vec<PathBuf>,
    pub warnings: Vec<L1Warning>,
    pub n_fill: usize,
}

/// Aux samples: (time, owned by the file's own day, value).
type AuxRows<T> = Vec<(i64, bool, T)>;

fn merge<T: Copy>(rows: &mut AuxRows<T>) -> (Vec<i64>, Vec<T>) {
    // Sort by time, own-day samples first, then keep one sample per time.
    rows.sort_by(|a, b| a.0.cmp(&b.0).then(b.1.cmp(&a.1)));
    rows.dedup_by_key(|r| r.0);
    rows.iter().map(|r| (r.0, r.2)).unzip()
}

/// Load [t0, t1) from the chosen daily files of one spacecraft and instrument.
/// Days without a file are gaps, not errors; a file that fails validation is an error.
pub fn load_span(
    days: &BTreeMap<NaiveDate, DayFile>,
    t0: Tt2000,
    t1: Tt2000,
    aux_margin_s: f64,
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
    for (date, f) in days.range(d0..=d1) {
        let r = read_day(&f.path)?;
        let d = r.day;
        let own0 = Tt2000::from_date(*date).map(|t| t.0).unwrap_or(i64::MIN);
        let own1 = date
            .succ_opt()
            .and_then(|n| Tt2000::from_date(n).ok())
            .map(|t| t.0)
            .unwrap_or(i64::MAX);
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
        s.n_fill += d.b_123[lo..hi]
            .iter()
            .filter(|b| b.iter().any(|&x| x <= -1e30))
            .count();
        s.epoch.extend_from_slice(&d.epoch[lo..hi]);
        s.b_123.extend_from_slice(&d.b_123[lo..hi]);
        s.range.extend_from_slice(&d.range[lo..hi]);
        let inside = |t: i64| t >= t0.0 - margin && t < t1.0 + margin;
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
        for (i, &t) in d.state_epoch.iter().enumerate() {
            if inside(t) {
                st.push((t, own(t), (d.pos_gse[i], d.spin_axis_gse[i])));
            }
        }
        s.warnings.extend(r.warnings);
        s.sources.push(f.path.clone());
    }
    s.sensor1_azimuth_deg = alpha.unwrap_or(0.0);
    let (t, v) = merge(&mut hk);
    s.hk_epoch = t;
    (s.temp_sensor, s.temp_electronics) = v.into_iter().unzip();
    s.sun_epoch = merge(&mut sun).0;
    let (t, v) = merge(&mut st);
    s.state_epoch = t;
    (s.pos_gse, s.spin_axis_gse) = v.into_iter().unzip();
    Ok(s)
}
