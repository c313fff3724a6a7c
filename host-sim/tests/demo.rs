//! `armbus demo` as a user runs it: the paper's two simulations through the firmware master, the
//! simulated drives and the arm on the in-process bus, checked against the paper's claims and
//! MODEL.md §4, and run twice for determinism.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn demo(out: &Path, scenario: &str) {
    let st = Command::new(env!("CARGO_BIN_EXE_armbus"))
        .args(["demo", "--scenario", scenario, "--out", out.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success());
}

struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Csv {
    fn read(p: &Path) -> Self {
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
        Self { header, rows }
    }
    fn col(&self, name: &str) -> Vec<f64> {
        let i = self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[i]).collect()
    }
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("armbus-demo-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn paper_sim1() {
    let out = out_dir("sim1");
    demo(&out, "paper-sim1");
    let ma = Csv::read(&out.join("paper-sim1/min-accel/trajectory.csv"));
    let g = Csv::read(&out.join("paper-sim1/gauss/trajectory.csv"));
    let mut cols = vec!["t", "x", "y", "z", "rx", "ry", "rz"];
    let names: Vec<String> = ["q", "qd", "tau"].iter().flat_map(|p| (1..=7).map(move |j| format!("{p}{j}"))).collect();
    cols.extend(names.iter().map(String::as_str));
    cols.extend(["fx", "fy", "fz"]);
    assert_eq!(ma.header, cols);
    assert_eq!(ma.rows.len(), 5001, "one row per ms over 5 s");
    // Tip z → 20 N / 200 N/m within 1 %, x and y within 2 mm of the start.
    for c in [&ma, &g] {
        let (x, y, z) = (c.col("x"), c.col("y"), c.col("z"));
        assert!((z.last().unwrap() - 0.1).abs() < 1e-3, "z = {}", z.last().unwrap());
        assert!(x.iter().all(|v| (v - 0.55).abs() < 2e-3) && y.iter().all(|v| (v - 0.38).abs() < 2e-3));
        let fz = c.col("fz");
        assert_eq!((fz[99], fz[100]), (0.0, 20.0), "the step at 0.1 s");
    }
    // Both laws realise the same Cartesian impedance: tip paths agree within 1e-4 m.
    let d = ["x", "y", "z"]
        .iter()
        .map(|k| ma.col(k).iter().zip(g.col(k)).map(|(a, b)| (a - b).abs()).fold(0.0f64, f64::max));
    let worst = d.fold(0.0f64, f64::max);
    assert!(worst < 1e-4, "tip paths differ by {worst} m");
    // W = I drifts in the null space (J1 and J3 counter-rotate); W = M settles.
    let s_ma: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("paper-sim1/min-accel/summary.json")).unwrap()).unwrap();
    let s_g: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("paper-sim1/gauss/summary.json")).unwrap()).unwrap();
    let qd = |s: &Value, j: usize| s["final"]["qd"][j].as_f64().unwrap();
    assert!(qd(&s_ma, 0).abs() > 0.05 && qd(&s_ma, 0) * qd(&s_ma, 2) < 0.0, "{}", s_ma["final"]["qd"]);
    assert!((0..7).all(|j| qd(&s_g, j).abs() < 1e-3), "{}", s_g["final"]["qd"]);
    assert_eq!(s_g["runtime"]["missed_cycles"], 0);
    // The figures: Fig 2 and Fig 3 of the paper for both laws, each law's torques, PNG and SVG.
    for f in ["fig2_tip_xyz", "fig3_j3", "gauss/torques", "min-accel/torques"] {
        let png = std::fs::read(out.join(format!("paper-sim1/{f}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "{f}.png");
        let svg = std::fs::read_to_string(out.join(format!("paper-sim1/{f}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.contains("t (s)"), "{f}.svg");
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn paper_sim2_and_determinism() {
    let out = out_dir("sim2");
    demo(&out, "paper-sim2");
    let s = |law: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(format!("paper-sim2/{law}/summary.json"))).unwrap())
            .unwrap()
    };
    // W = M returns J3 to its reference.
    let q3 = s("gauss")["final"]["q"][2].as_f64().unwrap();
    assert!(q3.abs() < 1e-4, "Gauss J3 at 5 s: {q3}");
    // W = I holds the offset the null-space balance predicts (1.356 mrad; see paper_claims.rs).
    let q3 = s("min-accel")["final"]["q"][2].as_f64().unwrap();
    assert!((q3 - 1.356e-3).abs() < 0.03 * 1.356e-3, "min-accel J3 at 5 s: {q3}");
    // Determinism: the same scenario again gives byte-identical files.
    let again = out_dir("sim2-again");
    demo(&again, "paper-sim2");
    for law in ["gauss", "min-accel"] {
        for f in ["trajectory.csv", "bus.log"] {
            let a = std::fs::read(out.join(format!("paper-sim2/{law}/{f}"))).unwrap();
            let b = std::fs::read(again.join(format!("paper-sim2/{law}/{f}"))).unwrap();
            assert!(a == b, "{law}/{f} differs between two runs");
        }
    }
    // The bus log is candump's format.
    let log = std::fs::read_to_string(out.join("paper-sim2/gauss/bus.log")).unwrap();
    let fd = log.lines().find(|l| l.contains(" 080##")).unwrap();
    assert!(fd.starts_with('(') && fd.contains(") vcan0 080##1"), "{fd}");
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&again).ok();
}

#[test]
fn decode_reads_the_demo_bus_log() {
    let out = out_dir("decode");
    let st = Command::new(env!("CARGO_BIN_EXE_armbus"))
        .args(["demo", "--scenario", "paper-sim1", "--out", out.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = Command::new(env!("CARGO_BIN_EXE_armbus"))
        .args(["decode", out.join("paper-sim1/gauss/bus.log").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(" 0 malformed"), "{err}");
    assert!(text.lines().any(|l| l.contains("cycle[0] counter=") && l.contains("J7=")));
    assert!(text.lines().any(|l| l.contains("state J3") && l.contains("Operational")));
    assert!(text.lines().any(|l| l.contains("heartbeat J1 Boot")));
    std::fs::remove_dir_all(&out).ok();
}

/// Impedance control making and breaking contact with a spring-damper wall 3 cm above the start.
#[test]
fn wall_contact_is_made_and_broken() {
    let out = out_dir("wall");
    demo(&out, "wall-contact");
    let c = Csv::read(&out.join("wall-contact/gauss/trajectory.csv"));
    let (t, z, fz) = (c.col("t"), c.col("z"), c.col("fz"));
    let at = |time: f64| t.iter().position(|x| (*x - time).abs() < 5e-4).unwrap();
    // Pushed with 20 N against the 200 N/m impedance: the wall stops the tool just inside it,
    // and takes 20 − 200 · 0.03 = 14 N of the push.
    let k = at(1.5);
    eprintln!(
        "wall contact at 1.5 s: {:.2} mm inside the wall, net force on the tool {:.3} N",
        (z[k] - 0.03) * 1e3,
        fz[k]
    );
    assert!(z[k] > 0.03 && z[k] < 0.0315, "in contact at 1.5 s: z = {}", z[k]);
    assert!((fz[k] - 6.0).abs() < 0.5, "net force on the tool {} N", fz[k]);
    // Released: contact broken, back to the start.
    let k = at(2.9);
    assert!(z[k].abs() < 2e-3 && fz[k].abs() < 1e-9, "z = {}, fz = {}", z[k], fz[k]);
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("wall-contact/gauss/summary.json")).unwrap()).unwrap();
    let e = &s["energy"];
    let f = |k: &str| e[k].as_f64().unwrap();
    let balance =
        f("kinetic_potential_change_j") - (f("actuator_work_j") + f("external_work_j") - f("friction_loss_j"));
    eprintln!("wall-contact energy books: off by {balance:.1e} J of {:.3} J actuator work", f("actuator_work_j"));
    assert!(balance.abs() < 1e-6 * f("actuator_work_j").abs().max(1.0), "energy balance off by {balance} J: {e}");
    std::fs::remove_dir_all(&out).ok();
}

/// The same 20 N step experiment at bus rate, with the protocol's real timing (one period of
/// command delay): gains that pass the gain check, the tip at 0.1 m, the same J3 behaviour as the
/// paper's Sim 2, and the bus load of the timing model.
#[test]
fn bus_rate_scenarios() {
    let out = out_dir("bus");
    for (scenario, load) in [("bus-fd-1khz", 0.4676), ("bus-classic-500hz", 0.6602)] {
        let st = Command::new(env!("CARGO_BIN_EXE_armbus")).args(["gains", "--scenario", scenario]).output().unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stdout));
        assert!(String::from_utf8_lossy(&st.stdout).contains("command delay 1 period"));
        demo(&out, scenario);
        let s = |law: &str| -> Value {
            serde_json::from_str(&std::fs::read_to_string(out.join(format!("{scenario}/{law}/summary.json"))).unwrap())
                .unwrap()
        };
        for law in ["min-accel", "gauss"] {
            let v = s(law);
            assert!(v["runtime"]["stop_reason"].is_null(), "{scenario}/{law}: {}", v["runtime"]);
            assert_eq!(v["runtime"]["missed_cycles"], 0);
            let z = v["final"]["tip_position"][2].as_f64().unwrap();
            assert!((z - 0.1).abs() < 1e-3, "{scenario}/{law}: z = {z}");
            let l = v["bus_load"]["worst_case_load"].as_f64().unwrap();
            assert!((l - load).abs() < 1e-3, "{scenario}: load {l}");
            // The load this run's frames actually took (exact bits, real payloads) lies between
            // the model's typical and worst case, near the typical.
            let m = v["bus_load"]["measured_load"].as_f64().unwrap();
            let typical = v["bus_load"]["typical_load"].as_f64().unwrap();
            assert!(m >= typical - 1e-3 && m <= l && m - typical < 0.03, "{scenario}: measured {m}, typical {typical}");
        }
        let q3 = |law: &str| s(law)["final"]["q"][2].as_f64().unwrap();
        assert!(q3("min-accel") > 5e-3, "W = I keeps a J3 offset: {}", q3("min-accel"));
        assert!(q3("gauss").abs() < 1e-3, "W = M returns J3: {}", q3("gauss"));
    }
    std::fs::remove_dir_all(&out).ok();
}
