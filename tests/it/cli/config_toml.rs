//! The TOML configuration: every `Config` field documented once, the printed
//! defaults parse back to `Config::default()`, partial files keep the other
//! defaults, and unknown keys or wrong types are errors naming file, key and fix.

use fgmcal::config::{config_keys, defaults_toml, keys::KEYS, parse, ConfigError};
use fgmcal::pipeline::Config;
use std::collections::BTreeSet;
use std::path::Path;

#[test]
fn every_field_documented_once() {
    let fields: BTreeSet<String> = config_keys().into_iter().collect();
    let docs: Vec<&str> = KEYS.iter().map(|k| k.key).collect();
    let doc_set: BTreeSet<String> = docs.iter().map(|s| s.to_string()).collect();
    assert_eq!(docs.len(), doc_set.len(), "a key is documented twice");
    let missing: Vec<_> = fields.difference(&doc_set).collect();
    let stale: Vec<_> = doc_set.difference(&fields).collect();
    assert!(
        missing.is_empty(),
        "Config fields without documentation: {missing:?}"
    );
    assert!(
        stale.is_empty(),
        "documented keys that are no Config field: {stale:?}"
    );
    for k in KEYS {
        assert!(!k.unit.is_empty() && !k.doc.is_empty(), "{}", k.key);
    }
}

#[test]
fn printed_defaults_parse_back() {
    let text = defaults_toml();
    let c = parse(&text, Path::new("defaults.toml")).unwrap();
    assert_eq!(c, Config::default());
    // One comment line per key.
    assert!(text.lines().filter(|l| l.starts_with("# ")).count() >= KEYS.len());
    assert_eq!(
        parse("", Path::new("empty.toml")).unwrap(),
        Config::default()
    );
}

#[test]
fn partial_file_keeps_the_other_defaults() {
    let c = parse(
        "[tempmodel]\nblock_orbits = 5\n[tempmodel.thermal]\nmax_gap_s = 600\n[intervals]\ncadence_s = 0.125\n[products]\nformats = [\"h5\"]\n",
        Path::new("p.toml"),
    )
    .unwrap();
    let mut want = Config::default();
    want.tempmodel.block_orbits = 5;
    want.tempmodel.thermal.max_gap_s = 600.0;
    want.intervals.cadence_s = Some(0.125);
    want.products.formats = vec![fgmcal::io::dataset::Format::H5];
    assert_eq!(c, want);
}

#[test]
fn unknown_keys_and_bad_values_name_file_key_and_fix() {
    let e = parse("[tempmodel]\nblock_orbit = 7\n", Path::new("/etc/run.toml")).unwrap_err();
    assert!(matches!(e, ConfigError::UnknownKey { .. }));
    let m = e.to_string();
    for s in [
        "/etc/run.toml",
        "tempmodel.block_orbit",
        "did you mean `tempmodel.block_orbits`",
        "fix:",
    ] {
        assert!(m.contains(s), "{m}");
    }
    let e = parse("colour = 1\n", Path::new("a.toml")).unwrap_err();
    assert!(e.to_string().contains("unknown key `colour`"), "{e}");
    let e = parse(
        "[compress]\ntolerance_nt = \"small\"\n",
        Path::new("b.toml"),
    )
    .unwrap_err();
    let m = e.to_string();
    assert!(matches!(e, ConfigError::BadValue { .. }), "{m}");
    for s in ["b.toml", "compress.tolerance_nt", "nT", "fix:"] {
        assert!(m.contains(s), "{m}");
    }
    let e = parse("orbit = 3\n", Path::new("c.toml")).unwrap_err();
    assert!(e.to_string().contains("table"), "{e}");
    let e = parse("[orbit\n", Path::new("d.toml")).unwrap_err();
    assert!(matches!(e, ConfigError::Syntax { .. }) && e.to_string().contains("d.toml"));
}
