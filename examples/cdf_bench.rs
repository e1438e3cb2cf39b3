//! Throughput of the CDF codec: one day of 16 S/s data (1.4 M records of
//! [f32; 4] plus TT2000), GZIP level 6, appended in one-hour chunks.
//! `cargo run --release --example cdf_bench [records] [gzip level, 0 = none] [keep.cdf]`
//! (`tests/python/bench_cdf_cdflib.py` times cdflib on the kept file and the same data.)
use fgmcal::io::cdf::{CdfFile, CdfWriter, Compression, DataType, VarSpec, WriterOptions};
use std::fs::OpenOptions;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(Ok(1_382_400), |s| s.parse())?;
    let level: u32 = std::env::args().nth(2).map_or(Ok(6), |s| s.parse())?;
    let comp = if level == 0 {
        Compression::None
    } else {
        Compression::Gzip(level)
    };
    let chunk = 57_600; // one hour at 16 S/s
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("bench.cdf");
    let payload = (n * (8 + 16)) as f64 / 1e6;

    let t0 = Instant::now();
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(&path)?;
    let mut w = CdfWriter::new(file, WriterOptions::default())?;
    let t = w.add_var(VarSpec::new("Epoch", DataType::TimeTt2000).compression(comp))?;
    let b = w.add_var(
        VarSpec::new("b_gse", DataType::Real4)
            .dims(&[4])
            .compression(comp),
    )?;
    let mut start = 0;
    while start < n {
        let m = chunk.min(n - start);
        // Smooth field with noise-like low bits, as real data compress.
        let ts: Vec<i64> = (start..start + m)
            .map(|i| 500_000_000_000_000_000 + i as i64 * 62_500_000)
            .collect();
        let bs: Vec<[f32; 4]> = (start..start + m)
            .map(|i| {
                let x = i as f32 * 1e-3;
                [
                    10.0 * x.sin(),
                    -5.0 * x.cos(),
                    30.0 + (x * 0.7).sin(),
                    32.0 + (i % 7) as f32 * 1e-3,
                ]
            })
            .collect();
        w.append_records(t, &ts)?;
        w.append_records(b, bs.as_flattened())?;
        start += m;
    }
    w.finish()?;
    let tw = t0.elapsed().as_secs_f64();
    let size = std::fs::metadata(&path)?.len() as f64 / 1e6;

    let t1 = Instant::now();
    let f = CdfFile::open(&path)?;
    let ts = f.read_i64("Epoch")?;
    let bs = f.read_f32("b_gse")?;
    let tr = t1.elapsed().as_secs_f64();
    assert_eq!((ts.len(), bs.len()), (n, 4 * n));

    let t2 = Instant::now();
    f.verify_checksum()?;
    let tm = t2.elapsed().as_secs_f64();

    println!("records {n}, payload {payload:.1} MB, file {size:.1} MB ({comp:?}, MD5)");
    println!("write  {tw:.2} s  {:.1} MB/s of payload", payload / tw);
    println!("read   {tr:.2} s  {:.1} MB/s of payload", payload / tr);
    println!("md5    {tm:.2} s  {:.1} MB/s of file", size / tm);
    if let Some(keep) = std::env::args().nth(3) {
        std::fs::copy(&path, keep)?;
    }
    Ok(())
}
