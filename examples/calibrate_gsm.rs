//! GSE → GSM for the cross-check against pySPEDAS (`tests/python/test_cotrans.py`).
//!
//! Usage: `cargo run --quiet --example calibrate_gsm -- TT2000 X Y Z [TT2000 X Y Z ...]`
//! Prints one line per vector: `TT2000 UTC Xgsm Ygsm Zgsm`, full f64 precision.
//! With `--positions` first, the same vectors go through `calibrate::positions`
//! (f32 output, as the products store them) instead; with `--series` (times strictly
//! increasing) through `calibrate::gse_to_gsm_series`, the interpolating clock that
//! `calibrate` uses.

use fgmcal::calibrate::{gse_to_gsm, gse_to_gsm_series, positions};
use fgmcal::time::Tt2000;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mode = match args.first().map(|a| a.as_str()) {
        Some("--positions") => "positions",
        Some("--series") => "series",
        _ => "exact",
    };
    if mode != "exact" {
        args.remove(0);
    }
    if args.is_empty() || !args.len().is_multiple_of(4) {
        eprintln!("usage: calibrate_gsm [--positions|--series] TT2000 X Y Z [TT2000 X Y Z ...]");
        return ExitCode::from(2);
    }
    let mut rows = Vec::new();
    for c in args.chunks(4) {
        let t: Result<i64, _> = c[0].parse();
        let v: Result<Vec<f64>, _> = c[1..].iter().map(|s| s.parse::<f64>()).collect();
        match (t, v) {
            (Ok(t), Ok(v)) => rows.push((t, [v[0], v[1], v[2]])),
            _ => {
                eprintln!("calibrate_gsm: cannot parse {c:?}");
                return ExitCode::from(2);
            }
        }
    }
    let t: Vec<i64> = rows.iter().map(|r| r.0).collect();
    let v: Vec<[f64; 3]> = rows.iter().map(|r| r.1).collect();
    let out: Vec<[f64; 3]> = if mode == "series" {
        match gse_to_gsm_series(&t, &v) {
            Ok(o) => o,
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::from(1);
            }
        }
    } else if mode == "positions" {
        match positions(&t, &v) {
            Ok(p) => p
                .r_gsm
                .iter()
                .map(|r| [r[0] as f64, r[1] as f64, r[2] as f64])
                .collect(),
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::from(1);
            }
        }
    } else {
        let mut o = Vec::new();
        for (t, v) in &rows {
            match gse_to_gsm(Tt2000(*t), *v) {
                Ok(g) => o.push(g),
                Err(e) => {
                    eprintln!("{e}");
                    return ExitCode::from(1);
                }
            }
        }
        o
    };
    for ((t, _), g) in rows.iter().zip(&out) {
        let utc = Tt2000(*t).format_utc().unwrap_or_else(|_| "?".into());
        println!("{t} {utc} {:.17e} {:.17e} {:.17e}", g[0], g[1], g[2]);
    }
    ExitCode::SUCCESS
}
