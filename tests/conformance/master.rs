//! The master rules against the firmware master (every rule passes) and against the broken
//! masters (each fails exactly the rule it breaks), in one process at 100 Hz (the built-in scenario
//! `bus-classic-100hz`), on a virtual clock: the verdicts are exact whatever else the machine is
//! doing, so there is no tolerance to widen and no retry. The wall-clock versions of the same checks
//! run on SocketCAN in `tests/vcan/`.

use armbus_sim::conformance::{check_sessions, report, Check, MasterCheckOptions, MasterQuirk, VirtualMaster};
use armbus_sim::formats::scenario::Scenario;

fn run(quirk: MasterQuirk) -> Vec<Check> {
    let s = Scenario::load("bus-classic-100hz").unwrap();
    let mut master = VirtualMaster::new(s, "gauss", quirk.tamper()).unwrap();
    check_sessions(&mut master, &MasterCheckOptions::r2()).unwrap()
}

fn failed(checks: &[Check]) -> Vec<&'static str> {
    checks.iter().filter(|c| !c.pass).map(|c| c.name).collect()
}

#[test]
fn the_firmware_master_conforms() {
    let checks = run(MasterQuirk::None);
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
    for q in MasterQuirk::BROKEN {
        let checks = run(q);
        eprintln!("{q:?}: fails {:?}", failed(&checks));
        assert_eq!(failed(&checks), [q.breaks()], "{q:?}\n{}", report(&checks));
    }
}

#[test]
fn the_virtual_clock_gives_exact_figures() {
    let checks = run(MasterQuirk::None);
    let period = checks.iter().find(|c| c.name == "cycle-period").unwrap();
    assert!(period.detail.contains("median 10000.0 µs"), "{}", period.detail);
    let jitter = checks.iter().find(|c| c.name == "cycle-jitter").unwrap();
    assert!(jitter.detail.starts_with("p99 0.0 µs, max 0.0 µs"), "{}", jitter.detail);
    // The same run twice gives the same report, to the character.
    assert_eq!(report(&checks), report(&run(MasterQuirk::None)));
}
