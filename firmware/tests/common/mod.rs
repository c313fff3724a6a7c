//! Helpers shared by the tests against `tests/data/r2-arm/dynamics_reference.json`.

use serde_json::Value;

/// The pinocchio reference values of the default arm.
pub fn reference() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/r2-arm/dynamics_reference.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("reference file")).unwrap()
}

/// Every number of a (nested) JSON array, row-major.
pub fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        _ => panic!("not numeric"),
    }
}

/// Relative error against the reference's scale (max |ref|, at least 1).
pub fn check(name: &str, case: &str, ours: &[f64], theirs: &[f64], tol: f64) {
    assert_eq!(ours.len(), theirs.len(), "{case} {name}");
    let scale = theirs.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!((a - b).abs() <= tol * scale, "{case} {name}[{k}]: {a} vs {b} (tol {tol}, scale {scale})");
    }
}
