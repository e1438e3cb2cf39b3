//! The L1 value rules (`validate_day`) on days built from arbitrary bytes: any
//! lengths, times (fill values, extremes, disorder) and values (NaN, ±inf,
//! fill). Errors are fine; a panic (overflow, index) is a finding.
#![no_main]

use chrono::NaiveDate;
use fgmcal::l1::{validate_day, L1Columns, L1Day};
use fgmcal::types::{Instrument, Spacecraft, Version};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

/// Reads numbers from the input, 0 once it is used up.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0u8; N];
        let n = N.min(self.0.len());
        b[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        b
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn len(&mut self) -> usize {
        (self.u8() as usize) * 4
    }
    /// Times: near the day's start (so that the rules are exercised) or raw.
    fn time(&mut self, t0: i64) -> i64 {
        let raw = i64::from_le_bytes(self.take());
        if raw & 1 == 0 {
            t0 + (raw >> 1) % 100_000_000_000_000
        } else {
            raw
        }
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let date = NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let t0 = fgmcal::time::Tt2000::from_date(date).unwrap().0;
    let (n, nh, ns, nst) = (b.len(), b.len(), b.len(), b.len());
    let sorted = b.u8() & 1 == 1;
    let series = |b: &mut Bytes, n: usize| {
        let mut v: Vec<i64> = (0..n).map(|_| b.time(t0)).collect();
        if sorted {
            v.sort_unstable();
        }
        v
    };
    let epoch = series(&mut b, n);
    let hk_epoch = series(&mut b, nh);
    let sun_epoch = series(&mut b, ns);
    let state_epoch = series(&mut b, nst);
    // Companion series may differ in length from their times (a rule too).
    let (m, mh, mst) = (
        n.saturating_sub((b.u8() % 2) as usize),
        nh.saturating_sub((b.u8() % 2) as usize),
        nst.saturating_sub((b.u8() % 2) as usize),
    );
    let day = L1Day {
        spacecraft: Spacecraft::new(1).unwrap(),
        instrument: Instrument::Afg,
        date,
        version: Version(1, 0, 0),
        sensor1_azimuth_deg: b.f64(),
        source: String::new(),
        columns: L1Columns {
            b_123: (0..m).map(|_| [b.f32(), b.f32(), b.f32()]).collect(),
            range: (0..m).map(|_| b.u8() % 3).collect(),
            temp_sensor: (0..mh).map(|_| b.f32()).collect(),
            temp_electronics: (0..mh).map(|_| b.f32()).collect(),
            pos_gse: (0..mst).map(|_| [b.f64(), b.f64(), b.f64()]).collect(),
            spin_axis_gse: (0..mst).map(|_| [b.f64(), b.f64(), b.f64()]).collect(),
            epoch,
            hk_epoch,
            sun_epoch,
            state_epoch,
        },
    };
    let _ = validate_day(Path::new("fuzz.nc"), &day);
});
