//! Throughput of the spin-plane offset estimator on one core: 15-min intervals at
//! 16 S/s (14 400 samples, 45 spins), synthetic data generated beforehand.
//!
//! `cargo run --release --example offsets_bench [n_intervals]`
use fgmcal::offsets::synth::{generate, SynthConfig};
use fgmcal::offsets::{estimate_interval, EstimatorConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// CPU time (user + system) of the calling thread in seconds, from
/// /proc/thread-self/stat (Linux; clock ticks of 10 ms). None elsewhere.
fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let data: Vec<_> = (0..n as u64)
        .map(|i| {
            let c = SynthConfig {
                sample_rate_hz: 16.0,
                duration_s: 900.0,
                sensor1_azimuth_deg: 7.0 * i as f64,
                b_azimuth_deg: 13.0 * i as f64,
                offset_nt: [2.0, -3.0],
                ..SynthConfig::default()
            };
            generate(&c, &mut ChaCha8Rng::seed_from_u64(i))
        })
        .collect();
    let cfg = EstimatorConfig::default();
    let c0 = thread_cpu_s();
    let t0 = Instant::now();
    let mut accepted = 0;
    let mut iters = 0;
    for s in &data {
        let r = estimate_interval(&s.times, &s.b_omb, &s.spin_boundaries, &cfg).expect("input");
        if let Some(f) = r.accepted() {
            accepted += 1;
            iters += f.iterations;
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    if let (Some(a), Some(b)) = (c0, thread_cpu_s()) {
        let cpu = b - a;
        println!(
            "offsets_bench: thread CPU time {cpu:.2} s: {:.0} intervals per CPU-second",
            n as f64 / cpu.max(0.01)
        );
    }
    println!(
        "offsets_bench: {n} intervals x {} samples (16 S/s, 900 s) in {dt:.3} s on one thread: \
         {:.0} intervals/s ({:.2} ms each); {accepted} accepted, mean {:.2} Gauss-Newton steps",
        data[0].times.len(),
        n as f64 / dt,
        1e3 * dt / n as f64,
        iters as f64 / accepted.max(1) as f64
    );
}
