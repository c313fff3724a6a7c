//! What the integration tests share: running the `armbus` binary, a scratch folder, a demo run's
//! `trajectory.csv` and `summary.json`, the simulator and the controller as two programs in
//! lockstep over an in-process pair, and the push-and-return checks of a seven-drive run.
#![allow(dead_code)]

use armbus_sim::profiles::LoadScenario as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use armbus_sim::bus::transport::pair;
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::formats::urdf::Chain;
use armbus_sim::rig::twoproc::{control, simulate, ControlOptions, Pace, SimOptions};
use serde_json::Value;

/// Runs `armbus` with `args`.
pub fn armbus(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_armbus")).args(args).output().unwrap()
}

/// An empty scratch folder of this test process, named by `tag`.
pub fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("armbus-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A run's `summary.json`.
pub fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// A `trajectory.csv`.
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    /// Reads the file.
    pub fn read(p: &Path) -> Self {
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
        Self { header, rows }
    }

    /// Column `name`.
    pub fn col(&self, name: &str) -> Vec<f64> {
        let i = self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[i]).collect()
    }

    /// The value of column `name` at the first row at or after `t` s.
    pub fn at(&self, name: &str, t: f64) -> f64 {
        let ts = self.col("t");
        let k = ts.iter().position(|x| *x >= t - 1e-9).unwrap();
        self.col(name)[k]
    }

    /// How far the tool is at `t` from where it was at 0, m.
    pub fn tip_offset_m(&self, t: f64) -> f64 {
        ["x", "y", "z"].iter().map(|k| (self.at(k, t) - self.at(k, 0.0)).powi(2)).sum::<f64>().sqrt()
    }

    /// The largest |τ| of joint `j` (1-based) over the run, N·m.
    pub fn peak_torque_nm(&self, j: usize) -> f64 {
        self.col(&format!("tau{j}")).iter().fold(0.0f64, |m, x| m.max(x.abs()))
    }
}

/// The built-in scenario `name`, cut to its first second.
pub fn scenario_1s(name: &str) -> Scenario {
    let mut s = Scenario::load(name).unwrap();
    s.duration_s = 1.0;
    s
}

/// The simulator (a thread) and the controller (this thread) of `scenario` with `law` on a
/// seven-joint `chain`, in lockstep over an in-process transport pair, both writing below `out`:
/// the simulator's report and the controller's.
pub fn lockstep_pair(
    scenario: &Scenario,
    chain: &Chain,
    law: &str,
    out: &Path,
    options: &ControlOptions,
) -> (Value, Value) {
    pair_run(scenario, chain, law, out, Some(out), Pace::Lockstep, options)
}

/// The simulator (a thread, writing below `sim_out`) and the controller (this thread, writing
/// below `ctl_out` if any) of `scenario` with `law` on a seven-joint `chain` at `pace` over an
/// in-process transport pair; the controller's end is closed when it returns. The simulator's
/// report and the controller's.
pub fn pair_run(
    scenario: &Scenario,
    chain: &Chain,
    law: &str,
    sim_out: &Path,
    ctl_out: Option<&Path>,
    pace: Pace,
    options: &ControlOptions,
) -> (Value, Value) {
    let (mut a, mut b) = pair();
    let (s2, c2, o2, l2) = (scenario.clone(), chain.clone(), sim_out.to_path_buf(), law.to_string());
    let sim = std::thread::spawn(move || {
        simulate::<_, 7>(&armbus_sim::profiles::Registry, &mut a, &s2, &c2, &l2, &o2, pace, SimOptions::default())
    });
    let ctl =
        control::<_, 7>(&armbus_sim::profiles::Registry, &mut b, scenario, chain, law, ctl_out, pace, options).unwrap();
    drop(b);
    (sim.join().unwrap().unwrap(), ctl)
}

/// The push and the return of a seven-drive run with `law`: at 2.2 s the tip is `dz_m` up
/// (within `tol_m`), at 4.99 s back within 1 mm of where it started, and no joint's peak torque
/// reached its drive's cap (120 N·m on J1..J4, 30 N·m on J5..J7) divided by `cap_div`. Returns how
/// far J3 is off its start under the push, rad.
pub fn check_push_and_return(c: &Csv, law: &str, dz_m: f64, tol_m: f64, cap_div: f64) -> f64 {
    let z0 = c.at("z", 0.0);
    let dz = c.at("z", 2.2) - z0;
    assert!((dz - dz_m).abs() < tol_m, "{law}: {dz}");
    let back = c.tip_offset_m(4.99);
    assert!(back < 1e-3, "{law}: {back}");
    for (j, cap) in [(1, 120.0), (2, 120.0), (3, 120.0), (4, 120.0), (5, 30.0), (6, 30.0), (7, 30.0)] {
        let peak = c.peak_torque_nm(j);
        assert!(peak < cap / cap_div, "{law}: J{j} {peak}");
    }
    (c.at("q3", 2.2) - c.at("q3", 0.0)).abs()
}
