//! tests/python/sensor_model.py, the contract's sensor model written with NumPy
//! alone: its input prior and one call.

use std::path::Path;

/// A prior calibration (contract §4) with one row per range, each value written so
/// that it parses back exactly.
pub fn prior_csv(low: [f64; 12], high: [f64; 12]) -> String {
    let row = |range: &str, v: [f64; 12]| {
        let cells: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
        format!("2016-01-01T00:00:00Z,{range},{}\n", cells.join(","))
    };
    format!(
        "# sc: mms1\n# inst: afg\n# version: 1.0.0\n\
         valid_from_utc,range,G1,G2,G3,dTheta1,dTheta2,dPhi1,dPhi2,U3a,U3b,O1,O2,O3\n{}{}",
        row("low", low),
        row("high", high)
    )
}

/// Runs the script on `input` (its IN.json) through `dir/in<tag>.json` and
/// `dir/out<tag>.json`; its OUT.json.
pub fn run(dir: &Path, tag: &str, input: &serde_json::Value) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/sensor_model.py");
    let (fin, fout) = (
        dir.join(format!("in{tag}.json")),
        dir.join(format!("out{tag}.json")),
    );
    std::fs::write(&fin, input.to_string()).unwrap();
    let o = super::spawn::command(super::python())
        .arg(&script)
        .arg(&fin)
        .arg(&fout)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(&fout).unwrap()).unwrap()
}
