//! An L1 file written by an independent producer (Python netCDF4, following the
//! contract text) is accepted by the reader with identical values.

use crate::support;

use std::path::Path;

#[test]
fn python_netcdf4_file_reads_back_identically() {
    let dir = support::tmpdir("pywriter");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/write_l1_contract.py");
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
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("values.json")).unwrap()).unwrap();
    let path = dir.join(v["file"].as_str().unwrap());
    let r = fgmcal::l1::read_day(&path).unwrap_or_else(|e| panic!("{e}"));
    let d = &r.day;
    let ints = |k: &str| -> Vec<i64> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_i64().unwrap())
            .collect()
    };
    let f64s = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let f32s = |k: &str| -> Vec<f32> { f64s(k).into_iter().map(|x| x as f32).collect() };
    fn same<T: PartialEq + std::fmt::Debug>(name: &str, a: &[T], b: &[T]) {
        assert_eq!(a.len(), b.len(), "{name}: length");
        if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
            panic!("{name}[{i}]: read {:?}, written {:?}", a[i], b[i]);
        }
    }
    assert_eq!(d.spacecraft.to_string(), "mms2");
    assert_eq!(d.version.to_string(), "2.1.3");
    assert_eq!(d.sensor1_azimuth_deg, -33.25);
    same("epoch", &d.epoch, ints("epoch").as_ref());
    same("b_123", d.b_123.as_flattened(), f32s("b_123").as_slice());
    same(
        "range",
        &d.range,
        ints("range")
            .into_iter()
            .map(|x| x as u8)
            .collect::<Vec<_>>()
            .as_ref(),
    );
    same("hk_epoch", &d.hk_epoch, ints("hk_epoch").as_ref());
    same("temp_sensor", &d.temp_sensor, f32s("temp_sensor").as_ref());
    same(
        "temp_electronics",
        &d.temp_electronics,
        f32s("temp_electronics").as_ref(),
    );
    same("sun_epoch", &d.sun_epoch, ints("sun_epoch").as_ref());
    same("state_epoch", &d.state_epoch, ints("state_epoch").as_ref());
    same(
        "pos_gse",
        d.pos_gse.as_flattened(),
        f64s("pos_gse").as_slice(),
    );
    same(
        "spin_axis_gse",
        d.spin_axis_gse.as_flattened(),
        f64s("spin_axis_gse").as_slice(),
    );
    assert_eq!(r.n_fill, 1);
}
