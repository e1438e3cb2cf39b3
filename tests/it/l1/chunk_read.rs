//! The fast chunk reader (io::h5chunks) reads every variable of every layout it
//! accepts with exactly libnetcdf's values, and steps aside (None) for the rest:
//! files of the committed archive and files written by Python netCDF4 in several
//! storage layouts.

use crate::support;

use fgmcal::io::h5chunks::{ChunkedFile, Elem};
use std::path::Path;

/// Whether the fast path read `name`; panics if its values differ from libnetcdf's.
fn check<T: Elem + netcdf::NcTypeDescriptor + PartialEq + std::fmt::Debug>(
    nc: &netcdf::File,
    fast: &ChunkedFile,
    name: &str,
) -> bool {
    let var = nc.variable(name).unwrap();
    let lib: Vec<T> = var.get_values(..).unwrap();
    match fast.read::<T>(name, var.len()) {
        None => false,
        Some(v) => {
            assert_eq!(v.len(), lib.len(), "{name}: length");
            if let Some(i) = (0..v.len()).find(|&i| v[i] != lib[i]) {
                panic!("{name}[{i}]: fast {:?}, libnetcdf {:?}", v[i], lib[i]);
            }
            true
        }
    }
}

#[test]
fn committed_archive_reads_identically_through_the_fast_path() {
    let root = support::truth::testdata().join("l1");
    let archive = fgmcal::l1::Archive::scan(&root).unwrap();
    let mut n = 0;
    for days in archive.days.values() {
        for f in days.values() {
            let nc = netcdf::open(&f.path).unwrap();
            let fast = ChunkedFile::open(&f.path).unwrap();
            for name in ["epoch", "hk_epoch", "sun_epoch", "state_epoch"] {
                assert!(check::<i64>(&nc, &fast, name), "{name} not fast");
            }
            for name in ["b_123", "temp_sensor", "temp_electronics"] {
                assert!(check::<f32>(&nc, &fast, name), "{name} not fast");
            }
            for name in ["pos_gse", "spin_axis_gse"] {
                assert!(check::<f64>(&nc, &fast, name), "{name} not fast");
            }
            assert!(check::<u8>(&nc, &fast, "range"));
            n += 1;
        }
    }
    assert_eq!(n, 9, "files of the committed archive");
}

#[test]
fn other_producers_layouts_read_identically_or_not_at_all() {
    let dir = support::tmpdir("layouts");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/write_layouts.py");
    let out = support::spawn::command(support::python())
        .arg(&script)
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let want: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("layouts.json")).unwrap()).unwrap();
    let want = want.as_object().unwrap();
    assert_eq!(want.len(), 8);
    for (layout, fast_expected) in want {
        let path = dir.join(format!("{layout}.nc"));
        let nc = netcdf::open(&path).unwrap();
        let fast = ChunkedFile::open(&path).unwrap();
        let got = [
            check::<i64>(&nc, &fast, "epoch"),
            check::<f32>(&nc, &fast, "b_123"),
            check::<u8>(&nc, &fast, "range"),
            check::<f64>(&nc, &fast, "pos_gse"),
        ];
        let expect = |var: &str| {
            fast_expected
                .as_bool()
                .or_else(|| fast_expected[var].as_bool())
                .unwrap()
        };
        // A byte has no byte order: big-endian files still read their uint8 fast.
        let e_u8 = expect("range") || layout == "big_endian";
        let e = [expect("epoch"), expect("b_123"), e_u8, expect("pos_gse")];
        assert_eq!(got, e, "{layout}: fast path taken {got:?}");
        if nc.variable("short").is_some() {
            // Shorter than its dimension: libnetcdf pads it; the fast path declines.
            assert!(
                !check::<f32>(&nc, &fast, "short"),
                "{layout}: short variable"
            );
        }
    }
}
