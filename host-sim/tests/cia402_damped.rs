//! The CiA 402 damping path (`docs/cia402.md` §17) as a user runs it: `armbus demo --scenario
//! cia402-classic-damped`, the paper's Sim 2 gains (K = 200, B = 80 on every Cartesian axis) on
//! seven simulated CiA 402 drives at 256 Hz on classic CAN. The drives run cyclic synchronous
//! velocity with the law's torque in the torque offset and their velocity gain (0x2000) from the
//! law's diagonal. Checked: the bring-up sets them up so (CSV, the 8-byte RPDO1, the gains), the arm
//! gives the impedance's deflection under the 20 N push and returns, within the drives' torque
//! limits, Eq 19 keeps a J3 offset where Eq 20 does not; and the same gains in cyclic synchronous
//! torque, which the gain check refuses, do go unstable in the simulation.

mod common;

use armbus_protocol::canopen::cia402::{objects, Mode};
use armbus_protocol::canopen::sdo::Address;
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::cia402::rig::cia402_rig_for;
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::assemble::builtin_arm;
use common::{armbus, check_push_and_return, lockstep_pair, out_dir, scenario_1s, summary, Csv};

#[test]
fn the_papers_gains_hold_the_pose_over_a_256_hz_canopen_bus() {
    let out = out_dir("cia402-damped");
    let o = armbus(&["demo", "--scenario", "cia402-classic-damped", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut j3 = Vec::new();
    for law in ["min-accel", "gauss"] {
        let dir = out.join("cia402-classic-damped").join(law);
        let s = summary(&dir);
        let rt = &s["runtime"];
        assert_eq!(rt["phase"], "Operational", "{law}: {rt}");
        assert!(rt["stop_reason"].is_null());
        assert_eq!(rt["damping_path"], true);
        assert_eq!(rt["missed_cycles"], 0);
        assert_eq!(rt["saturated_torques"], 0);
        // The velocity gains: the law's diagonal at the start pose, each at least the Cartesian B
        // seen through the arm (tens of N·m·s/rad), none above the 115.8 of J2.
        let kv: Vec<f64> =
            rt["velocity_gains_nm_s_rad"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert_eq!(kv.len(), 7);
        assert!(kv.iter().all(|k| (50.0..120.0).contains(k)), "{law}: {kv:?}");
        assert_eq!(s["gain_check"]["stable"], true);
        assert_eq!(s["gain_check"]["gain_scale"], 1.0);
        assert!(s["gain_check"]["source"].as_str().unwrap().contains("CSV"));
        let load = &s["bus_load"];
        assert!(load["worst_case_load"].as_f64().unwrap() <= 0.70, "{load}");
        let c = Csv::read(&dir.join("trajectory.csv"));
        // 20 N up against K_z = 200 N/m: 100 mm at steady state, then back.
        j3.push(check_push_and_return(&c, law, 0.10, 0.004, 2.0));
        // Every RPDO1 is 8 bytes: controlword, target velocity, torque offset.
        let log = std::fs::read_to_string(dir.join("bus.log")).unwrap();
        let rpdo: Vec<&str> =
            log.lines().filter_map(|l| l.split(' ').nth(2)).filter(|f| f.starts_with("201#")).collect();
        assert!(rpdo.len() > 1000);
        assert!(rpdo.iter().all(|f| f.len() == 4 + 16), "{:?}", rpdo.iter().find(|f| f.len() != 20));
    }
    // The paper's Fig. 3 with its joint stiffness of 200 on J3: Eq 19 keeps J3 off, Eq 20 returns it.
    assert!(j3[0] > 5e-4 && j3[1] < j3[0] / 10.0, "{j3:?}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bring_up_puts_the_drives_in_csv_with_the_law_s_velocity_gains() {
    let s = Scenario::load("cia402-classic-damped").unwrap();
    let chain = builtin_arm("r2", None, &[]).unwrap();
    let mut r = cia402_rig_for::<7>(&s, &chain, "gauss", 1.0).unwrap();
    for _ in 0..100 {
        if r.master.phase() == armbus_firmware::runtime::cia402::Cia402Phase::Operational {
            break;
        }
        r.step().unwrap();
    }
    assert_eq!(r.master.phase(), armbus_firmware::runtime::cia402::Cia402Phase::Operational);
    let gains = r.master.velocity_gains_unm_s();
    for (d, g) in r.sim.drives.iter().zip(gains) {
        let od = d.dictionary();
        assert_eq!(od.value(&objects::MODES_DISPLAY), i64::from(Mode::CyclicVelocity as u8));
        assert_eq!(od.value(&objects::VELOCITY_GAIN), i64::from(g));
        assert_eq!(od.get(Address { index: 0x1600, sub: 0 }), 3);
        assert_eq!(od.get(Address { index: 0x1600, sub: 3 }) >> 16, 0x60B2);
        assert!(g > 50_000_000, "{g} µN·m·s/rad");
    }
}

#[test]
fn the_same_gains_in_cst_go_unstable() {
    // What the gain check refuses (spectral radius 7.5): the drives in CST.
    let mut s = Scenario::load("cia402-classic-damped").unwrap();
    s.drive.local_damping = false;
    let chain = builtin_arm("r2", None, &[]).unwrap();
    // The master itself refuses them before the 402 walk: its gain check at the measured pose.
    let mut r = cia402_rig_for::<7>(&s, &chain, "gauss", 1.0).unwrap();
    for _ in 0..100 {
        r.step().unwrap();
    }
    use armbus_firmware::runtime::cia402::{Cia402Config, Cia402Master, Cia402Phase as P};
    assert_eq!(r.master.phase(), P::Failed);
    assert_eq!(r.master.stop_reason(), Some(armbus_firmware::runtime::cia402::Cia402Stop::GainCheck));
    assert!(r.sim.braked(), "nothing was enabled");
    // Without that check, they run.
    let mut r = cia402_rig_for::<7>(&s, &chain, "gauss", 1.0).unwrap();
    let m = &r.master;
    r.master = Cia402Master::new(
        *m.controller(),
        *m.reference(),
        Cia402Config { gain_check: false, ..m.config() },
        m.drives(),
    );
    let mut failed = false;
    for _ in 0..1500 {
        if r.step().is_err() {
            failed = true;
            break;
        }
        if matches!(
            r.master.phase(),
            armbus_firmware::runtime::cia402::Cia402Phase::SafeStop { .. }
                | armbus_firmware::runtime::cia402::Cia402Phase::Stopped
        ) {
            break;
        }
    }
    let stopped = r.master.stop_reason();
    eprintln!("CST at these gains: plant failed {failed}, stop {stopped:?}, {} cycles", r.master.diagnostics().cycles);
    // Within a third of a second of operation a joint leaves its limits (the master stops) or the
    // arm's dynamics diverge.
    use armbus_firmware::runtime::cia402::Cia402Stop;
    assert!(
        failed || matches!(stopped, Some(Cia402Stop::Limit { .. } | Cia402Stop::Implausible { .. })),
        "ran on: {:?} {stopped:?}",
        r.master.phase()
    );
    assert!(r.master.diagnostics().cycles < 400);
}

/// `armbus sim` and `armbus control` in lockstep on the damping path: the CSV byte-identical to
/// the in-process run.
#[test]
fn two_programs_in_lockstep_are_byte_identical_on_the_damping_path() {
    use armbus_sim::rig::twoproc::ControlOptions;
    let base = out_dir("cia402-damped-two");
    let s = scenario_1s("cia402-classic-damped");
    let chain = builtin_arm("r2", None, &[]).unwrap();
    let mut rig = cia402_rig_for::<7>(&s, &chain, "min-accel", 1.0).unwrap();
    while !rig.sim.recorder.as_ref().unwrap().done() {
        rig.step().unwrap();
    }
    let inproc = rig.sim.recorder.take().unwrap().csv;
    let (_, ctl) = lockstep_pair(&s, &chain, "min-accel", &base, &ControlOptions::default());
    let two = std::fs::read_to_string(base.join("cia402-classic-damped/min-accel/trajectory.csv")).unwrap();
    assert!(two.lines().count() > 200);
    assert!(two == inproc, "the two-program CSV differs from the in-process one");
    assert_eq!(ctl["runtime"]["phase"], "Operational", "{ctl}");
    assert_eq!(ctl["runtime"]["damping_path"], true);
    std::fs::remove_dir_all(&base).ok();
}
