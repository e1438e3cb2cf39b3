//! Writes one synthetic L2 and one L2pre day in every format (nc, h5, cdf) under
//! OUTDIR, for the Python reader tests: `product_sample OUTDIR`.

use chrono::NaiveDate;
use fgmcal::io::dataset::{self, Format, WriteOptions};
use fgmcal::products::{build, DayData, Level, ProductId, ProductMeta};
use fgmcal::time::Tt2000;
use fgmcal::types::{Instrument, Spacecraft, Version};
use std::path::PathBuf;

fn day(n: usize) -> DayData {
    let date = NaiveDate::from_ymd_opt(2016, 7, 2).unwrap();
    let t0 = Tt2000::from_date(date).unwrap().0 + 3_600_000_000_000;
    let v = |k: usize, s: f32| -> [f32; 4] {
        let x = (k as f32 * 0.01).sin() * s;
        let y = (k as f32 * 0.013).cos() * s;
        let z = 5.0 + k as f32 * 1e-4;
        [x, y, z, (x * x + y * y + z * z).sqrt()]
    };
    let mut d = DayData {
        epoch: (0..n).map(|k| t0 + k as i64 * 62_500_000).collect(),
        b_gse: (0..n).map(|k| v(k, 20.0)).collect(),
        b_gsm: (0..n).map(|k| v(k, 19.0)).collect(),
        b_dmpa: (0..n).map(|k| v(k, 21.0)).collect(),
        b_bcs: (0..n).map(|k| v(k, 22.0)).collect(),
        flag: vec![0; n],
        hirange: vec![0; n],
        bdeltahalf: vec![0.03125; n],
        stemp: (0..n).map(|k| 10.0 + k as f32 * 1e-5).collect(),
        etemp: vec![20.0; n],
        mode: vec![16.0; n],
        epoch_state: (0..n / 480)
            .map(|k| t0 + k as i64 * 30_000_000_000)
            .collect(),
        ..Default::default()
    };
    d.r_gse = d
        .epoch_state
        .iter()
        .map(|_| [-60000.0, 1000.0, 2000.0, 60041.6])
        .collect();
    d.r_gsm = d.r_gse.clone();
    d.rdeltahalf = vec![15.0; d.epoch_state.len()];
    // A flagged sample with fill values, as the products write invalid L1 samples.
    d.flag[10] = 1;
    for b in [&mut d.b_gse, &mut d.b_gsm, &mut d.b_dmpa, &mut d.b_bcs] {
        b[10] = [-1e31; 4];
    }
    d.hirange[20..40].fill(1);
    d
}

fn main() {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .expect("usage: product_sample OUTDIR"),
    );
    let meta = ProductMeta {
        generation_date: "20261213".into(),
        parents: vec![
            "NC>mms1_afg_srvy_l1_20160702_v1.0.0".into(),
            "CSV>mms1_afg_cal_v1.3.0".into(),
        ],
        extra: vec![("fgmcal_provenance".into(), "{\"sample\": true}".into())],
    };
    for (level, inst) in [
        (Level::L2, Instrument::Afg),
        (Level::L2pre, Instrument::Dfg),
    ] {
        let id = ProductId {
            spacecraft: Spacecraft::new(1).unwrap(),
            instrument: inst,
            level,
            date: NaiveDate::from_ymd_opt(2016, 7, 2).unwrap(),
            version: Version(1, 3, 0),
        };
        let p = build(&id, day(20_000), &meta).expect("build");
        for f in [Format::Nc, Format::H5, Format::Cdf] {
            let path = id.path(&out, f.ext());
            dataset::write(&path, &p, f, &WriteOptions::default()).expect("write");
            println!("{}", path.display());
        }
    }
}
