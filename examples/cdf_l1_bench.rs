//! Read throughput of one L1 day as CDF beside the same day as NetCDF-4, both
//! through `l1::read_day` (every variable decoded, every rule checked), and the
//! container decode alone (all variables, no rules).
//! `cargo run --release --example cdf_l1_bench -- DAY.nc OUT_DIR [repetitions]`
//! writes the day's CDF form into OUT_DIR (GZIP level 1, as the NetCDF-4 file's
//! deflate 1); `tests/python/bench_cdf_l1_cdflib.py` times cdflib on it.
use fgmcal::io::cdf::CdfFile;
use std::time::Instant;

fn best<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let (nc, out) = (
        std::path::PathBuf::from(&a[1]),
        std::path::PathBuf::from(&a[2]),
    );
    let reps: usize = a.get(3).map_or(Ok(5), |s| s.parse())?;
    let day = fgmcal::l1::read_day(&nc)?.day;
    let n = day.epoch.len();
    let payload = (n * (8 + 12 + 1)
        + day.hk_epoch.len() * 16
        + day.sun_epoch.len() * 8
        + day.state_epoch.len() * 56) as f64
        / 1e6;
    let snc = std::fs::metadata(&nc)?.len() as f64 / 1e6;
    println!("one L1 day: {n} samples, {payload:.1} MB of values; NetCDF-4 {snc:.1} MB on disk");
    let t_nc = best(reps, || {
        fgmcal::l1::read_day(&nc).map(|r| r.day.epoch.len())
    });
    println!(
        "read_day NetCDF-4 (deflate 1, shuffle):  {t_nc:.3} s, {:.0} MB/s of values",
        payload / t_nc
    );
    // Each CDF form in a folder of its own: beside the .nc of its version the day is ambiguous.
    let name = day
        .archive_path_as(std::path::Path::new(""), fgmcal::l1::L1Format::Cdf)
        .file_name()
        .ok_or("no file name")?
        .to_owned();
    let mut cdf = out.join("gzip1").join(&name);
    for (tag, level) in [("none", None), ("gzip6", Some(6)), ("gzip1", Some(1))] {
        let dir = out.join(tag);
        std::fs::create_dir_all(&dir)?;
        let p = dir.join(&name);
        fgmcal::l1::write_day_cdf(&p, &day, level)?;
        let size = std::fs::metadata(&p)?.len() as f64 / 1e6;
        let t = best(reps, || fgmcal::l1::read_day(&p).map(|r| r.day.epoch.len()));
        println!(
            "read_day CDF ({tag:5}, {size:5.1} MB on disk): {t:.3} s, {:.0} MB/s of values ({:.2}x the NetCDF-4 time)",
            payload / t,
            t / t_nc
        );
        cdf = p;
    }
    let t_raw = best(reps, || {
        let f = CdfFile::open(&cdf).unwrap();
        let names: Vec<String> = f.variables().iter().map(|v| v.name.clone()).collect();
        names
            .iter()
            .map(|v| f.read_values(v).unwrap().len())
            .sum::<usize>()
    });
    println!(
        "CDF (gzip1) decode alone (all variables, no rules): {t_raw:.3} s, {:.0} MB/s",
        payload / t_raw
    );
    println!("best of {reps}; {}", cdf.display());
    Ok(())
}
