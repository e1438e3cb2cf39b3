//! A simulated 1x week (eclipse season) and a 1a week: eclipses, temperatures, both
//! offset branches and their −0.0005 °C/s separation, jumps, active periods whose
//! compressional power reaches the spin frequency, data gaps.

use crate::support;

use fgmcal::l1::{read_day, B123_FILL};
use fgmcal::sim::instrument::JumpCause;
use fgmcal::sim::{read_events, read_truth_day, truth, Phase, TruthDay, TruthEvents};
use fgmcal::types::{Instrument, Spacecraft};
use support::sim::*;

const THRESHOLD: f64 = -0.0005;

fn load(
    phase: Phase,
    sc: u8,
    inst: Instrument,
) -> (
    tempfile::TempDir,
    TruthEvents,
    Vec<TruthDay>,
    Vec<fgmcal::l1::L1Day>,
) {
    let dir = tempfile::tempdir().unwrap();
    let c = cfg(dir.path(), phase, "2016-07-01", 7, &[sc], &[inst]);
    let s = run(&c);
    let scn = Spacecraft::new(sc).unwrap();
    let root = dir.path().join("truth");
    let ev = read_events(&truth::events_path(&root, scn, inst)).unwrap();
    let mut days = Vec::new();
    let mut l1 = Vec::new();
    for p in nc_files(&s) {
        let d = read_day(&p).unwrap_or_else(|e| panic!("{e}")).day;
        days.push(read_truth_day(&truth::truth_path(&root, scn, inst, d.date)).unwrap());
        l1.push(d);
    }
    assert_eq!(days.len(), 7);
    (dir, ev, days, l1)
}

/// Amplitude (nT) of the spin-frequency line of |B| in each 15-min block of uniformly
/// spaced low-range ROI samples, with the block's "active" flag.
fn spin_line_blocks(days: &[TruthDay], l1: &[fgmcal::l1::L1Day]) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    for (t, d) in days.iter().zip(l1) {
        let n = t.epoch.len();
        let mut a = 0;
        while a < n {
            let t0 = t.epoch[a];
            let mut b = a;
            while b + 1 < n
                && t.epoch[b + 1] - t0 < 900_000_000_000
                && t.epoch[b + 1] - t.epoch[b] == 500_000_000
            {
                b += 1;
            }
            if b - a + 1 >= 1790
                && t.range[a..=b].iter().all(|&r| r == 0)
                && t.sheath[a..=b].iter().all(|&s| s == 0)
            {
                // Spin frequency from the sun pulses.
                let k = d.sun_epoch.partition_point(|&p| p <= t0);
                let f = 1e9 / (d.sun_epoch[k] - d.sun_epoch[k - 1]) as f64;
                let (mut c, mut s, mut m) = (0.0, 0.0, 0.0);
                let mags: Vec<f64> = (a..=b)
                    .map(|i| {
                        t.b_dmpa[i]
                            .iter()
                            .map(|&x| (x as f64).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    })
                    .collect();
                let mean = mags.iter().sum::<f64>() / mags.len() as f64;
                for (j, i) in (a..=b).enumerate() {
                    let ph = 2.0 * std::f64::consts::PI * f * (t.epoch[i] - t0) as f64 * 1e-9;
                    c += (mags[j] - mean) * ph.cos();
                    s += (mags[j] - mean) * ph.sin();
                    m += 1.0;
                }
                let amp = 2.0 * (c * c + s * s).sqrt() / m;
                let active = t.active[a..=b].contains(&1);
                out.push((amp, active));
            }
            a = b + 1;
        }
    }
    out
}

#[test]
fn phase_1x_week() {
    let (_dir, ev, days, l1) = load(Phase::P1x, 1, Instrument::Afg);
    // Eclipses: one per orbit near apogee, at most 3.5 h.
    assert!(ev.eclipses.len() >= 6, "{} eclipses", ev.eclipses.len());
    for e in &ev.eclipses {
        assert!(
            e.duration_s > 600.0 && e.duration_s <= 3.5 * 3600.0,
            "{} {:.0} s",
            e.start,
            e.duration_s
        );
    }
    let n_ecl: usize = days
        .iter()
        .map(|d| d.eclipse.iter().filter(|&&e| e == 1).count())
        .sum();
    assert!(n_ecl > 10_000);
    // Temperature: ~25 °C range; the −0.0005 °C/s threshold separates eclipse cooling
    // from the adiabatic pattern exactly.
    let (mut tmin, mut tmax) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut n_fast, mut n_branch) = (0, 0);
    let mut max_dev_adiabatic: f64 = 0.0;
    for d in &days {
        for k in 0..d.hk_epoch.len() {
            let (t, r) = (d.temp_sensor_true[k], d.dtemp_dt_true[k]);
            tmin = tmin.min(t);
            tmax = tmax.max(t);
            if d.hk_eclipse[k] == 1 {
                assert!(
                    r < THRESHOLD,
                    "eclipse cooling {r} °C/s not faster than the threshold"
                );
            } else {
                assert!(
                    r > THRESHOLD,
                    "adiabatic dT/dt {r} °C/s below the threshold"
                );
            }
            let dev = ((d.o12_low[k][0] - d.o12_adiabatic[k][0]).powi(2)
                + (d.o12_low[k][1] - d.o12_adiabatic[k][1]).powi(2))
            .sqrt();
            if r < THRESHOLD {
                n_fast += 1;
                if dev > 0.2 {
                    n_branch += 1;
                }
            }
            max_dev_adiabatic = max_dev_adiabatic.max(dev);
        }
    }
    assert!(
        (18.0..32.0).contains(&(tmax - tmin)),
        "1x temperature range {:.1} °C",
        tmax - tmin
    );
    assert!(
        n_fast > 1000 && n_branch > n_fast / 3,
        "{n_branch} of {n_fast} fast-cooling points off the adiabatic branch"
    );
    assert!(
        (0.3..1.5).contains(&max_dev_adiabatic),
        "eclipse branch up to {max_dev_adiabatic:.2} nT"
    );
    // The adiabatic branch in the truth is the events' model (plus the jumps).
    let m = &ev.instrument_model.offsets;
    for d in &days {
        for k in (0..d.hk_epoch.len()).step_by(97) {
            let t = d.hk_epoch[k];
            let a = m.low_adiabatic(d.temp_sensor_true[k], t);
            let j: [f64; 2] = ev
                .jumps
                .iter()
                .filter(|j| j.tt2000 <= t)
                .fold([0.0, 0.0], |s, j| [s[0] + j.d_o1, s[1] + j.d_o2]);
            for i in 0..2 {
                assert!((a[i] + j[i] - d.o12_adiabatic[k][i]).abs() < 1e-9);
            }
        }
    }
    // Jumps: at least one, 0.1–0.2 nT, perigee jumps in high range, orbits without.
    assert!(!ev.jumps.is_empty());
    for j in &ev.jumps {
        let mag = (j.d_o1 * j.d_o1 + j.d_o2 * j.d_o2).sqrt();
        assert!((0.1..=0.2).contains(&mag), "jump {mag}");
        if j.cause == JumpCause::Perigee {
            assert_eq!(j.range, 1, "perigee jump at {} not in high range", j.time);
        }
    }
    let jumped: std::collections::BTreeSet<i64> = ev
        .jumps
        .iter()
        .filter(|j| j.cause == JumpCause::Perigee)
        .map(|j| j.orbit)
        .collect();
    assert!(
        ev.perigees.iter().any(|p| !jumped.contains(&p.orbit)),
        "every orbit has a jump"
    );
    assert!(!ev.manoeuvres.is_empty());
    // A jump shows in the per-sample low-range truth offsets.
    let j = ev
        .jumps
        .iter()
        .find(|j| j.cause == JumpCause::Manoeuvre)
        .unwrap();
    let (mut before, mut after) = (None, None);
    for d in &days {
        for k in 0..d.epoch.len() {
            if d.range[k] == 0 && d.epoch[k] < j.tt2000 && j.tt2000 - d.epoch[k] < 10_000_000_000 {
                before = Some(d.offsets[k]);
            }
            if d.range[k] == 0 && after.is_none() && d.epoch[k] >= j.tt2000 {
                after = Some(d.offsets[k]);
            }
        }
    }
    let (b, a) = (before.unwrap(), after.unwrap());
    assert!(
        ((a[0] - b[0]) as f64 - j.d_o1).abs() < 2e-3
            && ((a[1] - b[1]) as f64 - j.d_o2).abs() < 2e-3
    );
    // Active periods: the spin-frequency line of |B| in 15-min blocks is small when
    // quiet and strong when active, so active blocks must be rejected.
    assert!(!ev.active_periods.is_empty());
    let blocks = spin_line_blocks(&days, &l1);
    let mut quiet: Vec<f64> = blocks.iter().filter(|b| !b.1).map(|b| b.0).collect();
    let mut active: Vec<f64> = blocks.iter().filter(|b| b.1).map(|b| b.0).collect();
    quiet.sort_by(f64::total_cmp);
    active.sort_by(f64::total_cmp);
    assert!(
        quiet.len() > 50 && active.len() > 3,
        "{} quiet, {} active blocks",
        quiet.len(),
        active.len()
    );
    let (qm, am) = (quiet[quiet.len() / 2], active[active.len() / 2]);
    eprintln!(
        "spin-line medians: quiet {qm:.4} nT ({} blocks), active {am:.4} nT ({} blocks)",
        quiet.len(),
        active.len()
    );
    assert!(qm < 0.02, "quiet spin-line median {qm:.4} nT");
    assert!(
        am > 5.0 * qm && am > 0.05,
        "active spin-line median {am:.4} nT vs quiet {qm:.4} nT"
    );
    // Gaps: no samples inside; a few invalid samples per day.
    assert!(!ev.gaps.is_empty());
    for g in &ev.gaps {
        assert!(days.iter().all(|d| d.epoch.iter().all(|&t| !g.contains(t))));
    }
    for d in &l1 {
        let n = d.b_123.iter().filter(|b| b[0] == B123_FILL).count();
        assert!((1..200).contains(&n));
        // 2 S/s inside the ROI, 1 S/s outside.
        let sp: std::collections::BTreeSet<i64> = d
            .epoch
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|&x| x < 2_000_000_000)
            .collect();
        assert_eq!(
            sp.into_iter().collect::<Vec<_>>(),
            vec![500_000_000, 1_000_000_000]
        );
    }
}

#[test]
fn phase_1a_week() {
    let (_dir, ev, days, _l1) = load(Phase::P1a, 2, Instrument::Dfg);
    assert!(ev.eclipses.is_empty());
    assert!(
        ev.parameters.orbit.apogee_sun_angle_deg < 90.0,
        "apogee on the dayside"
    );
    let (mut tmin, mut tmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for d in &days {
        assert!(d.eclipse.iter().all(|&e| e == 0));
        for k in 0..d.hk_epoch.len() {
            tmin = tmin.min(d.temp_sensor_true[k]);
            tmax = tmax.max(d.temp_sensor_true[k]);
            assert!(d.dtemp_dt_true[k] > THRESHOLD);
            assert_eq!(d.o12_low[k], d.o12_adiabatic[k], "no eclipse branch in 1a");
        }
    }
    assert!(
        (3.0..7.0).contains(&(tmax - tmin)),
        "1a temperature range {:.2} °C",
        tmax - tmin
    );
    assert!(!ev.jumps.is_empty());
}
