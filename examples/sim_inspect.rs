//! Print physical diagnostics of a simulated archive (one spacecraft/instrument).
//! `cargo run --example sim_inspect -- <out> <sc> <inst>`
use fgmcal::l1::read_day;
use fgmcal::sim::{read_events, read_truth_day, truth};
use fgmcal::types::{Instrument, Spacecraft};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(&a[0]);
    let sc: Spacecraft = a[1].parse()?;
    let inst: Instrument = a[2].parse()?;
    let ev = read_events(&truth::events_path(&out.join("truth"), sc, inst))?;
    println!(
        "apogee-Sun angle {:.1} deg",
        ev.parameters.orbit.apogee_sun_angle_deg
    );
    for p in &ev.perigees {
        println!("perigee orbit {} at {}", p.orbit, p.time);
    }
    for e in &ev.eclipses {
        println!(
            "eclipse {} .. {} ({:.2} h)",
            e.start,
            e.end,
            e.duration_s / 3600.0
        );
    }
    for j in &ev.jumps {
        println!(
            "jump {} {:?} orbit {} range {} dO=({:.3},{:.3})",
            j.time, j.cause, j.orbit, j.range, j.d_o1, j.d_o2
        );
    }
    for m in &ev.manoeuvres {
        println!("manoeuvre {} .. {}", m.interval.start, m.interval.end);
    }
    for g in &ev.gaps {
        println!("gap {} {:.0} s", g.start, g.duration_s);
    }
    for g in &ev.active_periods {
        println!(
            "active {} {:.0} min",
            g.interval.start,
            g.interval.duration_s / 60.0
        );
    }
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(out.join("truth").join(sc.to_string()).join(inst.as_str()))?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "nc"))
            .collect();
    files.sort();
    let (mut tmin, mut tmax) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut rmin_ecl, mut rmax_noecl) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut maxdiff_ecl = 0.0f64;
    for f in &files {
        let t = read_truth_day(f)?;
        for k in 0..t.hk_epoch.len() {
            tmin = tmin.min(t.temp_sensor_true[k]);
            tmax = tmax.max(t.temp_sensor_true[k]);
            let r = t.dtemp_dt_true[k];
            if t.hk_eclipse[k] == 1 {
                rmin_ecl = rmin_ecl.min(-r);
                let d = ((t.o12_low[k][0] - t.o12_adiabatic[k][0]).powi(2)
                    + (t.o12_low[k][1] - t.o12_adiabatic[k][1]).powi(2))
                .sqrt();
                maxdiff_ecl = maxdiff_ecl.max(d);
            } else {
                rmax_noecl = rmax_noecl.max(-r);
            }
        }
        let n = t.epoch.len();
        let bmag: Vec<f64> = t
            .b_dmpa
            .iter()
            .map(|b| (b.iter().map(|&x| (x as f64).powi(2)).sum::<f64>()).sqrt())
            .collect();
        let nh = t.range.iter().filter(|&&r| r == 1).count();
        let na = t.active.iter().filter(|&&r| r == 1).count();
        let ns = t.sheath.iter().filter(|&&r| r == 1).count();
        let ne = t.eclipse.iter().filter(|&&r| r == 1).count();
        let bmin = bmag.iter().cloned().fold(f64::INFINITY, f64::min);
        let bmax = bmag.iter().cloned().fold(0.0, f64::max);
        println!(
            "{}: {n} samples, high {nh}, active {na}, sheath {ns}, eclipse {ne}, |B| {bmin:.1}..{bmax:.0} nT, o1 {:.3}..{:.3}",
            t.date,
            t.offsets.iter().map(|o| o[0]).fold(f32::INFINITY, f32::min),
            t.offsets.iter().map(|o| o[0]).fold(f32::NEG_INFINITY, f32::max)
        );
        let l1 = std::path::Path::new(&out)
            .join("l1")
            .join(sc.to_string())
            .join(inst.as_str())
            .join("srvy/l1");
        let _ = l1;
    }
    println!("T {tmin:.2}..{tmax:.2} (range {:.2}) degC", tmax - tmin);
    println!("slowest eclipse cooling {rmin_ecl:.6} degC/s; fastest cooling outside eclipses {rmax_noecl:.6} degC/s");
    println!("max |o - o_A| in eclipse {maxdiff_ecl:.3} nT");
    // L1 read check of the first day.
    let mut l1files = vec![];
    fn walk(p: &std::path::Path, v: &mut Vec<PathBuf>) {
        if let Ok(rd) = std::fs::read_dir(p) {
            for e in rd.flatten() {
                if e.path().is_dir() {
                    walk(&e.path(), v)
                } else if e.path().extension().is_some_and(|x| x == "nc") {
                    v.push(e.path())
                }
            }
        }
    }
    walk(
        &out.join("l1").join(sc.to_string()).join(inst.as_str()),
        &mut l1files,
    );
    l1files.sort();
    for f in &l1files {
        match read_day(f) {
            Ok(r) => println!(
                "{}: ok, {} warnings {:?}, fill {}",
                f.display(),
                r.warnings.len(),
                r.warnings.iter().map(|w| w.rule).collect::<Vec<_>>(),
                r.n_fill
            ),
            Err(e) => println!("{}: ERR {e}", f.display()),
        }
    }
    Ok(())
}
