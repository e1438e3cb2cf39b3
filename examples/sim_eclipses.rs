//! Eclipse durations and positions of the 1x long-eclipse geometry for given design
//! parameters (a tuning aid for `sim::orbit::LONG_ECLIPSES`; not a test).
//!
//! `sim_eclipses MISS_FRACTION APOGEE_AFTER_REF_DAYS STEEP(0|1) [DAYS]`

use fgmcal::sim::orbit::{self, LongEclipses, Orbit, Orientation};
use fgmcal::time::Tt2000;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let l = LongEclipses {
        miss_fraction: a.get(1).map_or(Ok(0.1), |s| s.parse())?,
        apogee_after_ref_days: a.get(2).map_or(Ok(4.5), |s| s.parse())?,
        steep: a.get(3).is_some_and(|s| s == "1"),
    };
    let days: i64 = a.get(4).map_or(Ok(9), |s| s.parse())?;
    let day = 86_400_000_000_000i64;
    let t0 = Tt2000::parse_utc("2016-07-01T00:00:00Z")?.0;
    let t_ref = t0 + 7 * day / 2;
    let d = orbit::design_with(
        Orientation::Nightside,
        t_ref,
        (t0 - day, t0 + 9 * day),
        Some(l),
    )
    .ok_or("no design")?;
    let o = Orbit::new(&d, &orbit::tetra(1));
    for p in orbit::shadow_passes(&o, t0, t0 + days * day) {
        let k = o.orbit_number(p.start);
        let peri = o.perigee_time(k);
        let u = p.umbra.map_or(0.0, |u| (u.1 - u.0) as f64 / 3.6e12);
        println!(
            "{} total {:.2} h umbra {:.2} h, centre {:.2} h after perigee (apogee at {:.2} h)",
            Tt2000(p.start),
            (p.end - p.start) as f64 / 3.6e12,
            u,
            ((p.start + p.end) / 2 - peri) as f64 / 3.6e12,
            d.period_s / 7200.0
        );
    }
    Ok(())
}
