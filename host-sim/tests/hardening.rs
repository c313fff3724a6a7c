//! Bad input from the user's side, as a user gives it: flags, scenario files, URDF files, candump
//! logs. Each gets a clear message naming what is wrong and a non-zero exit, never a panic, an
//! abort, a hang or a file outside `--out` (issue: hardening). The limits are those of
//! `docs/runtime.md`, Validation.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `armbus` with `args`: (exit code, stdout, stderr). A crash (signal) is code -1.
fn armbus(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_armbus")).args(args).output().expect("run armbus");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Exit 2 and a message containing `needle`, and no panic.
fn refused(args: &[&str], needle: &str) {
    let (code, _, err) = armbus(args);
    assert_eq!(code, 2, "{args:?}: exit {code}\n{err}");
    assert!(err.contains(needle), "{args:?}: `{needle}` not in\n{err}");
    assert!(!err.contains("panicked"), "{args:?}\n{err}");
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("armbus-hardening-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

const PAPER_SIM2: &str = include_str!("../scenarios/paper-sim2.toml");

#[test]
fn budget_flags_are_checked_and_named() {
    refused(&["budget", "--rate-hz", "1000000001"], "--rate-hz");
    refused(&["budget", "--rate-hz", "0"], "--rate-hz");
    refused(&["budget", "--nominal", "0"], "--nominal");
    refused(&["budget", "--nominal", "4000000000"], "--nominal");
    refused(&["budget", "--bus", "fd", "--data", "0"], "--data");
    refused(&["budget", "--heartbeat-ms", "0"], "--heartbeat-ms");
    refused(&["budget", "--joints", "40"], "--joints");
    // Huge but accepted latencies give a report, not an overflow.
    let (code, _, err) = armbus(&["budget", "--compute-us", "4294967295", "--drive-latency-us", "4294967295"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn gains_dynamics_and_soak_flags() {
    refused(&["gains", "--scenario", "paper-sim2", "--period-us", "0"], "--period-us");
    refused(&["gains", "--scenario", "paper-sim2", "--period-us", "1"], "a drive accepts 50..=100000");
    refused(&["dynamics", "--tip", "wrist", "--q", "0,0,0,0,0,0,0"], "the built-in arm's tip is `tip`");
    refused(&["dynamics", "--fix", "J3", "--q", "0,0,0,0,0,0,0"], "cannot be frozen");
    refused(&["dynamics", "--q", "0,0,0,inf,0,0,0"], "finite");
    refused(&["soak", "--seconds", "inf"], "--seconds");
    refused(&["soak", "--seconds", "-1"], "--seconds");
    refused(&["soak", "--seconds", "1e12"], "--seconds");
}

#[test]
fn scenario_values_are_checked_where_they_enter() {
    let d = tmp("scenarios");
    let cases: [(&str, String, &str); 14] = [
        ("name", PAPER_SIM2.replace("name = \"paper-sim2\"", "name = \"../../x\""), "name"),
        ("abs", PAPER_SIM2.replace("name = \"paper-sim2\"", "name = \"/tmp/x\""), "name"),
        ("dur", PAPER_SIM2.replace("duration_s = 5.0", "duration_s = 1e12"), "duration_s"),
        ("dur-inf", PAPER_SIM2.replace("duration_s = 5.0", "duration_s = inf"), "duration_s"),
        ("period", PAPER_SIM2.replace("period_us = 100", "period_us = 1"), "control.period_us"),
        ("gravity", PAPER_SIM2.replace("gravity = [0.0, 0.0, 0.0]", "gravity = [0.0, 0.0, inf]"), "arm.gravity"),
        ("gain", PAPER_SIM2.replace("K = 200.0", "K = 1e300"), "gains.K"),
        ("gain-nan", PAPER_SIM2.replace("B = 80.0", "B = nan"), "gains.B"),
        ("force", PAPER_SIM2.replace("wrench = [0.0, 0.0, 20.0,", "wrench = [0.0, 0.0, 1e30,"), "force[0].wrench"),
        ("force-t", PAPER_SIM2.replace("t_s = 0.3", "t_s = 1e300"), "force[0].t_s"),
        ("lag", format!("{PAPER_SIM2}\n[drive]\ntorque_lag_s = 1e9\n"), "drive.torque_lag_s"),
        (
            "fault-delay",
            format!("{PAPER_SIM2}\n[[fault]]\nkind = \"delay\"\nrate = 0.5\ndelay_us = 18446744073709551615\n"),
            "fault[0].delay_us",
        ),
        ("fault-node", format!("{PAPER_SIM2}\n[[fault]]\nkind = \"silent\"\nnode = 9\n"), "fault[0].node"),
        (
            "start",
            PAPER_SIM2.replace("q = [0.0, 0.0, 0.0, 1.5707963267948966,", "q = [0.0, 0.0, 0.0, 9.0,"),
            "start.q[3]",
        ),
    ];
    for (file, text, field) in &cases {
        let path = write(&d, &format!("{file}.toml"), text);
        refused(&["gains", "--scenario", &path], field);
        let out = d.join(format!("out-{file}"));
        refused(&["demo", "--scenario", &path, "--out", out.to_str().unwrap()], field);
    }
    // Nothing was written outside the output folders.
    assert!(!d.join("../x").exists() && !Path::new("/tmp/x/gauss").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn urdf_input_that_used_to_crash_or_mislead() {
    let d = tmp("urdf");
    let link = |n: &str| {
        format!(
            "<link name=\"{n}\"><inertial><mass value=\"1\"/><inertia ixx=\"0.1\" iyy=\"0.1\" izz=\"0.1\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>"
        )
    };
    let joint = |n: &str, p: &str, c: &str, kind: &str, axis: &str| {
        format!(
            "<joint name=\"{n}\" type=\"{kind}\"><parent link=\"{p}\"/><child link=\"{c}\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"{axis}\"/><limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"1\"/></joint>"
        )
    };
    let arm = |extra: &str, axis: &str| {
        format!(
            "<robot name=\"r\">{}{}{}{}{}{extra}</robot>",
            link("base"),
            link("a"),
            link("b"),
            joint("j1", "base", "a", "revolute", axis),
            joint("j2", "a", "b", "revolute", "0 0 1"),
        )
    };
    // Ten thousand fixed links hanging off the chain: loaded (iteratively), no stack overflow.
    let mut many = String::new();
    let mut parent = "a".to_string();
    for i in 0..10_000 {
        let n = format!("f{i}");
        many.push_str(&link(&n));
        many.push_str(&joint(&format!("fj{i}"), &parent, &n, "fixed", "0 0 1"));
        parent = n;
    }
    let p = write(&d, "many.urdf", &arm(&many, "0 0 1"));
    let (code, _, err) = armbus(&["dynamics", "--urdf", &p, "--tip", "b", "--q", "0.1,0.2"]);
    assert_eq!(code, 0, "{err}");
    // Deeply nested XML: refused before the XML parser recurses.
    let deep = format!("<robot name=\"r\">{}{}</robot>", "<x>".repeat(100_000), "</x>".repeat(100_000));
    let p = write(&d, "deep.urdf", &deep);
    refused(&["dynamics", "--urdf", &p, "--q", "0"], "nested deeper than");
    // Non-finite numbers and detached parts.
    let p = write(&d, "inf-axis.urdf", &arm("", "0 0 inf"));
    refused(&["dynamics", "--urdf", &p, "--q", "0,0"], "joint `j1`: axis is not a finite number");
    let p = write(&d, "nan-limit.urdf", &arm("", "0 0 1").replace("lower=\"-1\"", "lower=\"nan\""));
    refused(&["dynamics", "--urdf", &p, "--q", "0,0"], "limit is not a finite number");
    let p = write(&d, "detached.urdf", &arm(&link("lonely"), "0 0 1"));
    refused(&["dynamics", "--urdf", &p, "--q", "0,0"], "detached");
    let p = write(&d, "dangling.urdf", &arm(&joint("j3", "b", "nowhere", "fixed", "0 0 1"), "0 0 1"));
    refused(&["dynamics", "--urdf", &p, "--q", "0,0"], "`nowhere`, which does not exist");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn decode_exit_code_and_json_tell_the_truth() {
    let d = tmp("decode");
    let good = write(&d, "good.log", "(0.000000) vcan0 701#0000\n(0.2) vcan0 000#0100\n");
    let (code, _, err) = armbus(&["decode", &good]);
    assert_eq!(code, 0, "{err}");
    let bad = write(&d, "bad.log", "(0.000000) vcan0 701#0000\n(0.1) vcan0 701#FF00\nnonsense\n");
    let (code, out, err) = armbus(&["decode", &bad]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("2 frames, 2 malformed or unreadable lines"), "{err}");
    let (code, out, err) = armbus(&["decode", "--json", &bad]);
    assert_eq!(code, 1, "{out}{err}");
    let lines: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3, "{out}");
    assert_eq!(lines[0]["message"], "Heartbeat1");
    assert!(lines[1]["error"].as_str().unwrap().contains("state"), "{out}");
    assert_eq!(lines[2]["line"], 3);
    assert!(lines[2]["message"].is_null());
    assert!(err.contains("2 malformed or unreadable lines"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

const BUS_FD_1KHZ: &str = include_str!("../scenarios/bus-fd-1khz.toml");

#[test]
fn demo_exit_code_and_output_folders_tell_the_truth() {
    let d = tmp("demo");
    let out = d.join("out");
    let out_s = out.to_str().unwrap();
    // A drive goes silent: the master's safe stop, which this scenario does not declare.
    let short = BUS_FD_1KHZ
        .replace("name = \"bus-fd-1khz\"", "name = \"silent-drive\"")
        .replace("duration_s = 5.0", "duration_s = 1.0")
        .replace("laws = [\"min-accel\", \"gauss\"]", "laws = [\"gauss\"]");
    let silent = format!("{short}\n[[fault]]\nkind = \"silent\"\nnode = 3\nt_s = 0.2\n");
    let p = write(&d, "silent.toml", &silent);
    let (code, _, err) = armbus(&["demo", "--scenario", &p, "--out", out_s]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("ended in a safe stop") && err.contains("does not expect"), "{err}");
    // Declared, the same run is a success.
    let p =
        write(&d, "silent-ok.toml", &silent.replace("duration_s = 1.0", "duration_s = 1.0\nexpect_safe_stop = true"));
    let (code, _, err) = armbus(&["demo", "--scenario", &p, "--out", out_s]);
    assert_eq!(code, 0, "{err}");
    // An invalid scenario next to a valid one: exit 2, and the valid one still gets its figures.
    let bad = write(&d, "bad.toml", &short.replace("name = \"silent-drive\"", "name = \"a/b\""));
    let good = write(&d, "good.toml", &short.replace("name = \"silent-drive\"", "name = \"good\""));
    let (code, _, err) = armbus(&["demo", "--scenario", &bad, "--scenario", &good, "--out", out_s]);
    assert_eq!(code, 2, "{err}");
    assert!(out.join("good/fig2_tip_xyz.png").exists() && out.join("good/gauss/trajectory.csv").exists());
    // No partial folder is left beside the finished ones.
    let leftovers: Vec<_> = std::fs::read_dir(out.join("good"))
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_drive_checker_refuses_a_real_interface_without_the_motor_free_flag() {
    // Checked before the interface is opened: no CAN is needed to see the refusal.
    let (code, _, err) = armbus(&["conformance", "--bus", "can0", "--role", "drive"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--motor-free-to-turn") && err.contains("can0"), "{err}");
    // A deadline the checker cannot keep inside the drive's watchdog is refused by name.
    let (code, _, err) = armbus(&["conformance", "--bus", "in-process", "--role", "drive", "--deadline-us", "30000"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--deadline-us"), "{err}");
}

#[test]
fn the_master_checker_runs_a_damped_master_from_the_command_line() {
    // The paper's gains over CAN FD at 1 kHz with drive-local damping, the firmware master on the
    // virtual clock: every rule passes (exit 0) and the local-damping rule saw clamped codes.
    let args = ["conformance", "--bus", "in-process", "--role", "master", "--scenario", "paper-sim2-fd-1khz"];
    let (code, out, err) = armbus(&[&args[..], &["--damping-max-nm-s-rad", "12", "--json"]].concat());
    assert_eq!(code, 0, "{out}{err}");
    let checks: serde_json::Value = serde_json::from_str(&out).unwrap();
    let rule = checks.as_array().unwrap().iter().find(|c| c["name"] == "local-damping").unwrap();
    assert_eq!(rule["pass"], true, "{rule}");
    assert!(rule["detail"].as_str().unwrap().contains("largest 12 N·m·s/rad (damping_max 12)"), "{rule}");
    // The broken master fails it (exit 1); a damping_max outside the parameter's range is refused.
    let (code, _, _) = armbus(&[&args[..], &["--quirk", "exceeds-damping-max"]].concat());
    assert_eq!(code, 1);
    let (code, _, err) = armbus(&[&args[..], &["--damping-max-nm-s-rad", "nan"]].concat());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--damping-max-nm-s-rad"), "{err}");
}
