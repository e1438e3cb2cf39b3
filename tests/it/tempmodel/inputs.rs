//! The temperature model on awkward inputs: no panics, typed errors.
use fgmcal::tempmodel::synth::{SynthConfig, SynthHistory};
use fgmcal::tempmodel::{fit, TempModelConfig, TempModelError};
use fgmcal::time::Tt2000;

fn small(n_orbits: usize, eclipses: bool) -> SynthHistory {
    let mut c = SynthConfig {
        n_orbits,
        seed: 7,
        ..SynthConfig::default()
    };
    c.jumps.retain(|j| j.0 + 1 < n_orbits);
    c.eclipses.retain(|e| e.0 < n_orbits);
    if !eclipses {
        c.eclipses.clear();
    }
    SynthHistory::generate(c)
}

#[test]
fn errors_are_typed() {
    let h = small(3, false);
    let cfg = TempModelConfig::default();
    assert_eq!(
        fit(&[], &h.hk_t, &h.hk_temp, &h.orbits, &cfg).unwrap_err(),
        TempModelError::NoData {
            usable: 0,
            need: 20,
            block: 7
        }
    );
    assert_eq!(
        fit(&h.samples, &h.hk_t, &h.hk_temp, &[], &cfg).unwrap_err(),
        TempModelError::NoOrbits
    );
    let mut rev = h.orbits.clone();
    rev.reverse();
    assert!(matches!(
        fit(&h.samples, &h.hk_t, &h.hk_temp, &rev, &cfg),
        Err(TempModelError::Orbits { .. })
    ));
    let bad = TempModelConfig {
        block_stride: 5,
        ..TempModelConfig::default()
    };
    assert!(matches!(
        fit(&h.samples, &h.hk_t, &h.hk_temp, &h.orbits, &bad),
        Err(TempModelError::Config(_))
    ));
    let mut hk_t = h.hk_t.clone();
    hk_t.swap(3, 4);
    assert!(matches!(
        fit(&h.samples, &hk_t, &h.hk_temp, &h.orbits, &cfg),
        Err(TempModelError::Thermal(_))
    ));
    assert!(matches!(
        fit(&h.samples, &h.hk_t[1..], &h.hk_temp, &h.orbits, &cfg),
        Err(TempModelError::Thermal(_))
    ));
}

#[test]
fn single_orbit_without_eclipse_and_junk_samples() {
    let mut h = small(1, false);
    // Junk: NaN offsets, zero σ, NaN temperatures, samples outside every orbit.
    for (i, s) in h.samples.iter_mut().enumerate() {
        match i % 10 {
            0 => s.o[0] = f64::NAN,
            1 => s.sigma[1] = 0.0,
            2 => s.temp = f64::NAN,
            3 => {
                s.t += 10 * 86_400_000_000_000;
                s.orbit = -1;
            }
            4 => s.dtdt = f64::NAN,
            _ => {}
        }
    }
    let m = fit(
        &h.samples,
        &h.hk_t,
        &h.hk_temp,
        &h.orbits,
        &TempModelConfig::default(),
    )
    .unwrap();
    assert!(m.jumps.is_empty() && m.smoothed.stretches.is_empty());
    assert!(m
        .windows
        .iter()
        .all(|w| w.c[0].is_empty() && w.step[0].is_none()));
    let ts: Vec<i64> = h
        .samples
        .iter()
        .filter(|s| s.orbit >= 0)
        .map(|s| s.t)
        .collect();
    // Measured: 86 interval samples.
    assert!(ts.len() >= 40, "{} samples in the orbit", ts.len());
    let o = m.eval(&ts);
    let worst = ts
        .iter()
        .enumerate()
        .map(|(i, &t)| (o[0][i] - h.true_offset(t)[0]).abs())
        // NaN (no model value) must fail, not be skipped by max.
        .fold(
            0.0,
            |w: f64, d| if d.is_nan() { f64::INFINITY } else { w.max(d) },
        );
    println!(
        "single orbit, no eclipse: max |o1 − truth| {:.2} pT",
        worst * 1e3
    );
    assert!(worst < 0.03);
    // Far outside the housekeeping: NaN, not a panic.
    assert!(m.eval_at(Tt2000(h.orbits[0].end_tt2000_ns + 30 * 86_400_000_000_000))[0].is_nan());
}

#[test]
fn no_housekeeping_gives_nan_not_panic() {
    let h = small(2, true);
    let m = fit(&h.samples, &[], &[], &h.orbits, &TempModelConfig::default()).unwrap();
    assert!(m.eval_at(Tt2000(h.samples[10].t))[0].is_nan());
    assert!(m.smoothed.stretches.is_empty() && m.breaks().is_empty());
}

#[test]
fn stride_and_short_windows_stay_continuous() {
    let h = small(9, true);
    let cfg = TempModelConfig {
        block_orbits: 5,
        block_stride: 2,
        ..TempModelConfig::default()
    };
    let m = fit(&h.samples, &h.hk_t, &h.hk_temp, &h.orbits, &cfg).unwrap();
    for k in 1..h.orbits.len() {
        let tb = h.orbits[k].start_tt2000_ns;
        if m.jumps.iter().any(|j| j.t == tb) {
            continue;
        }
        let v = m.eval(&[tb - 1, tb]);
        assert!((v[0][1] - v[0][0]).abs() < 1e-6 && (v[1][1] - v[1][0]).abs() < 1e-6);
    }
    let s = serde_json::to_string(&cfg).unwrap();
    let back: TempModelConfig = serde_json::from_str(&s).unwrap();
    assert_eq!(back, cfg);
    let partial: TempModelConfig = serde_json::from_str(r#"{"block_orbits": 9}"#).unwrap();
    assert_eq!(partial.block_orbits, 9);
    assert_eq!(partial.thermal, TempModelConfig::default().thermal);
}
