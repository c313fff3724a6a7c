//! The master rules against the firmware master (every rule passes) and against the broken
//! masters (each fails exactly the rule it breaks), in-process, at 100 Hz
//! (the built-in scenario `bus-classic-100hz`).
//!
//! These are real-time checks on a shared machine: a case whose failures differ from the expected
//! ones is run once more (the first report is printed), so that one scheduling hiccup (the checker's
//! replies two periods late, and the master rightly stopping) does not fail the suite, while a
//! broken rule, which fails every time, still does.

use armbus_sim::conformance::master::InProcessMaster;
use armbus_sim::conformance::{check_master, report, Check, MasterCheckOptions, MasterQuirk};
use armbus_sim::formats::scenario::Scenario;

fn run_once(quirk: MasterQuirk) -> Vec<Check> {
    let s = Scenario::load("bus-classic-100hz").unwrap();
    let (mut master, mut end) = InProcessMaster::new(s, "gauss", quirk.tamper());
    let mut o = MasterCheckOptions::r2();
    // A shared test machine is not real time: 3.5 ms of the 10 ms period (the broken master's
    // late SYNCs are 5 ms late); over 200 cycles the p99 is the third largest deviation.
    o.jitter_us = Some(3500.0);
    check_master(&mut end, &mut master, &o).unwrap()
}

fn failed(checks: &[Check]) -> Vec<&'static str> {
    checks.iter().filter(|c| !c.pass).map(|c| c.name).collect()
}

/// The checks of `quirk`, run again once if the failures are not exactly `want`.
fn run(quirk: MasterQuirk, want: &[&str]) -> Vec<Check> {
    let checks = run_once(quirk);
    if failed(&checks) == want {
        return checks;
    }
    eprintln!("{quirk:?}: first run failed {:?}, running again:\n{}", failed(&checks), report(&checks));
    run_once(quirk)
}

#[test]
fn the_firmware_master_conforms() {
    let _one_at_a_time = crate::serial();
    let checks = run(MasterQuirk::None, &[]);
    eprint!("{}", report(&checks));
    assert_eq!(checks.len(), 8);
    assert!(checks.iter().all(|c| c.pass), "{}", report(&checks));
    // The stop came within the allowed cycles and the law was commanding torque before it (so
    // "zero torque after the stop" is a real observation).
    let silent = checks.iter().find(|c| c.name == "safe-stop-silent-drive").unwrap();
    assert!(silent.detail.contains("go_safe to all"), "{}", silent.detail);
    let before: i32 = silent.detail.split("in operation ").nth(1).unwrap().split(',').next().unwrap().parse().unwrap();
    assert!(before > 100, "{}", silent.detail);
}

#[test]
fn each_broken_master_fails_exactly_its_rule() {
    let _one_at_a_time = crate::serial();
    for q in MasterQuirk::BROKEN {
        let checks = run(q, &[q.breaks()]);
        eprintln!("{q:?}: fails {:?}", failed(&checks));
        assert_eq!(failed(&checks), [q.breaks()], "{q:?}\n{}", report(&checks));
    }
}
