//! The master rules against the firmware master (every rule passes) and against the broken
//! masters (each fails exactly the rule it breaks), in one process at 100 Hz (the built-in scenario
//! `bus-classic-100hz`), on a virtual clock: the verdicts are exact whatever else the machine is
//! doing, so there is no tolerance to widen and no retry. The wall-clock versions of the same checks
//! run on SocketCAN in `tests/vcan/`.

use armbus_sim::conformance::{report, Check};
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::native::conformance::{check_sessions, MasterCheckOptions, MasterQuirk, VirtualMaster};
use armbus_sim::profiles::LoadScenario as _;

fn run(quirk: MasterQuirk) -> Vec<Check> {
    run_on("bus-classic-100hz", quirk)
}

fn run_on(scenario: &str, quirk: MasterQuirk) -> Vec<Check> {
    let s = Scenario::load(scenario).unwrap();
    let mut master = VirtualMaster::new(s, "gauss", quirk.tamper()).unwrap();
    check_sessions(&mut master, &MasterCheckOptions::r2()).unwrap()
}

/// The scenario a broken master is checked on: one with drive-local damping for the quirk that
/// breaks it (on a bus without the codes it has nothing to break).
fn scenario_for(quirk: MasterQuirk) -> &'static str {
    match quirk {
        MasterQuirk::ExceedsDampingMax => "paper-sim2-fd-1khz",
        _ => "bus-classic-100hz",
    }
}

/// The figures of the `local-damping` rule's detail: codes, non-zero codes, the largest d.
fn damping_figures(checks: &[Check]) -> (usize, usize, f64) {
    let c = checks.iter().find(|c| c.name == "local-damping").unwrap();
    let word = |after: &str| c.detail.split(after).next().unwrap().rsplit(' ').next().unwrap().to_string();
    let codes = c.detail.split(' ').next().unwrap().parse().unwrap();
    let nonzero = word(" non-zero,").parse().unwrap();
    let largest = c.detail.split("largest ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    (codes, nonzero, largest)
}

fn failed(checks: &[Check]) -> Vec<&'static str> {
    checks.iter().filter(|c| !c.pass).map(|c| c.name).collect()
}

#[test]
fn the_firmware_master_conforms() {
    let checks = run(MasterQuirk::None);
    eprint!("{}", report(&checks));
    assert_eq!(checks.len(), 9);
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
        let checks = run_on(scenario_for(q), q);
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

/// The firmware master with drive-local damping (the paper's gains over CAN FD at 1 kHz, and over
/// classic CAN at 500 Hz): every rule passes, and `local-damping` saw real codes, clamped at the
/// played drives' damping_max (20 N·m·s/rad, below what the law asks of most joints at the pose).
#[test]
fn the_damped_master_conforms_and_clamps_at_damping_max() {
    for scenario in ["paper-sim2-fd-1khz", "paper-sim2-classic-500hz"] {
        let checks = run_on(scenario, MasterQuirk::None);
        eprint!("{scenario}\n{}", report(&checks));
        assert!(checks.iter().all(|c| c.pass), "{scenario}\n{}", report(&checks));
        let (codes, nonzero, largest) = damping_figures(&checks);
        assert!(codes > 1000 && nonzero > 100, "{scenario}: {codes} codes, {nonzero} non-zero");
        // Quantised downward: at most damping_max, and within one LSB (0.5 FD, 8 classic) of it.
        let lsb = if scenario.contains("classic") { 8.0 } else { 0.5 };
        assert!(largest <= 20.0 && largest > 20.0 - lsb - 1e-9, "{scenario}: largest {largest}");
        // The master still refuses to enable at the singular pose (its check on the modes'
        // existence), with or without the drives' loops.
        assert!(checks.iter().any(|c| c.name == "refuses-failing-gains" && c.pass));
    }
}
