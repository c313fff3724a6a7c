//! `armbus motion` as a user runs it: the text, `--json` (stable keys `duration_s`,
//! `axes[].duration_s`, `axes[].phases`, `samples`) and `--csv`; a Ruckig case's duration; bad
//! flags exit 2 with a message naming the flag.

mod common;

use common::armbus;
use serde_json::Value;

fn run(args: &[&str]) -> (i32, String, String) {
    let mut a = vec!["motion"];
    a.extend_from_slice(args);
    let out = armbus(&a);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn json_has_the_stable_keys_and_ruckig_s_duration() {
    // The first case of tests/motion/ruckig_cases.json (Ruckig: 0.05895196957568 s).
    let (code, out, err) = run(&[
        "--position",
        "0.498205",
        "--target",
        "0.496238",
        "--max-velocity",
        "5.35117",
        "--max-acceleration",
        "21.3869",
        "--max-jerk",
        "307.227",
        "--json",
        "--period-s",
        "0.01",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let d = v["duration_s"].as_f64().unwrap();
    assert!((d - 0.05895196957568).abs() <= 1e-6 * d, "{d}");
    let axes = v["axes"].as_array().unwrap();
    assert_eq!(axes.len(), 1);
    assert_eq!(axes[0]["duration_s"].as_f64(), Some(d));
    let phases = axes[0]["phases"].as_array().unwrap();
    assert_eq!(phases.len(), 7);
    let total: f64 = phases.iter().map(|p| p["duration_s"].as_f64().unwrap()).sum();
    assert!((total - d).abs() < 1e-12);
    let samples = v["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 7, "every 10 ms and the end");
    let last = samples.last().unwrap();
    assert_eq!(last["t_s"].as_f64(), Some(d));
    assert!((last["position"][0].as_f64().unwrap() - 0.496238).abs() < 1e-12);
    for key in ["velocity", "acceleration", "jerk"] {
        assert_eq!(last[key].as_array().unwrap().len(), 1, "{key}");
    }
}

#[test]
fn csv_and_text_of_a_synchronised_move() {
    let (code, out, err) = run(&["--target", "0.3,-0.1,0.05", "--csv", "--period-s", "0.1"]);
    assert_eq!(code, 0, "{err}");
    let mut lines = out.lines();
    assert_eq!(
        lines.next(),
        Some(
            "t_s,position_1,velocity_1,acceleration_1,jerk_1,position_2,velocity_2,acceleration_2,jerk_2,\
             position_3,velocity_3,acceleration_3,jerk_3"
        )
    );
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let end = rows.last().unwrap();
    assert!((end[0] - 1.55).abs() < 1e-9, "0.3 m at 0.25 m/s, 1 m/s², 10 m/s³ lasts 1.55 s");
    assert!((end[1] - 0.3).abs() < 1e-9 && (end[5] + 0.1).abs() < 1e-9 && (end[9] - 0.05).abs() < 1e-9);
    for r in &rows {
        assert!(r[2].abs() <= 0.25 + 1e-9 && r[3].abs() <= 1.0 + 1e-9 && r[4].abs() <= 10.0 + 1e-9);
    }
    let (code, out, _) = run(&["--target", "0.3,-0.1,0.05"]);
    assert_eq!(code, 0);
    assert!(out.starts_with("duration 1.550000000 s (3 axes)\naxis 1: 1.550000000 s\n"), "{out}");
    assert!(out.contains("axis 3: 1.550000000 s"), "every axis arrives together: {out}");
}

#[test]
fn bad_flags_are_errors_not_panics() {
    for (args, flag) in [
        (&["--target", "0.1,x"][..], "--target"),
        (&["--target", "nan"][..], "--target"),
        (&["--target", "0.1", "--velocity", "0.3"][..], "--velocity/--acceleration"),
        (&["--target", "0.1", "--max-jerk", "0"][..], "limits must be above 0"),
        (&["--target", "0.1,0.2", "--velocity", "1,2,3"][..], "--velocity"),
        (&["--target", "0.1", "--target-velocity", "1"][..], "--target-velocity"),
        (&["--target", "0.1", "--csv", "--period-s", "-1"][..], "--period-s"),
        (&["--target", "1e9", "--csv", "--period-s", "1e-9"][..], "--period-s"),
    ] {
        let (code, _, err) = run(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.starts_with("armbus motion: ") && err.contains(flag), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
