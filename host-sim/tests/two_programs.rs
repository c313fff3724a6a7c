//! The simulator and the controller as two programs (here two threads on the in-process
//! transport; `tests/vcan.sh` runs the same binaries on a real `vcan0`): the lockstep run gives the
//! byte-identical `trajectory.csv` of the one-process `armbus demo`.

mod common;

use armbus_sim::profiles::LoadScenario as _;
use std::path::Path;

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::rig::assemble::builtin_chain;
use armbus_sim::rig::twoproc::{ControlOptions, Pace};
use common::{lockstep_pair, pair_run, scenario_1s};

fn two_programs(scenario: &Scenario, law: &str, out: &Path, fd: bool) -> (serde_json::Value, serde_json::Value) {
    lockstep_pair(scenario, &builtin_chain(), law, out, &ControlOptions { fd, ..Default::default() })
}

/// The one-process `armbus demo` run of `scenario` with `law` below `out`: its `trajectory.csv`.
fn one_program(scenario: &Scenario, law: &str, out: &Path) -> Vec<u8> {
    armbus_sim::runs::demo::run::<7>(&armbus_sim::profiles::Registry, scenario, &builtin_chain(), law, out, false)
        .unwrap();
    std::fs::read(out.join(&scenario.name).join(law).join("trajectory.csv")).unwrap()
}

#[test]
fn lockstep_over_a_transport_is_byte_identical_to_the_in_process_run() {
    let base = std::env::temp_dir().join(format!("armbus-two-{}", std::process::id()));
    let s = scenario_1s("paper-sim2");
    // Gauss on CAN FD frames, min-accel on classic ones (the ideal bus has no format of its own).
    for (law, fd) in [("gauss", true), ("min-accel", false)] {
        let t = std::time::Instant::now();
        let (sim, ctl) = two_programs(&s, law, &base.join("two"), fd);
        let two_s = t.elapsed().as_secs_f64();
        let b = one_program(&s, law, &base.join("one"));
        let a = std::fs::read(base.join("two/paper-sim2").join(law).join("trajectory.csv")).unwrap();
        eprintln!(
            "{law} (fd: {fd}): {} rows, {} periods over the transport in {two_s:.2} s; runtime {}",
            a.iter().filter(|&&c| c == b'\n').count() - 1,
            sim["lockstep"]["periods"],
            ctl["runtime"]
        );
        assert_eq!(ctl["runtime"]["phase"], "Operational");
        assert_eq!(ctl["runtime"]["missed_cycles"], 0);
        assert!(a.len() > 10_000);
        assert!(a == b, "{law}: trajectory.csv differs between two programs and one");
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn the_classic_bus_scenario_runs_in_lockstep_too() {
    let base = std::env::temp_dir().join(format!("armbus-two-classic-{}", std::process::id()));
    let s = scenario_1s("bus-classic-500hz");
    let (sim, ctl) = two_programs(&s, "gauss", &base, false);
    assert_eq!(ctl["runtime"]["phase"], "Operational", "{ctl}");
    let z = sim["final"]["tip_position"][2].as_f64().unwrap();
    eprintln!("classic 500 Hz over the transport: tip z {z:.4} m after 1 s");
    assert!(z > 0.05, "the 20 N step moved the tip up: {z}");
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn real_time_pair_runs_at_the_bus_rate_and_reports_cycle_statistics() {
    let base = std::env::temp_dir().join(format!("armbus-rt-{}", std::process::id()));
    let s = Scenario::load("bus-fd-1khz").unwrap();
    let d = std::time::Duration::from_secs(2);
    std::fs::create_dir_all(&base).unwrap();
    let stats = base.join("stats.json");
    let (simr, ctl) = pair_run(
        &s,
        &builtin_chain(),
        "gauss",
        &base,
        None,
        Pace::Realtime(d),
        &ControlOptions { stats: Some(stats.clone()), fd: true, hold_cycles: 5, ..Default::default() },
    );
    let st: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    eprintln!("real time over threads: {}", serde_json::to_string(&st).unwrap());
    // What a loaded test machine cannot change: the statistics are written and consistent, the loop
    // ran, and a run that stopped stopped for a reason the runtime has for lateness (below). How many of the 2000 releases it kept is a
    // real-time figure of the machine: `tests/vcan/run.sh` reports it for the two programs on
    // SocketCAN, with its tolerance (docs/runtime.md); here it is printed, not asserted.
    let cycles = st["cycles"].as_u64().unwrap();
    assert!(cycles > 0 && cycles <= 2001, "{st}");
    assert!(st["missed_cycles"].as_u64().unwrap() <= cycles, "{st}");
    for k in ["cycle_period_jitter_us", "reply_latency_us", "command_latency_us"] {
        let p = &st[k];
        let (min, p50, p99, max) = (
            p["min"].as_f64().unwrap(),
            p["p50"].as_f64().unwrap(),
            p["p99"].as_f64().unwrap(),
            p["max"].as_f64().unwrap(),
        );
        assert!(min <= p50 && p50 <= p99 && p99 <= max, "{k}: {st}");
    }
    assert!(st["reply_latency_us"]["p50"].as_f64().unwrap() > 0.0, "{st}");
    assert!(ctl["runtime"]["cycles"].as_u64().unwrap() > 0, "{ctl}");
    if ctl["runtime"]["phase"] != "Operational" {
        // Only the reactions to lateness: a reply or a parameter answer not in time, a drive that
        // did not come up or was not fed in time (its watchdog). Never the law, a limit, the gain
        // check: those would be real failures. Since the hold bears further anomalies (issue 38),
        // late replies from more drives than the hold can leave free end it as too many affected.
        let why = ctl["runtime"]["stop_reason"].as_str().unwrap();
        let late = ["MissingReply", "EnableTimeout", "ConfigFailed", "BootTimeout", "HoldLost(TooManyAffected"];
        assert!(late.iter().any(|r| why.starts_with(r)) || why.contains("Watchdog"), "{ctl}");
    }
    assert!(simr["lockstep"]["periods"].as_u64().unwrap() > 0, "{simr}");
    eprintln!(
        "real time over threads: {cycles} of 2000 releases kept, {} commanded cycles",
        ctl["runtime"]["commanded_cycles"]
    );
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn drive_local_damping_in_lockstep_is_byte_identical_to_the_in_process_run() {
    // paper-sim2-fd-1khz (issue 17): the paper's gains on CAN FD at 1 kHz with the drives' 20 kHz
    // loops; the timed bus's frame times move no computation of the lockstep, so the trajectory
    // is the one-process run's, byte for byte.
    let base = std::env::temp_dir().join(format!("armbus-two-damped-{}", std::process::id()));
    let s = scenario_1s("paper-sim2-fd-1khz");
    let (_, ctl) = two_programs(&s, "gauss", &base.join("two"), true);
    assert_eq!(ctl["runtime"]["phase"], "Operational", "{ctl}");
    let b = one_program(&s, "gauss", &base.join("one"));
    let a = std::fs::read(base.join("two/paper-sim2-fd-1khz/gauss/trajectory.csv")).unwrap();
    assert!(a.len() > 10_000);
    assert!(a == b, "trajectory.csv differs between two programs and one");
    let _ = std::fs::remove_dir_all(&base);
}
