//! `armbus demo --scenario cia402-classic` as a user runs it: the default arm on seven simulated
//! CiA 402 drives over CANopen on classic CAN at 288 Hz, the firmware's CiA 402 master. Checked: the
//! pose holds within the impedance's deflection under the 10 N push and returns after it, no torque
//! reaches a drive's max torque, Eq 19 keeps a J3 offset under the push where Eq 20 does not (the
//! paper's Fig. 3), the frames are CANopen's (bring-up by SDO, NMT, SYNC with its counter, RPDO1,
//! TPDO1/2), `armbus decode --profile cia402` reads the log; and the master refuses or stops on what
//! a real bus can give it (a wrong rated torque, a drive without CST, an EMCY, a drive that stops
//! sending, a fault).

mod common;

use armbus_firmware::runtime::cia402::{Cia402Phase, Cia402Stop};
use armbus_protocol::canopen::cia402::{objects, State};
use armbus_protocol::canopen::sdo::abort;
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::cia402::rig::{cia402_rig_for, Cia402Rig};
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::assemble::builtin_arm;
use common::{armbus, check_push_and_return, lockstep_pair, out_dir, scenario_1s, summary, Csv};

fn run(out: &std::path::Path) {
    let o = armbus(&["demo", "--scenario", "cia402-classic", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn cia402_classic_holds_the_pose_and_eq20_keeps_j3() {
    let out = out_dir("cia402-demo");
    run(&out);
    let mut j3 = Vec::new();
    for law in ["min-accel", "gauss"] {
        let dir = out.join("cia402-classic").join(law);
        let s = summary(&dir);
        let rt = &s["runtime"];
        assert_eq!(rt["profile"], "cia402");
        assert_eq!(rt["phase"], "Operational", "{law}: {rt}");
        assert!(rt["stop_reason"].is_null());
        assert_eq!(rt["missed_cycles"], 0);
        assert_eq!(rt["saturated_torques"], 0);
        assert_eq!(rt["emcy_frames"], 0);
        assert_eq!(rt["unexpected_frames"], 0);
        assert_eq!(s["gain_check"]["stable"], true);
        assert_eq!(s["gain_check"]["gain_scale"], 1.0);
        // The timing model and the run agree the bus is at ≤ 70 % (288 Hz).
        let load = &s["bus_load"];
        assert!(load["worst_case_load"].as_f64().unwrap() <= 0.70, "{load}");
        assert!(load["measured_load"].as_f64().unwrap() <= load["worst_case_load"].as_f64().unwrap());
        let c = Csv::read(&dir.join("trajectory.csv"));
        // 10 N up against K_z = 200 N/m: 50 mm at steady state, then back; within the drives' max
        // torque (3000 ‰ of 40 and 10 N·m) by far.
        j3.push(check_push_and_return(&c, law, 0.05, 0.002, 4.0));
    }
    // The paper's Fig. 3: Eq 19 (min-accel) keeps J3 off under the push, Eq 20 (gauss) returns it.
    assert!(j3[0] > 5e-3 && j3[1] < 1e-3, "{j3:?}");
    // The frames are CANopen's, and armbus decode reads every one.
    let log = out.join("cia402-classic/gauss/bus.log");
    let o = armbus(&["decode", "--profile", "cia402", log.to_str().unwrap()]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    let first: Vec<&str> = text.lines().take(9).collect();
    assert!(first[0].ends_with("NMT ResetCommunication all nodes"), "{first:?}");
    assert!(first[1..8].iter().all(|l| l.contains("BootUp")), "{first:?}");
    assert!(first[8].ends_with("SDO read node 1: 1000.0 device type"), "{first:?}");
    for want in [
        "SDO write node 7: 6060.0 modes of operation = 10 (1 bytes)",
        "SDO value node 7: 6061.0 modes of operation display = 10",
        "SDO write node 3: 6076.0",
        "NMT Start all nodes",
        "SYNC 240",
        "TPDO1 node 7: OperationEnabled",
        "TPDO2 node 1: position",
        "RPDO1 node 5: controlword 0x000f",
        "heartbeat node 127: Operational",
    ] {
        if want == "SDO write node 3: 6076.0" {
            assert!(!text.contains(want), "the master must not write the rated torque");
        } else {
            assert!(text.contains(want), "no `{want}`");
        }
    }
    assert!(String::from_utf8_lossy(&o.stderr).contains(" 0 malformed"));
    let _ = std::fs::remove_dir_all(&out);
}

fn rig() -> Cia402Rig<7> {
    let s = Scenario::load("cia402-classic").unwrap();
    let chain = builtin_arm("r2", None, &[]).unwrap();
    cia402_rig_for::<7>(&s, &chain, "gauss", 1.0).unwrap()
}

fn until(r: &mut Cia402Rig<7>, cycles: usize, done: impl Fn(&Cia402Rig<7>) -> bool) {
    for _ in 0..cycles {
        if done(r) {
            return;
        }
        r.step().unwrap();
    }
    assert!(done(r), "{:?} {:?}", r.master.phase(), r.master.stop_reason());
}

#[test]
fn bring_up_refuses_a_wrong_rated_torque_and_a_drive_without_cst() {
    // Drive 3 says 20 N·m where the master was told 40: a per-mille command would be half the torque.
    let mut r = rig();
    r.sim.drives[2].dictionary_mut().set_value(&objects::RATED_TORQUE, 20_000);
    until(&mut r, 200, |r| r.master.phase() == Cia402Phase::Failed);
    assert_eq!(r.master.stop_reason(), Some(Cia402Stop::Mismatch { node: 3, index: 0x6076, sub: 0 }));
    assert!(r.sim.drives.iter().all(|d| d.state() == State::SwitchOnDisabled), "nothing enabled");
    // Drive 6 offers CSV only.
    let mut r = rig();
    r.sim.drives[5].dictionary_mut().set_value(&objects::SUPPORTED_MODES, 0x100);
    until(&mut r, 200, |r| r.master.phase() == Cia402Phase::Failed);
    assert_eq!(r.master.stop_reason(), Some(Cia402Stop::Mismatch { node: 6, index: 0x6502, sub: 0 }));
    // A max torque the drive refuses (peak above the drive's): the abort code stops bring-up.
    let mut r = rig();
    r.master = {
        let s = Scenario::load("cia402-classic").unwrap();
        let chain = builtin_arm("r2", None, &[]).unwrap();
        let mut m = armbus_sim::profiles::cia402::rig::cia402_master_for::<7>(&s, &chain, "gauss", 1.0).unwrap();
        // Told the drives peak at 5000 ‰: the model's 1000 N·m limit becomes 5000 ‰, above 3000.
        m = armbus_firmware::runtime::cia402::Cia402Master::new(
            *m.controller(),
            *m.reference(),
            m.config(),
            m.drives().map(|d| armbus_firmware::runtime::cia402::Cia402Drive { peak_permille: 5000, ..d }),
        );
        m
    };
    until(&mut r, 200, |r| r.master.phase() == Cia402Phase::Failed);
    assert_eq!(r.master.stop_reason(), Some(Cia402Stop::Abort { node: 1, index: 0x6072, sub: 0, code: abort::RANGE }));
}

#[test]
fn the_master_stops_on_emcy_missing_tpdos_and_a_drive_fault() {
    // An over-temperature fault on drive 4: its EMCY stops the master; quick stop, then disable.
    let mut r = rig();
    until(&mut r, 400, |r| r.master.phase() == Cia402Phase::Operational);
    for _ in 0..20 {
        r.step().unwrap();
    }
    r.sim.drives[3].fault(armbus_protocol::canopen::emcy::code::OVER_TEMPERATURE);
    until(&mut r, 5, |r| matches!(r.master.phase(), Cia402Phase::SafeStop { .. }));
    assert_eq!(r.master.stop_reason(), Some(Cia402Stop::Emcy { node: 4, code: 0x4210 }));
    // The others brake in quick stop to rest, then switch on disabled; at the end disable voltage.
    until(&mut r, 400, |r| r.master.phase() == Cia402Phase::Stopped);
    for _ in 0..3 {
        r.step().unwrap();
    }
    for (k, d) in r.sim.drives.iter().enumerate() {
        let want = if k == 3 { State::Fault } else { State::SwitchOnDisabled };
        assert_eq!(d.state(), want, "drive {}", k + 1);
        assert_eq!(d.torque_nm(), 0.0);
    }
    // A drive that stops sending TPDOs (its TPDO2 made invalid behind the master's back): held
    // one cycle, then stopped.
    let mut r = rig();
    until(&mut r, 400, |r| r.master.phase() == Cia402Phase::Operational);
    let a = armbus_protocol::canopen::sdo::Address { index: 0x1801, sub: 1 };
    r.sim.drives[6].dictionary_mut().set(a, 0x8000_0287);
    until(&mut r, 4, |r| matches!(r.master.phase(), Cia402Phase::SafeStop { .. }));
    assert_eq!(r.master.stop_reason(), Some(Cia402Stop::MissingTpdo { node: 7 }));
    assert_eq!(r.master.diagnostics().missing_tpdos, 2);
}

#[test]
fn two_programs_in_lockstep_are_byte_identical_to_the_in_process_run() {
    use armbus_sim::rig::twoproc::ControlOptions;
    let base = out_dir("cia402-two");
    for law in ["gauss", "min-accel"] {
        let s = scenario_1s("cia402-classic");
        let chain = builtin_arm("r2", None, &[]).unwrap();
        let mut rig = cia402_rig_for::<7>(&s, &chain, law, 1.0).unwrap();
        while !rig.sim.recorder.as_ref().unwrap().done() {
            rig.step().unwrap();
        }
        let inproc = rig.sim.recorder.take().unwrap().csv;
        let (simr, ctl) = lockstep_pair(&s, &chain, law, &base, &ControlOptions::default());
        let two = std::fs::read_to_string(base.join("cia402-classic").join(law).join("trajectory.csv")).unwrap();
        assert!(two.lines().count() > 200, "{law}");
        assert!(two == inproc, "{law}: the two-program CSV differs from the in-process one");
        assert_eq!(ctl["runtime"]["phase"], "Operational", "{ctl}");
        assert_eq!(ctl["runtime"]["missed_cycles"], 0);
        assert!(simr["lockstep"]["frames_in"].as_u64().unwrap() > 7 * 280);
    }
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn real_time_over_threads_ends_with_every_drive_off() {
    use armbus_sim::bus::realtime::{control_played_realtime, serve_played_realtime};
    use armbus_sim::bus::transport::pair;
    use armbus_sim::profiles::cia402::rig::{cia402_master_for, cia402_node_for};
    use std::time::Duration;
    // Two threads on the wall clock: whatever a busy machine does to the timing (a late cycle may
    // stop the master early), the run ends with the master stopped or failed and no drive left
    // applying torque.
    let s = Scenario::load("cia402-classic").unwrap();
    let chain = builtin_arm("r2", None, &[]).unwrap();
    let mut master = cia402_master_for::<7>(&s, &chain, "gauss", 1.0).unwrap();
    let (mut a, mut b) = pair();
    let (s2, c2) = (s.clone(), chain.clone());
    let sim = std::thread::spawn(move || {
        let mut node = cia402_node_for::<7>(&s2, &c2).unwrap();
        let out = serve_played_realtime(&mut a, &mut node, Duration::from_secs(20), Duration::from_secs(2)).unwrap();
        (out, node.drives.iter().map(|d| (d.state(), d.torque_nm())).collect::<Vec<_>>())
    });
    let stats = control_played_realtime(&mut b, &mut master, 3472, Duration::from_millis(1500), 320).unwrap();
    drop(b);
    let (out, drives) = sim.join().unwrap();
    eprintln!(
        "real time over threads: {} cycles, {} missed, {:?}, {drives:?}, diverged {:?} {:?}",
        stats.cycles, stats.missed_cycles, stats.stop_reason, out.diverged_at_s, out.divergence
    );
    assert!(matches!(stats.phase.as_str(), "Stopped" | "Failed"), "{}", stats.phase);
    assert!(drives.iter().all(|(st, tau)| *st != State::OperationEnabled && *tau == 0.0), "{drives:?}");
    assert!(out.frames_in > 0 && stats.cycles > 0);
    assert!(out.diverged_at_s.is_none(), "{:?}", out.divergence);
}

#[test]
fn with_hold_enabled_pose_the_arm_stays_where_it_was_at_enable() {
    use armbus_sim::profiles::cia402::rig::cia402_master_holding;
    // The arm 0.1 rad off the scenario's start pose in J1 (a real arm is where it is).
    let s = Scenario::load("cia402-classic").unwrap();
    let chain = builtin_arm("r2", None, &[]).unwrap();
    let mut moved = Vec::new();
    for hold in [true, false] {
        let mut r = rig();
        r.master = cia402_master_holding::<7>(&s, &chain, "gauss", 1.0, hold).unwrap();
        r.sim.plant.q_rad[0] += 0.1;
        let q_enable = r.sim.plant.q_rad;
        until(&mut r, 400, |r| r.master.phase() == Cia402Phase::Operational);
        // 0.25 s of operation, before the scenario's push.
        for _ in 0..72 {
            r.step().unwrap();
        }
        moved.push((r.sim.plant.q_rad - q_enable).norm());
    }
    assert!(moved[0] < 1e-3, "held: {moved:?}");
    assert!(moved[1] > 0.01, "without the hold the law pulls the arm towards the start pose: {moved:?}");
}
