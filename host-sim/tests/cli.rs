//! `armbus budget` and `armbus dbc` as a user runs them.

use std::process::Command;

fn armbus(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_armbus")).args(args).output().expect("run armbus");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned())
}

fn budget_json(args: &[&str]) -> serde_json::Value {
    let mut a = vec!["budget", "--json"];
    a.extend_from_slice(args);
    let (code, out) = armbus(&a);
    assert_eq!(code, 0, "{out}");
    serde_json::from_str(&out).expect("JSON")
}

#[test]
fn fd_1khz_target_met() {
    let j = budget_json(&[
        "--bus",
        "fd",
        "--nominal",
        "1000000",
        "--data",
        "5000000",
        "--joints",
        "7",
        "--rate-hz",
        "1000",
    ]);
    let load = j["worst_case_load"].as_f64().unwrap();
    assert!(load > 0.3 && load <= 0.50, "{load}");
    assert!(j["typical_load"].as_f64().unwrap() < load);
    assert_eq!(j["feasible"], true);
    assert_eq!(j["frames"].as_array().unwrap().len(), 1 + 1 + 7 + 7 + 1);
}

#[test]
fn classic_500hz_target_met() {
    let j = budget_json(&["--bus", "classic", "--nominal", "1000000", "--joints", "7", "--rate-hz", "500"]);
    let load = j["worst_case_load"].as_f64().unwrap();
    assert!(load > 0.5 && load <= 0.70, "{load}");
    assert_eq!(j["feasible"], true);
}

#[test]
fn classic_1khz_refused_plainly() {
    let j = budget_json(&["--bus", "classic", "--joints", "7", "--rate-hz", "1000"]);
    assert_eq!(j["feasible"], false);
    assert!(j["worst_case_load"].as_f64().unwrap() > 1.0);
    let (code, text) = armbus(&["budget", "--bus", "classic", "--rate-hz", "1000", "--check"]);
    assert_eq!(code, 1);
    assert!(text.contains("verdict: DOES NOT FIT"), "{text}");
    let (code, text) = armbus(&["budget", "--bus", "fd", "--check"]);
    assert_eq!(code, 0);
    assert!(text.contains("verdict: FITS"), "{text}");
}

#[test]
fn bad_arguments_are_errors() {
    let (code, _) = armbus(&["budget", "--joints", "32"]);
    assert_eq!(code, 2);
    let (code, _) = armbus(&["budget", "--rate-hz", "0"]);
    assert_eq!(code, 2);
    // A Damiao bus holds 1..=15 motors on the OpenArm id assignment, and its MIT command carries
    // its own kd (no damping codes to add).
    let (code, _) = armbus(&["budget", "--profile", "damiao", "--joints", "16"]);
    assert_eq!(code, 2);
    let (code, _) = armbus(&["budget", "--profile", "damiao", "--local-damping"]);
    assert_eq!(code, 2);
    let (code, out) = armbus(&["budget", "--profile", "damiao", "--joints", "8", "--rate-hz", "565", "--json"]);
    assert_eq!(code, 0);
    assert!(out.contains("\"profile\": \"damiao\"") && out.contains("mit_reply8"), "{out}");
}

#[test]
fn dbc_command_prints_the_committed_file() {
    let (code, out) = armbus(&["dbc"]);
    assert_eq!(code, 0);
    let committed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/armbus.dbc")).unwrap();
    assert_eq!(out, committed);
    // With drive-local damping (protocol §3.4): the damping codes as signals, committed too.
    let (code, out) = armbus(&["dbc", "--local-damping"]);
    assert_eq!(code, 0);
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/armbus-local-damping.dbc")).unwrap();
    assert_eq!(out, committed);
    assert!(out.contains("BO_ 128 CycleFd: 24 Master") && out.contains("SG_ DampingCmd_J1 : 32|4@1+ (8,0) [0|120]"));
    // The Damiao profile's bus (the OpenArm arm), committed too.
    let (code, out) = armbus(&["dbc", "--profile", "damiao"]);
    assert_eq!(code, 0);
    let committed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/damiao.dbc")).unwrap();
    assert_eq!(out, committed);
    assert!(out.contains("BO_ 1 MitCommand_M1: 8 Master") && out.contains("BO_ 2047 RegisterRequest: 8 Master"));
    let (code, out) = armbus(&["dbc", "--joints", "15"]);
    assert_eq!(code, 0);
    assert!(out.contains("BO_ 271 State15: 8 Drive15"));
}

#[test]
fn eds_command_prints_the_committed_file() {
    let (code, out) = armbus(&["eds"]);
    assert_eq!(code, 0);
    let committed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/armbus-cia402.eds")).unwrap();
    assert_eq!(out, committed);
    let (code, other) = armbus(&["eds", "--rated-torque-mnm", "2500"]);
    assert_eq!(code, 0);
    assert!(other.contains("[6076]\nParameterName=motor rated torque\n") && other.contains("DefaultValue=2500\n"));
    assert_eq!(armbus(&["eds", "--rated-torque-mnm", "0"]).0, 2);
}

#[test]
fn cia402_budget_on_classic_can() {
    // 7 drives: SYNC + RPDO1 (4 bytes) + TPDO1 (5) + TPDO2 (8) per drive; 285 Hz is the highest
    // rate at ≤ 70 % worst case, 290 Hz is above it.
    let j = budget_json(&["--profile", "cia402", "--bus", "classic", "--joints", "7", "--rate-hz", "285"]);
    assert_eq!(j["profile"], "cia402");
    let w = j["worst_case_load"].as_f64().unwrap();
    assert!(w <= 0.70 && w > 0.68, "{w}");
    assert_eq!(j["feasible"], true);
    let names: Vec<&str> = j["frames"].as_array().unwrap().iter().map(|f| f["name"].as_str().unwrap()).collect();
    assert_eq!(names[0], "sync");
    assert!(names.contains(&"rpdo1_node7") && names.contains(&"tpdo2_node7") && names.contains(&"heartbeat7"));
    let j = budget_json(&["--profile", "cia402", "--bus", "classic", "--joints", "7", "--rate-hz", "290"]);
    assert!(j["worst_case_load"].as_f64().unwrap() > 0.70);
    // The damping path's RPDO1 is 8 bytes: a lower rate.
    let d = budget_json(&["--profile", "cia402", "--bus", "classic", "--local-damping", "--rate-hz", "285"]);
    assert!(d["worst_case_load"].as_f64().unwrap() > w);
    // CANopen is classic CAN; 1..=15 drives.
    assert_eq!(armbus(&["budget", "--profile", "cia402", "--bus", "fd"]).0, 2);
    assert_eq!(armbus(&["budget", "--profile", "cia402", "--bus", "classic", "--joints", "16"]).0, 2);
    for n in ["1", "15"] {
        let j = budget_json(&["--profile", "cia402", "--bus", "classic", "--joints", n, "--rate-hz", "100"]);
        assert_eq!(j["joints"].as_u64().unwrap().to_string(), n);
    }
}
