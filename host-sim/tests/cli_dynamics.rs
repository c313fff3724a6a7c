//! `armbus dynamics` and `armbus gains` as a user runs them: the JSON of `armbus dynamics --urdf`
//! on the three URDFs of the default arm against pinocchio's reference values (≤ 1e-9 relative),
//! the singular-M report, argument errors, and the gain check's verdicts and exit codes.

use std::process::Command;

use serde_json::Value;

fn armbus(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_armbus")).args(args).output().expect("run armbus");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn data(name: &str) -> String {
    format!("{}/../tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("not numeric: {other}"),
    }
}

fn list(v: &Value) -> String {
    flat(v).iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(",")
}

fn check(what: &str, ours: &Value, theirs: &Value, tol: f64) {
    let (a, b) = (flat(ours), flat(theirs));
    assert_eq!(a.len(), b.len(), "{what}");
    let scale = b.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!((x - y).abs() <= tol * scale, "{what}[{k}]: {x} vs {y}");
    }
}

#[test]
fn dynamics_json_matches_pinocchio_on_every_urdf() {
    let reference: Value =
        serde_json::from_str(&std::fs::read_to_string(data("r2-arm/dynamics_reference.json")).unwrap()).unwrap();
    let mut n = 0;
    for model in ["r2_arm", "r2_arm_hang", "r2_arm_j3shoulder"] {
        let m = &reference["models"][model];
        let urdf = data(&format!("r2-arm/{}", m["urdf"].as_str().unwrap()));
        for c in m["cases"].as_array().unwrap() {
            let name = format!("{model}/{}", c["name"].as_str().unwrap());
            let (code, out, err) = armbus(&[
                "dynamics",
                "--urdf",
                &urdf,
                "--tip",
                "tip",
                "--q",
                &list(&c["q"]),
                "--qd",
                &list(&c["qd"]),
                "--gravity",
                "0,0,-9.81",
                "--json",
            ]);
            assert_eq!(code, 0, "{name}: {err}");
            let j: Value = serde_json::from_str(&out).unwrap();
            for (ours, theirs) in [
                ("tip_position", "tip_position"),
                ("tip_rotation", "tip_rotation"),
                ("M", "M"),
                ("C_qd", "Cqd"),
                ("g", "g"),
                ("J", "J"),
                ("Jdot_qd", "Jdot_qd"),
            ] {
                check(&format!("{name} {ours}"), &j[ours], &c[theirs], 1e-9);
            }
            if c["M_singular"].as_bool() == Some(true) {
                assert!(j["Lambda"].is_null(), "{name}");
                assert!(j["errors"][0].as_str().unwrap().contains("not positive definite"), "{name}");
            } else if c.get("Lambda").is_some() {
                check(&format!("{name} Lambda"), &j["Lambda"], &c["Lambda"], 1e-9);
            }
            n += 1;
        }
    }
    assert_eq!(n, 24);
}

#[test]
fn dynamics_argument_errors_are_clear() {
    let (code, _, err) = armbus(&["dynamics", "--q", "0,0"]);
    assert_eq!(code, 2);
    assert!(err.contains("--q: 2 values, the arm has 7 joints"), "{err}");
    let (code, _, err) = armbus(&["dynamics", "--q", "0,0,0,x,0,0,0"]);
    assert_eq!(code, 2);
    assert!(err.contains("`x` is not a number"), "{err}");
    let (code, _, err) = armbus(&["dynamics", "--urdf", "/nonexistent.urdf", "--q", "0"]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot read the URDF"), "{err}");
    let (code, _, err) =
        armbus(&["dynamics", "--urdf", &data("r2-arm/r2_arm.urdf"), "--tip", "wrist", "--q", "0,0,0,0,0,0,0"]);
    assert_eq!(code, 2);
    assert!(err.contains("tip frame `wrist` is not a link"), "{err}");
    // Text output names the joints and prints Λ.
    let (code, out, _) = armbus(&["dynamics", "--q", "0,0,0,1.5707963267948966,0,0,0"]);
    assert_eq!(code, 0);
    assert!(out.contains("J1 J2 J3 J4 J5 J6 J7") && out.contains("Λ"), "{out}");
}

#[test]
fn gains_verdicts_and_exit_codes() {
    let (code, out, _) = armbus(&["gains", "--scenario", "paper-sim2"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("verdict: STABLE"), "{out}");
    let (code, out, _) = armbus(&["gains", "--scenario", "paper-sim2", "--period-us", "1000", "--json"]);
    assert_eq!(code, 1);
    let j: Value = serde_json::from_str(&out).unwrap();
    for l in j["laws"].as_array().unwrap() {
        assert_eq!(l["stable"], false);
        assert!(l["spectral_radius"].as_f64().unwrap() > 1.0);
        let s = l["max_gain_scale"].as_f64().unwrap();
        assert!((s - 0.141).abs() < 1e-3, "{s}");
    }
    // With the bus runtime's one-period command delay the paper's gains fail even at 10 kHz.
    let (code, out, _) = armbus(&["gains", "--scenario", "paper-sim2", "--delay-periods", "1", "--json"]);
    assert_eq!(code, 1, "{out}");
    let j: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["delay_periods"], 1);
    let t = j["laws"][0]["max_period_s"].as_f64().unwrap();
    assert!((t - 70.5e-6).abs() < 1e-6, "{t}");
    // The exact model takes up to 3 whole periods (and an extra delay in µs); beyond, a refusal.
    let (code, out, _) = armbus(&["gains", "--scenario", "paper-sim2", "--delay-periods", "2", "--json"]);
    assert_eq!(code, 1, "{out}");
    let (code, _, err) = armbus(&["gains", "--scenario", "paper-sim2", "--delay-periods", "4"]);
    assert_eq!(code, 2);
    assert!(err.contains("0..=3"), "{err}");
    let (code, _, err) = armbus(&["gains", "--scenario", "paper-sim2", "--extra-delay-us=-5"]);
    assert_eq!(code, 2);
    assert!(err.contains("--extra-delay-us"), "{err}");
    let (code, _, err) = armbus(&["gains", "--scenario", "no-such"]);
    assert_eq!(code, 2);
    assert!(err.contains("built-in scenarios are paper-sim1, paper-sim2"), "{err}");
}

#[test]
fn gains_of_a_scenario_file_with_a_urdf() {
    let dir = std::env::temp_dir().join(format!("armbus-gains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("s.toml");
    std::fs::write(
        &file,
        format!(
            r#"name = "bus-rate"
[arm]
urdf = "{}"
tip = "tip"
gravity = [0.0, 0.0, 0.0]
[control]
period_us = 1000
laws = ["gauss", "min-accel"]
[gains]
K = [200.0, 200.0, 200.0, 10.0, 10.0, 10.0]
B = [40.0, 40.0, 40.0, 0.5, 0.5, 0.5]
Kj = [0.0, 0.0, 20.0, 0.0, 0.0, 0.0, 0.0]
Bj = 0.1
[start]
q = [0.0, 0.0, 0.0, 1.5707963267948966, 0.0, 0.0, 0.0]
[gain_check]
configurations = [[0.3, 0.2, -0.2, 1.2, 0.1, 0.2, 0.1]]
"#,
            data("r2-arm/r2_arm.urdf")
        ),
    )
    .unwrap();
    let (code, out, err) = armbus(&["gains", "--scenario", file.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out} {err}");
    let j: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["configurations"], 2);
    std::fs::write(&file, "name = \"x\"\n[control]\nperiod_us = 0\nlaws = []\n").unwrap();
    let (code, _, err) = armbus(&["gains", "--scenario", file.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("gains"), "a missing section is named: {err}");
    std::fs::remove_dir_all(&dir).ok();
}
