//! Throughput of the full chain b_123 → OMB → DMPA → GSE → GSM (`calibrate::calibrate`)
//! on one synthetic day at 16 S/s (1 382 400 samples), on 1 and 2 threads.
//!
//! Run: `cargo run --release --example calibrate_bench [-- REPEATS]`

use fgmcal::calibrate::{calibrate, positions, CalibrateConfig, CalibrateInput};
use fgmcal::sensor::CalParams;
use fgmcal::table::{CalRow, CalTable, TableEval};
use fgmcal::time::Tt2000;
use fgmcal::types::FieldRange;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

const S: i64 = 1_000_000_000;

/// CPU seconds (user + system) of this process so far, from /proc/self/stat (Linux;
/// clock ticks of 1/100 s). None elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let repeats: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(5);
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let t0 = Tt2000::parse_utc("2017-07-14T00:00:00Z")?.0;
    let n = 86_400 * 16;
    let epoch: Vec<i64> = (0..n as i64).map(|i| t0 + i * S / 16).collect();
    let b_123: Vec<[f32; 3]> = (0..n)
        .map(|_| {
            [
                rng.gen_range(-300.0..300.0),
                rng.gen_range(-300.0..300.0),
                rng.gen_range(-300.0..300.0),
            ]
        })
        .collect();
    // High range for an hour around "perigee", a few fill samples.
    let range: Vec<u8> = (0..n)
        .map(|i| u8::from((40_000 * 16..43_600 * 16).contains(&i)))
        .collect();
    let mut b_123 = b_123;
    for i in (0..n).step_by(100_003) {
        b_123[i][1] = -1e31;
    }
    let mut sun = vec![t0 - 600 * S];
    while *sun.last().unwrap() < t0 + 87_000 * S {
        let p = 20.0 + 0.05 * rng.gen_range(-1.0..1.0);
        sun.push(sun.last().unwrap() + (p * 1e9) as i64);
    }
    let state_epoch: Vec<i64> = (-20..2900).map(|k| t0 + k * 30 * S).collect();
    let spin_axis_gse: Vec<[f64; 3]> = state_epoch
        .iter()
        .map(|&t| {
            let a = 0.1 + 1e-7 * (t - t0) as f64 * 1e-9;
            [0.02, -a.sin(), a.cos()]
        })
        .map(|v: [f64; 3]| {
            let m = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / m, v[1] / m, v[2] / m]
        })
        .collect();
    let pos_gse: Vec<[f64; 3]> = state_epoch
        .iter()
        .map(|&t| {
            let a = (t - t0) as f64 * 1e-9 / 86_000.0 * std::f64::consts::TAU;
            [40_000.0 * a.cos(), 40_000.0 * a.sin(), 5_000.0]
        })
        .collect();
    // A final table: a row every 10 minutes per range, linear O1/O2.
    let mut rows = Vec::new();
    for k in -1..=145 {
        for range in [FieldRange::Low, FieldRange::High] {
            let mut p = CalParams {
                g: [1.0012, 0.9987, 1.0003],
                dtheta: [0.012, -0.008],
                dphi: [0.021, -0.015],
                u3: [0.0011, -0.0007],
                o: [0.1, -0.2, -1.25],
            };
            p.o[0] += 0.01 * (k as f64 / 9.0).sin();
            p.o[1] += 0.01 * (k as f64 / 7.0).cos();
            rows.push(CalRow {
                valid_from: Tt2000(t0 + k * 600 * S),
                range,
                params: p,
                sigma: None,
            });
        }
    }
    rows.sort_by_key(|r| (r.range, r.valid_from));
    let table = CalTable {
        header: vec![("offset_interpolation".into(), "linear".into())],
        rows,
    };
    let eval = TableEval::new(&table)?;
    let input = CalibrateInput {
        epoch: &epoch,
        b_123: &b_123,
        range: &range,
        sun_epoch: &sun,
        state_epoch: &state_epoch,
        spin_axis_gse: &spin_axis_gse,
        sensor1_azimuth_deg: 12.5,
    };
    let cfg = CalibrateConfig::default();
    println!(
        "calibrate_bench: {n} samples (one day at 16 S/s), {} sun pulses, {} state samples, {} table rows, {repeats} repeats",
        sun.len(),
        state_epoch.len(),
        table.rows.len()
    );
    println!("load average before: {}", load_average());
    let mut one = 0.0;
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let mut best = f64::INFINITY;
        let mut counts = None;
        let cpu0 = cpu_seconds();
        for _ in 0..repeats {
            let t = Instant::now();
            let fr = pool.install(|| calibrate(&input, &eval, &cfg))?;
            best = best.min(t.elapsed().as_secs_f64());
            counts = Some(fr.counts);
        }
        let cpu = cpu0
            .zip(cpu_seconds())
            .map(|(a, b)| (b - a) / repeats as f64);
        let rate = n as f64 / best;
        if threads == 1 {
            one = rate;
        }
        let speedup = if threads > 1 {
            format!(", speed-up {:.2}x", rate / one)
        } else {
            String::new()
        };
        let cpu = cpu
            .map(|c| {
                format!(
                    "{:.0} ms CPU per run = {:.2} M vectors per CPU-second",
                    c * 1e3,
                    n as f64 / c / 1e6
                )
            })
            .unwrap_or_else(|| "CPU time unknown".into());
        println!(
            "threads={threads}: best wall {:.1} ms = {:.2} M vectors/s (full chain OMB->GSM){speedup}; {cpu}",
            best * 1e3,
            rate / 1e6,
        );
        if threads == 2 {
            println!("flag counts: {:?}", counts.unwrap());
        }
    }
    println!("load average after: {}", load_average());
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut best = f64::INFINITY;
    let mut len = 0;
    for _ in 0..20 {
        let t = Instant::now();
        let p = pool.install(|| positions(&state_epoch, &pos_gse))?;
        best = best.min(t.elapsed().as_secs_f64());
        len = p.r_gsm.len();
    }
    println!(
        "positions (GSE and GSM, exact rotation per sample, 1 thread): {len} state samples, best {:.3} ms = {:.0} ns per sample",
        best * 1e3,
        best * 1e9 / len as f64
    );
    Ok(())
}
