//! Products whose chunks fgmcal deflates itself (io/dataset/chunks.rs) read back,
//! through libnetcdf and HDF5, exactly as the same product written uncompressed
//! by the libraries' own write calls; and the files carry the shuffle + deflate
//! filters a reader expects.

use fgmcal::io::cdf::CdfValues;
use fgmcal::io::dataset::{self, Format, PData, PVar, Product, WriteOptions};

use crate::support;

fn var(name: &str, dims: &[&str], data: PData) -> PVar {
    PVar {
        name: name.into(),
        dims: dims.iter().map(|d| d.to_string()).collect(),
        data,
        attrs: vec![("FILLVAL".into(), CdfValues::Real4(vec![-1e31]))],
        record_varying: true,
        str_width: 0,
    }
}

/// A product of `n` records: every element type the writers store in chunks, a
/// vector variable, and values that do not repeat (so a misplaced byte shows).
fn product(n: usize) -> Product {
    let f = |i: usize| ((i as f64) * 0.731).sin() * 1e4 + i as f64 * 1e-3;
    let mut epoch = var(
        "Epoch",
        &["Epoch"],
        PData::Tt2000(
            (0..n as i64)
                .map(|i| 5_000_000_000 + i * 62_500_000)
                .collect(),
        ),
    );
    // read_nc tells TT2000 from int64 by this attribute.
    epoch
        .attrs
        .push(("TIME_BASE".into(), CdfValues::text("J2000")));
    Product {
        globals: vec![("Project".into(), vec![CdfValues::text("test")])],
        dims: vec![("Epoch".into(), n), ("dim4".into(), 4)],
        vars: vec![
            epoch,
            var(
                "b_gse",
                &["Epoch", "dim4"],
                PData::F32((0..4 * n).map(|i| f(i) as f32).collect()),
            ),
            var(
                "r_gse",
                &["Epoch", "dim4"],
                PData::F64((0..4 * n).map(f).collect()),
            ),
            var(
                "flag",
                &["Epoch"],
                PData::U32(
                    (0..n as u32)
                        .map(|i| i.wrapping_mul(2_654_435_761))
                        .collect(),
                ),
            ),
            var(
                "mode",
                &["Epoch"],
                PData::U8((0..n).map(|i| (i % 7) as u8).collect()),
            ),
            var(
                "count",
                &["Epoch"],
                PData::I64((0..n as i64).map(|i| i * i - 3).collect()),
            ),
        ],
    }
}

fn check(format: Format, n: usize) {
    let dir = support::tmpdir(&format!("chunks-{}-{n}", format.ext()));
    let p = product(n);
    let plain = dir.join(format!("plain.{}", format.ext()));
    let packed = dir.join(format!("packed.{}", format.ext()));
    let none = WriteOptions {
        deflate: 0,
        ..WriteOptions::default()
    };
    dataset::write(&plain, &p, format, &none).unwrap();
    dataset::write(&packed, &p, format, &WriteOptions::default()).unwrap();

    // Read through the libraries, variable by variable, element by element.
    let file = hdf5::File::open(&packed).unwrap();
    let reference = hdf5::File::open(&plain).unwrap();
    for v in &p.vars {
        let ds = file.dataset(&v.name).unwrap();
        let rs = reference.dataset(&v.name).unwrap();
        let filters = ds.filters();
        assert_eq!(
            filters.len(),
            2,
            "{format:?} n={n} {}: filters {filters:?}, want shuffle + deflate",
            v.name
        );
        macro_rules! same {
            ($t:ty, $want:expr) => {{
                let got: Vec<$t> = ds.read_raw().unwrap();
                let plain: Vec<$t> = rs.read_raw().unwrap();
                assert_eq!(
                    &got, $want,
                    "{format:?} n={n} {}: packed differs from the model",
                    v.name
                );
                assert_eq!(&plain, $want, "{format:?} n={n} {}: plain differs", v.name);
            }};
        }
        match &v.data {
            PData::Tt2000(x) | PData::I64(x) => same!(i64, x),
            PData::F32(x) => same!(f32, x),
            PData::F64(x) => same!(f64, x),
            PData::U32(x) => same!(u32, x),
            PData::U8(x) => same!(u8, x),
            PData::Str(_) => unreachable!(),
        }
    }
    if format == Format::Nc {
        // And through libnetcdf, into the whole product model.
        let back = dataset::read_nc(&packed).unwrap();
        for v in &p.vars {
            assert_eq!(back.var(&v.name).unwrap().data, v.data, "n={n} {}", v.name);
        }
    }
    let (a, b) = (
        std::fs::metadata(&plain).unwrap().len(),
        std::fs::metadata(&packed).unwrap().len(),
    );
    if n >= 10_000 {
        assert!(
            b < a,
            "{format:?} n={n}: deflated file {b} B is not smaller than plain {a} B"
        );
    }
}

#[test]
fn chunks_round_trip_through_libnetcdf_and_hdf5() {
    // One record, one chunk less one record, exactly one chunk (16 384 records),
    // one more, and several chunks with a partial edge chunk.
    for n in [1, 16_383, 16_384, 16_385, 50_001] {
        check(Format::Nc, n);
        check(Format::H5, n);
    }
}
