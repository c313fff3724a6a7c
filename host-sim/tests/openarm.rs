//! The OpenArm v1.0 arm (built-in arm `openarm`, `host-sim/arms/openarm/`): armbus' kinematics and
//! dynamics against pinocchio 4.1's values at 8 states (`tests/data/openarm/dynamics_reference.json`),
//! ≤ 1e-9 relative in f64; its joint limits from the URDF; the arm as a scenario file names it and
//! as `armbus dynamics --urdf ... --tip openarm_tool` prints it.

use armbus_sim::profiles::LoadScenario as _;
use std::process::Command;

use armbus_firmware::dynamics::{coriolis, crba, gravity};
use armbus_firmware::kinematics::{forward_kinematics, jacobian, jdot_qd, Data};
use armbus_firmware::model::{Friction, Model};
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::rig::assemble::builtin_arm;
use nalgebra::{SMatrix, SVector, Vector3};
use serde_json::Value;

fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("not numeric: {other}"),
    }
}

/// The largest error relative to the reference's largest magnitude (at least 1).
fn err(ours: &[f64], theirs: &Value) -> f64 {
    let b = flat(theirs);
    assert_eq!(ours.len(), b.len());
    let scale = b.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    ours.iter().zip(&b).map(|(x, y)| (x - y).abs() / scale).fold(0.0, f64::max)
}

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

fn reference() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/openarm/dynamics_reference.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn model() -> Model<f64, 7> {
    let chain = builtin_arm("openarm", None, &[]).unwrap();
    assert_eq!(chain.joint_names, (1..=7).map(|i| format!("openarm_joint{i}")).collect::<Vec<_>>());
    assert_eq!(chain.tip, "openarm_tool");
    let mut m = chain.model::<7>(Vector3::new(0.0, 0.0, -9.81)).unwrap();
    for j in &mut m.joints {
        j.friction = Friction::none();
    }
    m
}

#[test]
fn openarm_matches_pinocchio() {
    let r = reference();
    assert_eq!(r["tip_frame"], "openarm_tool");
    let model = model();
    let mut data = Data::default();
    let v7 = |v: &Value| SVector::<f64, 7>::from_column_slice(&flat(v));
    let mut worst = 0.0f64;
    let states = r["states"].as_array().unwrap();
    assert_eq!(states.len(), 8);
    for s in states {
        let (q, qd) = (v7(&s["q"]), v7(&s["qd"]));
        forward_kinematics(&model, &mut data, &q);
        let j = jacobian(&data);
        let m = crba(&model, &data);
        for e in [
            err(data.tip_m.as_slice(), &s["tip_position_world"]),
            err(&rows(&data.tip_rotation), &s["tip_rotation_world"]),
            err(&rows(&j), &s["jacobian_lwa"]),
            err(jdot_qd(&data, &qd).as_slice(), &s["jdot_qd_classical"]),
            err(&rows(&m), &s["mass_matrix"]),
            err(coriolis(&model, &data, &qd).as_slice(), &s["coriolis_times_qd"]),
            err(gravity(&model, &data).as_slice(), &s["gravity_torque"]),
        ] {
            worst = worst.max(e);
        }
    }
    eprintln!("OpenArm against pinocchio, 8 states: worst relative error {worst:e}");
    assert!(worst <= 1e-9, "{worst}");
}

#[test]
fn the_urdf_limits_are_the_joints_limits() {
    let chain = builtin_arm("openarm", None, &[]).unwrap();
    let effort: Vec<f64> = chain.joints.iter().map(|j| j.torque_limit_nm).collect();
    assert_eq!(effort, [40.0, 40.0, 27.0, 27.0, 7.0, 7.0, 7.0]);
    let lower: Vec<f64> = chain.joints.iter().map(|j| j.position_limits_rad.0).collect();
    let upper: Vec<f64> = chain.joints.iter().map(|j| j.position_limits_rad.1).collect();
    assert_eq!(lower[0], -1.396263);
    assert_eq!(upper[0], 3.490659);
    assert_eq!((lower[3], upper[3]), (0.0, 2.443461));
    // ±45° as the URDF writes it (6 digits), not π/4.
    let quarter: f64 = "0.785398".parse().unwrap();
    assert_eq!((lower[5], upper[5]), (-quarter, quarter));
    // Another frame of the arm as the tip; a frame it does not have is refused by name.
    assert_eq!(builtin_arm("openarm", Some("openarm_link8"), &[]).unwrap().tip, "openarm_link8");
    let e = builtin_arm("openarm", Some("nope"), &[]).unwrap_err().to_string();
    assert!(e.contains("nope"), "{e}");
    assert!(builtin_arm("ur5", None, &[]).unwrap_err().to_string().contains("built-in: r2, openarm"));
}

#[test]
fn a_scenario_file_names_the_arm_and_the_cli_prints_its_dynamics() {
    let text = armbus_sim::profiles::built_in_text("paper-sim2")
        .unwrap()
        .replace("builtin = \"r2\"\ngravity = [0.0, 0.0, 0.0]", "builtin = \"openarm\"");
    let s = Scenario::parse(&text.replace("1.5707963267948966", "1.2"), None).unwrap();
    let chain = armbus_sim::cli::scenario_arm(&s).unwrap();
    assert_eq!(chain.len(), 7);
    let bad = Scenario::parse(&text.replace("\"openarm\"", "\"ur5\""), None);
    assert!(bad.unwrap_err().to_string().contains("openarm"));
    // The CLI on the copied URDF at state 3 of the reference.
    let r = reference();
    let st = &r["states"][3];
    let csv = |v: &Value| flat(v).iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(",");
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/arms/openarm/openarm_v10_arm.urdf");
    let out = Command::new(env!("CARGO_BIN_EXE_armbus"))
        .args([
            "dynamics",
            "--urdf",
            urdf,
            "--tip",
            "openarm_tool",
            "--q",
            &csv(&st["q"]),
            "--qd",
            &csv(&st["qd"]),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let d: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(err(&flat(&d["M"]), &st["mass_matrix"]) <= 1e-9);
    assert!(err(&flat(&d["g"]), &st["gravity_torque"]) <= 1e-9);
    assert!(err(&flat(&d["Jdot_qd"]), &st["jdot_qd_classical"]) <= 1e-9);
}
