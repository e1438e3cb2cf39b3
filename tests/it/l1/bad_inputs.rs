//! One test per bad input of L1 contract §5: each gives the specific typed error
//! naming the file, the variable and the rule, and none panics.

use crate::support;

use fgmcal::l1::{self, L1Day, L1Errors, L1Rule, WarnRule};
use std::path::PathBuf;
use support::*;

fn path_for(tag: &str, d: &L1Day) -> PathBuf {
    tmpdir(tag).join(d.file_name())
}

/// Write with a variant and return the errors the reader gives.
fn errors_of(tag: &str, d: &L1Day, v: &Variant) -> (PathBuf, L1Errors) {
    let p = path_for(tag, d);
    write_variant(&p, d, v);
    let e = l1::read_day(&p).expect_err("the reader must refuse this input");
    (p, e)
}

fn assert_rule(tag: &str, d: &L1Day, v: &Variant, var: &str, rule: L1Rule) {
    let (p, e) = errors_of(tag, d, v);
    assert!(e.has(var, rule), "expected {var}: {rule}, got: {e}");
    for x in &e.0 {
        assert_eq!(x.file, p);
        // The message names file, variable and rule and says how to fix it.
        let s = x.to_string();
        assert!(
            s.contains(&p.display().to_string()) && s.contains(&x.variable) && s.contains("fix:"),
            "{s}"
        );
    }
}

fn values(tag: &str, d: &L1Day, var: &str, rule: L1Rule) {
    assert_rule(tag, d, &Variant::default(), var, rule);
}

#[test]
fn good_fixture_passes() {
    let d = good_day();
    let p = path_for("good", &d);
    write_variant(&p, &d, &Variant::default());
    let r = l1::read_day(&p).unwrap();
    assert_eq!(r.day, d);
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    // The project's own writer gives the same day back as well.
    let q = path_for("good-own", &d);
    l1::write_day(&q, &d, Some(1)).unwrap();
    assert_eq!(l1::read_day(&q).unwrap().day, d);
}

#[test]
fn missing_variable() {
    for var in [
        "epoch",
        "b_123",
        "temp_sensor",
        "sun_epoch",
        "spin_axis_gse",
    ] {
        let v = Variant {
            drop_var: Some(var),
            ..Default::default()
        };
        assert_rule(
            &format!("missing-{var}"),
            &good_day(),
            &v,
            var,
            L1Rule::MissingVariable,
        );
    }
}

#[test]
fn mistyped_variable() {
    for var in ["b_123", "temp_sensor"] {
        let v = Variant {
            widen_var: Some(var),
            ..Default::default()
        };
        assert_rule(
            &format!("type-{var}"),
            &good_day(),
            &v,
            var,
            L1Rule::VariableType,
        );
    }
}

#[test]
fn wrong_dims() {
    let v = Variant {
        flat_var: Some("pos_gse"),
        ..Default::default()
    };
    assert_rule("dims", &good_day(), &v, "pos_gse", L1Rule::VariableDims);
}

#[test]
fn wrong_units() {
    let v = Variant {
        units: Some(("pos_gse", "m")),
        ..Default::default()
    };
    assert_rule("units", &good_day(), &v, "pos_gse", L1Rule::Units);
    let v = Variant {
        units: Some(("epoch", "")),
        ..Default::default()
    };
    assert_rule("units-none", &good_day(), &v, "epoch", L1Rule::Units);
}

#[test]
fn missing_attribute() {
    for a in [
        "spacecraft",
        "data_version",
        "sensor1_azimuth_deg",
        "source",
    ] {
        let v = Variant {
            drop_global: Some(a),
            ..Default::default()
        };
        assert_rule(
            &format!("attr-{a}"),
            &good_day(),
            &v,
            a,
            L1Rule::MissingAttribute,
        );
    }
}

#[test]
fn mistyped_attribute() {
    let v = Variant {
        azimuth_f32: true,
        ..Default::default()
    };
    assert_rule(
        "attr-f32",
        &good_day(),
        &v,
        "sensor1_azimuth_deg",
        L1Rule::AttributeType,
    );
}

#[test]
fn name_and_attributes_disagree() {
    for (a, val) in [
        ("spacecraft", "mms2"),
        ("instrument", "dfg"),
        ("data_version", "1.0.1"),
        ("data_level", "l2"),
    ] {
        let v = Variant {
            global_str: Some((a, val)),
            ..Default::default()
        };
        assert_rule(
            &format!("mismatch-{a}"),
            &good_day(),
            &v,
            a,
            L1Rule::AttributeMismatch,
        );
    }
}

#[test]
fn non_monotonic_and_duplicate_epoch() {
    let mut d = good_day();
    d.epoch.swap(100, 101);
    values("nonmono", &d, "epoch", L1Rule::NotIncreasing);
    let mut d = good_day();
    d.epoch[200] = d.epoch[199];
    values("dup", &d, "epoch", L1Rule::NotIncreasing);
    let mut d = good_day();
    d.hk_epoch[5] = d.hk_epoch[4];
    values("dup-hk", &d, "hk_epoch", L1Rule::NotIncreasing);
}

#[test]
fn samples_outside_the_day() {
    let mut d = good_day();
    let day_ns = 86_400i64 * 1_000_000_000;
    let last = d.epoch.len() - 1;
    d.epoch[last] += day_ns;
    values("outside", &d, "epoch", L1Rule::OutsideDay);
    let mut d = good_day();
    d.epoch[0] -= day_ns;
    values("outside-before", &d, "epoch", L1Rule::OutsideDay);
}

#[test]
fn nan_in_any_series() {
    let mut d = good_day();
    d.b_123[10][1] = f32::NAN;
    values("nan-b", &d, "b_123", L1Rule::NotANumber);
    let mut d = good_day();
    d.temp_sensor[3] = f32::NAN;
    values("nan-t", &d, "temp_sensor", L1Rule::NotANumber);
    let mut d = good_day();
    d.pos_gse[7][2] = f64::NAN;
    values("nan-pos", &d, "pos_gse", L1Rule::NotANumber);
    let mut d = good_day();
    d.spin_axis_gse[2][0] = f64::NAN;
    values("nan-axis", &d, "spin_axis_gse", L1Rule::NotANumber);
}

#[test]
fn fill_values_outside_b123_are_errors_inside_they_are_flags() {
    let mut d = good_day();
    d.temp_electronics[9] = -1e31;
    values("fill-te", &d, "temp_electronics", L1Rule::FillValue);
    let mut d = good_day();
    d.pos_gse[1][0] = -1e31;
    values("fill-pos", &d, "pos_gse", L1Rule::FillValue);
    let mut d = good_day();
    d.sun_epoch[4] = i64::MIN;
    values("fill-sun", &d, "sun_epoch", L1Rule::FillValue);
    // In b_123 the fill value is legitimate: accepted, counted and warned about.
    let mut d = good_day();
    d.b_123[50] = [-1e31; 3];
    d.b_123[51][2] = -1e31;
    let p = path_for("fill-b", &d);
    write_variant(&p, &d, &Variant::default());
    let r = l1::read_day(&p).unwrap();
    assert_eq!(r.n_fill, 2);
    assert!(r
        .warnings
        .iter()
        .any(|w| w.rule == WarnRule::FilledSamples && w.variable == "b_123"));
}

#[test]
fn range_value_other_than_0_or_1() {
    let mut d = good_day();
    d.range[77] = 2;
    values("range", &d, "range", L1Rule::RangeCode);
}

#[test]
fn sun_pulse_spacing_far_from_nominal() {
    // Pulses every 7 s: not a 20 s spin.
    let mut d = good_day();
    let t0 = d.sun_epoch[0];
    let t1 = *d.sun_epoch.last().unwrap();
    d.sun_epoch = (t0..t1).step_by(7_000_000_000).collect();
    values("sun-7s", &d, "sun_epoch", L1Rule::SunPulseSpacing);
    // One odd spacing of 27 s inside a 20 s train.
    let mut d = good_day();
    for t in d.sun_epoch.iter_mut().skip(300) {
        *t += 7_000_000_000;
    }
    values("sun-odd", &d, "sun_epoch", L1Rule::SunPulseSpacing);
    // Missing pulses (a spacing of 3 spins) can still be used: a warning.
    let mut d = good_day();
    d.sun_epoch.drain(100..102);
    let p = path_for("sun-missing", &d);
    write_variant(&p, &d, &Variant::default());
    let r = l1::read_day(&p).unwrap();
    assert!(r
        .warnings
        .iter()
        .any(|w| w.rule == WarnRule::MissingSunPulses));
}

#[test]
fn non_unit_spin_axis() {
    let mut d = good_day();
    d.spin_axis_gse[11] = [0.0, 0.1, 1.0];
    values("axis", &d, "spin_axis_gse", L1Rule::SpinAxisNotUnit);
}

#[test]
fn truncated_empty_and_non_hdf5_files() {
    let d = good_day();
    let p = path_for("trunc", &d);
    write_variant(&p, &d, &Variant::default());
    let bytes = std::fs::read(&p).unwrap();
    for cut in [bytes.len() / 2, bytes.len() - 1, 4096, 100, 20] {
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = l1::read_day(&p).expect_err("truncated");
        assert!(e.has("(file)", L1Rule::Truncated), "cut {cut}: {e}");
    }
    std::fs::write(&p, b"").unwrap();
    assert!(l1::read_day(&p)
        .unwrap_err()
        .has("(file)", L1Rule::Truncated));
    std::fs::write(&p, b"CDF\x01 this is not a NetCDF-4 file at all").unwrap();
    assert!(l1::read_day(&p).unwrap_err().has("(file)", L1Rule::NotHdf5));
    // NetCDF-3 classic is not NetCDF-4.
    let mut f = netcdf::create_with(&p, netcdf::Options::CLASSIC).unwrap();
    f.add_dimension("time", 1).unwrap();
    f.close().unwrap();
    assert!(l1::read_day(&p).unwrap_err().has("(file)", L1Rule::NotHdf5));
}

#[test]
fn bad_file_name() {
    let d = good_day();
    let p = tmpdir("badname").join("mms1_afg_l1_20160702.nc");
    write_variant(&p, &d, &Variant::default());
    assert!(l1::read_day(&p)
        .unwrap_err()
        .has("(file name)", L1Rule::BadFileName));
}

#[test]
fn prior_calibration_rules() {
    let dir = tmpdir("prior");
    let p = dir.join("mms1_afg_prior_cal_v1.0.0.csv");
    std::fs::write(&p, PRIOR).unwrap();
    let t = l1::read_prior(&p).unwrap();
    assert_eq!(t.rows.len(), 2);
    let no_high: String = PRIOR
        .lines()
        .filter(|l| !l.contains(",high,"))
        .map(|l| format!("{l}\n"))
        .collect();
    let cases: Vec<(String, &str)> = vec![
        (no_high, "range"),
        (
            PRIOR
                .replace(",O3\n", ",O3,Q\n")
                .replace("-1.25\n", "-1.25,1\n")
                .replace("-3.00\n", "-3.00,1\n"),
            "Q",
        ),
        (PRIOR.replace("0.9987", "1.9"), "G2"),
        (PRIOR.replace(",-0.0007,", ",0.7,"), "U3b"),
        (
            PRIOR.replace("# version: 1.0.0", "# version: 1.0.1"),
            "version",
        ),
    ];
    for (text, col) in cases {
        std::fs::write(&p, &text).unwrap();
        let e = l1::read_prior(&p).expect_err(col);
        assert_eq!(
            (e.rule, e.variable.as_str(), e.file.as_path()),
            (L1Rule::Prior, col, p.as_path()),
            "{e}"
        );
    }
}

#[test]
fn archive_picks_highest_version_and_reports_others() {
    let root = tmpdir("archive");
    let mut d = good_day();
    for v in [(1, 2, 0), (1, 10, 0), (1, 9, 9)] {
        d.version = fgmcal::types::Version(v.0, v.1, v.2);
        let p = d.archive_path(&root);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        l1::write_day(&p, &d, None).unwrap();
    }
    std::fs::write(root.join("README.txt"), "not data").unwrap();
    let a = l1::Archive::scan(&root).unwrap();
    let days = a.days.values().next().unwrap();
    assert_eq!(days.len(), 1);
    assert_eq!(
        days.values().next().unwrap().version,
        fgmcal::types::Version(1, 10, 0)
    );
    assert_eq!(a.ignored.len(), 3, "{:?}", a.ignored);
}

/// A neighbouring day read for its aux margins alone: its field series are not
/// read (so a bad field does not stop the span), every aux rule still applies.
#[test]
fn aux_only_read_checks_the_aux_and_skips_the_field() {
    let d = good_day();
    let p = path_for("aux-good", &d);
    write_variant(&p, &d, &Variant::default());
    let r = l1::read_day_aux(&p).unwrap();
    assert!(r.day.epoch.is_empty() && r.day.b_123.is_empty() && r.day.range.is_empty());
    assert_eq!(r.day.hk_epoch, d.hk_epoch);
    assert_eq!(r.day.temp_sensor, d.temp_sensor);
    assert_eq!(r.day.sun_epoch, d.sun_epoch);
    assert_eq!(r.day.pos_gse, d.pos_gse);
    assert_eq!(r.day.spin_axis_gse, d.spin_axis_gse);
    assert_eq!(r.day.sensor1_azimuth_deg, d.sensor1_azimuth_deg);
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    // A NaN field sample: the full read refuses the file, the aux read does not.
    let mut bad_field = good_day();
    bad_field.b_123[10][1] = f32::NAN;
    let p = path_for("aux-nan-b", &bad_field);
    write_variant(&p, &bad_field, &Variant::default());
    assert!(l1::read_day(&p).is_err());
    assert_eq!(l1::read_day_aux(&p).unwrap().day.sun_epoch, d.sun_epoch);
    // Bad aux: refused by both, with the same rule.
    let mut bad_aux = good_day();
    bad_aux.spin_axis_gse[11] = [0.0, 0.1, 1.0];
    let p = path_for("aux-axis", &bad_aux);
    write_variant(&p, &bad_aux, &Variant::default());
    let e = l1::read_day_aux(&p).expect_err("a non-unit spin axis is refused");
    assert!(e.has("spin_axis_gse", L1Rule::SpinAxisNotUnit), "{e}");
    let mut bad_hk = good_day();
    bad_hk.hk_epoch[5] = bad_hk.hk_epoch[4];
    let p = path_for("aux-dup-hk", &bad_hk);
    write_variant(&p, &bad_hk, &Variant::default());
    let e = l1::read_day_aux(&p).expect_err("a duplicate hk time is refused");
    assert!(e.has("hk_epoch", L1Rule::NotIncreasing), "{e}");
    // A missing aux variable is refused; a missing field variable is not read.
    for (var, refused) in [("sun_epoch", true), ("b_123", false)] {
        let p = path_for(&format!("aux-missing-{var}"), &d);
        write_variant(
            &p,
            &d,
            &Variant {
                drop_var: Some(var),
                ..Default::default()
            },
        );
        assert_eq!(l1::read_day_aux(&p).is_err(), refused, "{var}");
    }
}

/// Spans read through a day cache equal spans read without it, and a file
/// rewritten after it was cached is read again.
#[test]
fn day_cache_gives_the_same_span_and_notices_a_rewrite() {
    use fgmcal::l1::{load_span, load_span_cached, DayCache, DayFile};
    use fgmcal::time::Tt2000;
    let d = good_day();
    let p = path_for("cache", &d);
    write_variant(&p, &d, &Variant::default());
    let days: std::collections::BTreeMap<_, _> = [(
        d.date,
        DayFile {
            path: p.clone(),
            version: d.version,
        },
    )]
    .into();
    let t0 = Tt2000::from_date(d.date).unwrap();
    let t1 = Tt2000(t0.0 + 7 * 3_600_000_000_000);
    let cache = DayCache::new(2);
    let plain = load_span(&days, t0, t1, 600.0).unwrap();
    assert!(!plain.epoch.is_empty());
    let a = load_span_cached(&days, t0, t1, 600.0, Some(&cache)).unwrap();
    let b = load_span_cached(&days, t0, t1, 600.0, Some(&cache)).unwrap();
    for s in [&a, &b] {
        assert_eq!(s.epoch, plain.epoch);
        assert_eq!(s.b_123, plain.b_123);
        assert_eq!(s.sun_epoch, plain.sun_epoch);
        assert_eq!(s.temp_sensor, plain.temp_sensor);
    }
    // Rewritten with other field values: the cache must not hand back the old day.
    let mut e = good_day();
    e.b_123.iter_mut().for_each(|b| b[0] += 1.0);
    std::thread::sleep(std::time::Duration::from_millis(20));
    write_variant(&p, &e, &Variant::default());
    let c = load_span_cached(&days, t0, t1, 600.0, Some(&cache)).unwrap();
    assert_eq!(c.b_123[0][0], a.b_123[0][0] + 1.0);
}
