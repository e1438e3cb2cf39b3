//! Simulate an archive and report the time and size.
//!
//! `cargo run --release --example sim_week -- [out] [phase] [days] [rate_slow] [rate_fast] [sc,..] [inst,..] [start]`
//! Defaults: /tmp/fgmcal_sim_week 1x 7 8 16 mms1,mms2,mms3,mms4 afg,dfg 2016-07-01.
use fgmcal::sim::{simulate, Phase, SimConfig};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

fn dir_size(p: &Path) -> u64 {
    let mut s = 0;
    if let Ok(rd) = std::fs::read_dir(p) {
        for e in rd.flatten() {
            let m = match e.metadata() {
                Ok(m) => m,
                Err(_) => continue,
            };
            s += if m.is_dir() {
                dir_size(&e.path())
            } else {
                m.len()
            };
        }
    }
    s
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, d: &str| a.get(i).cloned().unwrap_or_else(|| d.to_string());
    let out = PathBuf::from(arg(0, "/tmp/fgmcal_sim_week"));
    let phase: Phase = arg(1, "1x").parse()?;
    let days: u32 = arg(2, "7").parse()?;
    let start = chrono::NaiveDate::parse_from_str(&arg(7, "2016-07-01"), "%Y-%m-%d")?;
    let mut cfg = SimConfig::new(out.clone(), phase, start, days);
    cfg.rate_slow = arg(3, "8").parse()?;
    cfg.rate_fast = arg(4, "16").parse()?;
    cfg.spacecraft = arg(5, "mms1,mms2,mms3,mms4")
        .split(',')
        .map(|s| s.parse())
        .collect::<Result<_, _>>()?;
    cfg.instruments = arg(6, "afg,dfg")
        .split(',')
        .map(|s| s.parse())
        .collect::<Result<_, _>>()?;
    if let Ok(v) = std::env::var("FGMCAL_SIM_DEFLATE") {
        cfg.deflate = if v == "none" { None } else { Some(v.parse()?) };
    }
    let _ = std::fs::remove_dir_all(&out);
    let t0 = Instant::now();
    let last = AtomicU64::new(0);
    let s = simulate(&cfg, &|done, total| {
        let pct = done * 100 / total.max(1);
        if pct >= last.load(Ordering::Relaxed) + 10 {
            last.store(pct, Ordering::Relaxed);
            eprintln!("{pct:3}% ({:.1} s)", t0.elapsed().as_secs_f64());
        }
    })?;
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{} days phase {} rates {}/{} S/s, {} spacecraft × {} instruments, {} threads",
        days,
        phase,
        cfg.rate_slow,
        cfg.rate_fast,
        cfg.spacecraft.len(),
        cfg.instruments.len(),
        rayon::current_num_threads()
    );
    println!("wall time {dt:.1} s, {} samples", s.samples);
    println!(
        "l1 {:.1} MB in {} files, truth {:.1} MB in {} files",
        dir_size(&out.join("l1")) as f64 / 1e6,
        s.l1_files.len(),
        dir_size(&out.join("truth")) as f64 / 1e6,
        s.truth_files.len()
    );
    println!(
        "eclipses {} jumps {} active periods {} gaps {}",
        s.eclipses, s.jumps, s.active_periods, s.gaps
    );
    Ok(())
}
