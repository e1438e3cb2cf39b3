//! Estimator accuracy, bias and σ calibration on synthetic data.
use fgmcal::offsets::synth::{generate, SynthConfig};
use fgmcal::offsets::{estimate_interval, EstimatorConfig, OffsetEstimate};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

fn run(cfg: &SynthConfig, seed: u64, ecfg: &EstimatorConfig) -> OffsetEstimate {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let s = generate(cfg, &mut rng);
    estimate_interval(&s.times, &s.b_omb, &s.spin_boundaries, ecfg).expect("valid input")
}

/// Random quiet configuration: |B| 20–100 nT, isotropic direction, α, |d| ≤ 5 nT.
fn random_quiet(seed: u64) -> SynthConfig {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let u: f64 = rng.gen_range(-1.0..1.0);
    let r: f64 = 5.0 * rng.gen::<f64>().sqrt();
    let th: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
    SynthConfig {
        sample_rate_hz: if rng.gen_bool(0.5) { 16.0 } else { 8.0 },
        spin_period_s: rng.gen_range(19.8..20.2),
        spin_drift: rng.gen_range(-3e-4..3e-4),
        sensor1_azimuth_deg: rng.gen_range(0.0..360.0),
        b_magnitude_nt: rng.gen_range(20.0..100.0),
        b_elevation_deg: u.asin().to_degrees(),
        b_azimuth_deg: rng.gen_range(0.0..360.0),
        red_asd_nt: 10f64.powf(rng.gen_range(-2.0..-1.0)),
        trend_amplitude_nt: rng.gen_range(0.0..3.0),
        trend_period_s: rng.gen_range(1800.0..7200.0),
        offset_nt: [r * th.cos(), r * th.sin()],
        ..SynthConfig::default()
    }
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let k = ((v.len() - 1) as f64 * p).round() as usize;
    v[k]
}

#[test]
fn explore() {
    let ecfg = EstimatorConfig::default();
    let res: Vec<_> = (0..200u64)
        .into_par_iter()
        .map(|i| {
            let c = random_quiet(i);
            (c, run(&c, i, &ecfg))
        })
        .collect();
    let mut errs = vec![];
    let mut z = vec![];
    for (c, r) in &res {
        if let Some(f) = r.accepted() {
            for k in 0..2 {
                let e = f.d_nt[k] - c.offset_nt[k];
                errs.push(e.abs());
                z.push((e / f.sigma_nt[k]).abs());
            }
        } else {
            println!("rejected {:?} el {}", r.reason, c.b_elevation_deg);
        }
    }
    let n = z.len() as f64;
    let w1 = z.iter().filter(|&&x| x <= 1.0).count() as f64 / n;
    let w2 = z.iter().filter(|&&x| x <= 2.0).count() as f64 / n;
    println!(
        "n {} median err {:.4} pT p95 {:.4} pT, within1 {w1:.3} within2 {w2:.3}",
        n,
        1e3 * percentile(&mut errs.clone(), 0.5),
        1e3 * percentile(&mut errs, 0.95)
    );
}
