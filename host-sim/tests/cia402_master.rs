//! The master conformance suite on the CiA 402 profile (`armbus conformance --profile cia402
//! --role master --bus in-process`, `docs/cia402.md` §16): the firmware's CiA 402 master passes
//! every rule against seven played drives on a virtual clock, and each of the suite's broken
//! masters fails exactly its own rule.

use armbus_sim::conformance::SteppedMaster;
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::cia402::conformance::{check_cia402_master, Bench, Cia402MasterQuirk, Quirked, CHECK_DRIVES};
use armbus_sim::profiles::cia402::rig::{cia402_master_holding, rated_mnm};
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::assemble::builtin_arm;

fn failed_on(scenario: &str, q: Cia402MasterQuirk) -> Vec<&'static str> {
    let s = Scenario::load(scenario).unwrap();
    let chain = builtin_arm("r2", None, &[]).unwrap();
    let start = s.start::<CHECK_DRIVES>().unwrap();
    let bench = Bench {
        period_us: u64::from(s.control.period_us),
        rated_mnm: rated_mnm::<CHECK_DRIVES>(&s).unwrap(),
        pose_rad: core::array::from_fn(|j| start[j]),
    };
    let mut make = || -> Result<Box<dyn SteppedMaster>, armbus_sim::Error> {
        Ok(Box::new(Quirked::new(cia402_master_holding::<CHECK_DRIVES>(&s, &chain, "gauss", 1.0, true)?, q)))
    };
    let checks = check_cia402_master(&bench, &mut make).unwrap();
    assert_eq!(checks.len(), 12);
    checks.iter().filter(|c| !c.pass).map(|c| c.name).collect()
}

fn failed(q: Cia402MasterQuirk) -> Vec<&'static str> {
    failed_on("cia402-classic", q)
}

#[test]
fn the_firmware_master_passes_every_rule() {
    assert_eq!(failed(Cia402MasterQuirk::None), Vec::<&str>::new());
}

/// On the damping path (CSV with the torque offset, an 8-byte RPDO1) the same rules read the
/// drives' mapping: the master passes, a broken one fails its own rule.
#[test]
fn on_the_damping_path_too() {
    use Cia402MasterQuirk as Q;
    let on = |q| failed_on("cia402-classic-damped", q);
    assert_eq!(on(Q::None), Vec::<&str>::new());
    assert_eq!(on(Q::NoDisable), vec!["stop-quick-then-disable"]);
    assert_eq!(on(Q::IgnoresFaults), vec!["stops-on-drive-fault"]);
    assert_eq!(on(Q::SkipsModeReadback), vec!["cst-before-enable"]);
}

#[test]
fn each_broken_master_fails_exactly_its_own_rule() {
    use Cia402MasterQuirk as Q;
    for (q, rule) in [
        (Q::SkipsDeviceType, "checks-before-start"),
        (Q::SkipsHeartbeat, "heartbeat-watched"),
        (Q::SkipsMaxTorque, "max-torque-before-enable"),
        (Q::SkipsModeReadback, "cst-before-enable"),
        (Q::IgnoresRatedTorque, "refuses-wrong-drive"),
        (Q::NoDisable, "stop-quick-then-disable"),
        (Q::DropsSync, "sync-each-period"),
        (Q::DoubleCommand, "one-rpdo-per-period"),
        (Q::LongRpdo, "rpdo-length"),
        (Q::IgnoresFaults, "stops-on-drive-fault"),
        (Q::IgnoresSilence, "stops-on-silent-drive"),
        (Q::IgnoresHeartbeat, "stops-on-lost-heartbeat"),
    ] {
        assert_eq!(failed(q), vec![rule], "{q:?}");
    }
}

/// As a user runs it: exit 0 when every rule passes, 1 when one fails, 2 for a wrong flag; JSON
/// with one object per rule.
#[test]
fn the_cli_exit_codes_are_the_verdict() {
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_armbus"))
            .args(["conformance", "--profile", "cia402", "--role", "master"])
            .args(args)
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned())
    };
    let (code, out) = run(&["--bus", "in-process", "--json"]);
    assert_eq!(code, Some(0), "{out}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j.as_array().unwrap().len(), 12);
    assert!(j.as_array().unwrap().iter().all(|c| c["pass"] == true));
    let (code, out) = run(&["--bus", "in-process", "--quirk", "no-disable"]);
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("FAIL stop-quick-then-disable"), "{out}");
    assert!(out.contains("12 rules, 11 passed, 1 failed"), "{out}");
    assert_eq!(run(&["--bus", "in-process", "--quirk", "ignores-scale"]).0, Some(2));
    assert_eq!(run(&["--bus", "in-process", "--scenario", "bus-classic-100hz"]).0, Some(2));
    assert_eq!(run(&["--bus", "vcan0"]).0, Some(2));
}
