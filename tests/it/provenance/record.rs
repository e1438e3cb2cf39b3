//! `provenance::parse_record`: real records parse; a missing field, a field of
//! another type or a broken rule is a typed error naming the field; mangled text
//! never panics.

use fgmcal::provenance::{
    parse_record, InputRef, ProvenanceError, Record, RecordForm, Software, TableRef,
};
use rand::{Rng, SeedableRng};

fn input(path: &str) -> InputRef {
    InputRef {
        path: path.into(),
        size: 1234,
        sha256: "ab".repeat(32),
        data_version: "1.0.0".into(),
    }
}

fn product() -> Record {
    Record {
        schema: "fgmcal/provenance/1".into(),
        software: Software::this(),
        parameters: serde_json::json!({"estimator": {"sigma_threshold_nt": 0.05}}),
        inputs: vec![input(
            "mms1/afg/srvy/l1/2016/07/mms1_afg_srvy_l1_20160702_v1.0.0.nc",
        )],
        tables: vec![TableRef {
            id: "mms1_afg_cal@1.2.0".into(),
            version: "1.2.0".into(),
            kind: "final".into(),
            path: "mms1/afg/cal/mms1_afg_cal_v1.2.0.csv".into(),
            sha256: "cd".repeat(32),
            parents: vec![input("mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv")],
            rows_sha256: Some("ab".repeat(32)),
        }],
        prior: None,
        orbits: vec![479, 480],
        generation_time: "2026-05-28T20:26:40Z".into(),
        data_sha256: "ef".repeat(32),
    }
}

fn edit(r: &Record, f: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v = serde_json::to_value(r).unwrap();
    f(&mut v);
    v.to_string()
}

#[test]
fn good_records_of_both_forms_parse() {
    let p = product();
    let back = parse_record(&serde_json::to_string(&p).unwrap()).unwrap();
    assert_eq!(back, p);
    assert_eq!(back.form(), RecordForm::Product);
    // The offsets form, as run_offsets writes it.
    let o = serde_json::json!({
        "schema": "fgmcal/provenance/1",
        "software": Software::this(),
        "parameters": {},
        "inputs": [input("mms1/afg/srvy/l1/2016/07/mms1_afg_srvy_l1_20160702_v1.0.0.nc")],
        "prior": input("mms1/afg/cal/mms1_afg_prior_cal_v1.0.0.csv"),
        "orbits": [479],
    });
    let r = parse_record(&o.to_string()).unwrap();
    assert_eq!(r.form(), RecordForm::Offsets);
    assert!(r.prior.is_some());
}

#[test]
fn malformed_fields_are_named() {
    let p = product();
    let cases: Vec<(String, &str)> = vec![
        (
            edit(&p, |v| {
                v.as_object_mut().unwrap().remove("data_sha256");
            }),
            "data_sha256",
        ),
        (
            edit(&p, |v| {
                v["software"].as_object_mut().unwrap().remove("revision");
            }),
            "software.revision",
        ),
        (
            edit(&p, |v| v["inputs"][0]["sha256"] = "xyz".into()),
            "inputs[0].sha256",
        ),
        (
            edit(&p, |v| v["inputs"][0]["size"] = (-3).into()),
            "inputs[0].size",
        ),
        (
            edit(&p, |v| v["inputs"][0]["path"] = "../../etc/passwd".into()),
            "inputs[0].path",
        ),
        (
            edit(&p, |v| v["inputs"][0]["path"] = "/abs/x.nc".into()),
            "inputs[0].path",
        ),
        (
            edit(&p, |v| v["tables"][0]["parents"][0]["sha256"] = 7.into()),
            "tables[0].parents[0].sha256",
        ),
        (
            edit(&p, |v| v["tables"][0]["rows_sha256"] = "short".into()),
            "tables[0].rows_sha256",
        ),
        (edit(&p, |v| v["orbits"][1] = "x".into()), "orbits[1]"),
        (
            edit(&p, |v| v["generation_time"] = "yesterday".into()),
            "generation_time",
        ),
        (
            edit(&p, |v| v["schema"] = "fgmcal/provenance/9".into()),
            "schema",
        ),
        (edit(&p, |v| v["tables"] = serde_json::json!([])), "tables"),
        (edit(&p, |v| v["parameters"] = "none".into()), "parameters"),
    ];
    for (text, field) in cases {
        let e = parse_record(&text).expect_err(field);
        let named = match &e {
            ProvenanceError::Missing { field: f, .. }
            | ProvenanceError::Type { field: f, .. }
            | ProvenanceError::Rule { field: f, .. } => f.clone(),
            other => panic!("{field}: unexpected {other:?}"),
        };
        assert_eq!(named, field, "{e}");
        assert!(e.to_string().contains(field), "{e}");
    }
    assert!(matches!(
        parse_record("{"),
        Err(ProvenanceError::Json { .. })
    ));
    assert!(matches!(
        parse_record("[]"),
        Err(ProvenanceError::Type { .. })
    ));
    // In a file: the error names it.
    let e = ProvenanceError::Missing {
        field: "inputs".into(),
        form: "product",
    }
    .in_file(std::path::Path::new("/x/y.nc"));
    assert!(e.to_string().starts_with("/x/y.nc: "), "{e}");
}

#[test]
fn mangled_text_never_panics() {
    let good = serde_json::to_string(&product()).unwrap();
    let bytes = good.as_bytes();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let alphabet = b"{}[]\",:0123456789.-eE aZ\\u\x00";
    let mut ok = 0;
    for _ in 0..20_000 {
        let mut b = bytes.to_vec();
        for _ in 0..rng.gen_range(1..6) {
            let i = rng.gen_range(0..b.len());
            match rng.gen_range(0..3) {
                0 => b[i] = alphabet[rng.gen_range(0..alphabet.len())],
                1 => {
                    b.remove(i);
                }
                _ => b.truncate(i),
            }
            if b.is_empty() {
                break;
            }
        }
        let text = String::from_utf8_lossy(&b);
        ok += usize::from(parse_record(&text).is_ok());
    }
    // Measured 1 427 of 20 000 (7.1 %): a mangle that hits a digit, a space or a
    // letter inside a string can leave a valid record. At most 10 %: a parser that
    // let a missing field, a wrong type or a broken rule through would accept more.
    assert!(ok <= 2_000, "{ok} of 20 000 mangled records parse");
    // Deep nesting is refused, not a stack overflow.
    let deep = "[".repeat(100_000);
    assert!(parse_record(&deep).is_err());
    let deep_obj = format!("{{\"parameters\":{}}}", "[".repeat(50_000));
    assert!(parse_record(&deep_obj).is_err());
}

#[test]
fn schema_document_is_complete() {
    // Every type a field names is a value type the checker knows or a record type
    // the document defines; every required field of a form is a record field.
    let s = fgmcal::schema::provenance();
    let known = [
        "string",
        "uint",
        "int",
        "object",
        "sha256",
        "utc_seconds",
        "relative_path",
        "schema_id",
    ];
    for (t, fields) in &s.types {
        for f in fields {
            let base = f
                .kind
                .strip_prefix("array<")
                .and_then(|k| k.strip_suffix('>'))
                .unwrap_or(&f.kind);
            assert!(
                known.contains(&base) || s.types.contains_key(base),
                "{t}.{}: unknown type {}",
                f.name,
                f.kind
            );
        }
    }
    let record = &s.types["record"];
    for form in &s.forms {
        assert!(record.iter().any(|f| f.name == form.selected_by));
        for r in &form.required {
            assert!(record.iter().any(|f| &f.name == r), "{}: {r}", form.name);
        }
    }
    assert_eq!(s.record_schema_id, fgmcal::provenance::RECORD_SCHEMA);
}
