//! `armbus demo --scenario openarm-fd|openarm-classic` as a user runs it: the OpenArm v1.0 arm on
//! eight simulated Damiao motors (seven joints and the gripper) in MIT mode, the firmware's Damiao
//! master, the timed in-process bus at the highest rate `armbus budget` fits. Checked: the pose
//! holds within the impedance's deflection under the 10 N push and returns after it, no motor's
//! torque or velocity saturates, Eq 19 keeps a J3 offset under the push where Eq 20 does not (the
//! paper's Fig. 3), the gain check refuses or fits gains the bus rate cannot carry, the frames on
//! the bus are the profile's, and `armbus decode --profile damiao` reads the log.

mod common;

use armbus_sim::profiles::LoadScenario as _;
use std::path::Path;

use armbus_protocol::damiao::OPENARM_V10;
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::damiao::rig::damiao_rig_for;
use armbus_sim::rig::assemble::builtin_arm;
use common::{armbus, lockstep_pair, scenario_1s, summary, Csv};

/// What both OpenArm scenarios must show, per law: no stop, no missing reply, no saturated torque
/// code, peaks inside every motor's T_MAX and V_MAX, the push's deflection, the return.
fn check_run(dir: &Path, scenario: &str, law: &str) -> Csv {
    let s = summary(dir);
    let tag = format!("{scenario}/{law}");
    assert!(s["runtime"]["stop_reason"].is_null(), "{tag}: {}", s["runtime"]);
    assert_eq!(s["runtime"]["phase"], "Operational", "{tag}");
    assert_eq!(s["runtime"]["missed_cycles"], 0, "{tag}");
    assert_eq!(s["runtime"]["saturated_torques"], 0, "{tag}");
    assert_eq!(s["runtime"]["duplicate_replies"], 0, "{tag}");
    assert_eq!(s["runtime"]["unexpected_frames"], 0, "{tag}");
    assert_eq!(s["bus_stats"]["overruns"], 0, "{tag}");
    let csv = Csv::read(&dir.join("trajectory.csv"));
    for (j, m) in OPENARM_V10.iter().take(7).enumerate() {
        let r = m.kind.ranges();
        let tau = s["peak"]["torque_nm"][j].as_f64().unwrap();
        let qd = csv.col(&format!("qd{}", j + 1)).iter().fold(0.0f64, |a, x| a.max(x.abs()));
        assert!(tau < 0.5 * r.t_max_nm, "{tag}: J{} peak torque {tau} of ±{}", j + 1, r.t_max_nm);
        assert!(qd < 0.5 * r.v_max_rad_s, "{tag}: J{} peak speed {qd} of ±{}", j + 1, r.v_max_rad_s);
    }
    let z0 = csv.at("z", 0.0);
    let (x0, y0) = (csv.at("x", 0.0), csv.at("y", 0.0));
    // Under the 10 N push (0.3 .. 2.8 s), settled: the Cartesian stiffness's 10 / K_z.
    let k_z = 200.0 * s["gain_check"]["gain_scale"].as_f64().unwrap();
    let dz = csv.at("z", 2.7) - z0;
    assert!((dz - 10.0 / k_z).abs() < 0.15 * 10.0 / k_z, "{tag}: deflection {dz} m, expected {} m", 10.0 / k_z);
    // Released: back at the held pose.
    let back =
        ((csv.at("x", 4.99) - x0).powi(2) + (csv.at("y", 4.99) - y0).powi(2) + (csv.at("z", 4.99) - z0).powi(2)).sqrt();
    assert!(back < 0.015, "{tag}: {back} m from the held pose after the release");
    csv
}

#[test]
fn openarm_fd_holds_the_pose_and_eq20_keeps_j3() {
    let out = common::out_dir("openarm-fd");
    let o = armbus(&["demo", "--scenario", "openarm-fd", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = out.join("openarm-fd");
    for f in ["fig2_tip_xyz.png", "fig3_j3.png", "min-accel/bus.log", "gauss/torques.png"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let eq19 = check_run(&dir.join("min-accel"), "openarm-fd", "min-accel");
    let eq20 = check_run(&dir.join("gauss"), "openarm-fd", "gauss");
    // The paper's Fig. 3 on the OpenArm: under the held push Eq 19 keeps J3 off its reference,
    // Eq 20 returns it.
    let (j3_19, j3_20) = (eq19.at("q3", 2.7), eq20.at("q3", 2.7));
    assert!(j3_19 > 5e-3, "Eq 19 keeps a J3 offset: {j3_19}");
    assert!(j3_20.abs() < 0.2 * j3_19, "Eq 20 returns J3: {j3_20} (Eq 19: {j3_19})");
    for law in ["min-accel", "gauss"] {
        let s = summary(&dir.join(law));
        // Both stable at 565 Hz with the scenario's gains; the motors carry kd, some at KD_MAX.
        assert_eq!(s["gain_check"]["gain_scale"], 1.0, "{law}");
        assert!(s["gain_check"]["spectral_radius"].as_f64().unwrap() < 1.0);
        assert!(s["runtime"]["saturated_kd"].as_u64().unwrap() > 0, "{law}");
        // The bus the budget promised: 8 motors at 565 Hz, ≤ 70 % worst case.
        let load = s["bus_load"]["worst_case_load"].as_f64().unwrap();
        let measured = s["bus_load"]["measured_load"].as_f64().unwrap();
        assert!(load <= 0.7 && measured <= load, "{law}: {load} {measured}");
    }
    // Every frame is the profile's: MIT commands on 0x01..0x08 and replies on 0x11..0x18 as CAN FD
    // with the bit-rate switch, register requests on 0x7FF; eight commands a cycle once running.
    let log = std::fs::read_to_string(dir.join("gauss/bus.log")).unwrap();
    let ids: Vec<(u32, bool)> = log
        .lines()
        .map(|l| {
            let f = l.split_whitespace().nth(2).unwrap();
            let (id, rest) = f.split_once('#').unwrap();
            (u32::from_str_radix(id, 16).unwrap(), rest.starts_with("#1"))
        })
        .collect();
    assert!(ids.iter().all(|(id, fd)| *fd && ((1..=8).contains(id) || (0x11..=0x18).contains(id) || *id == 0x7FF)));
    let commands = ids.iter().filter(|(id, _)| (1..=8).contains(id)).count();
    let replies = ids.iter().filter(|(id, _)| (0x11..=0x18).contains(id)).count();
    assert!(commands > 8 * 2800, "{commands}");
    // Every frame to a motor is answered on its reply id but clear error (8); the 5 register
    // requests of each motor's bring-up (on 0x7FF) are answered there too.
    assert_eq!(replies, commands - 8 + 8 * 5);
    // armbus decode reads the log.
    let o = armbus(&["decode", "--profile", "damiao", dir.join("gauss/bus.log").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.lines().count() >= log.lines().count(), "{}", text.lines().count());
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn openarm_classic_fits_the_gains_the_rate_cannot_carry() {
    let out = common::out_dir("openarm-classic");
    let o = armbus(&["demo", "--scenario", "openarm-classic", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = out.join("openarm-classic");
    let eq19 = check_run(&dir.join("min-accel"), "openarm-classic", "min-accel");
    check_run(&dir.join("gauss"), "openarm-classic", "gauss");
    // At 272 Hz Eq 19's gains are unstable: the check fitted them, and Eq 20 kept its own.
    let fitted = summary(&dir.join("min-accel"))["gain_check"].clone();
    assert_eq!(fitted["stable"], false);
    let scale = fitted["gain_scale"].as_f64().unwrap();
    assert!((scale - 0.9 * fitted["max_gain_scale"].as_f64().unwrap()).abs() < 1e-12 && scale < 1.0, "{fitted}");
    assert_eq!(summary(&dir.join("gauss"))["gain_check"]["gain_scale"], 1.0);
    assert!(eq19.at("q3", 2.7) > 5e-3);
    // Without [gain_check] fit the run is refused, with the check's figures, and the demo fails.
    let text = Scenario::load("openarm-classic").unwrap();
    let mut s =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/openarm-classic.toml")).unwrap();
    s = s.replace("fit = true", "fit = false");
    let file = out.join("refused.toml");
    std::fs::write(&file, s).unwrap();
    let o = armbus(&["demo", "--scenario", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("min-accel") && err.contains("unstable at 3677 µs") && err.contains("largest stable scale"),
        "{err}"
    );
    assert!(!out.join("openarm-classic/min-accel.partial").exists());
    assert_eq!(text.name, "openarm-classic");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn the_gripper_holds_and_every_motor_is_fed_through_bring_up() {
    // At 272 Hz the eight motors' one-a-cycle enable takes 29 ms, past their 20 ms watchdog: the
    // motors enabled first are kept fed with damping-only commands, none times out.
    let s = Scenario::load("openarm-classic").unwrap();
    let chain = builtin_arm("openarm", None, &[]).unwrap();
    let mut rig = damiao_rig_for::<7>(&s, &chain, "gauss", 1.0).unwrap();
    while !rig.sim.recording_done() {
        rig.step().unwrap();
    }
    assert!(
        rig.sim.drives.iter().all(|m| !m.status().is_fault()),
        "{:?}",
        rig.sim.drives.iter().map(|m| m.status()).collect::<Vec<_>>()
    );
    assert_eq!(rig.sim.drives.len(), 8);
    // The gripper's shaft stayed where it was enabled (its PD: kp 5, kd 0.1).
    let g = rig.sim.gripper.unwrap();
    assert!(g.sense.q_rad.abs() < 1e-3 && g.sense.qd_rad_s.abs() < 1e-2, "{:?}", g.sense);
    assert!(rig.master.diagnostics().commanded_cycles > 1300);
}

#[test]
fn two_programs_in_lockstep_are_byte_identical_to_the_in_process_run() {
    use armbus_sim::rig::twoproc::ControlOptions;
    let base = common::out_dir("openarm-two");
    // Both buses (the timed FD one at 565 Hz, the classic one at 272 Hz with Eq 19's gains fitted).
    for (name, law) in [("openarm-fd", "gauss"), ("openarm-classic", "min-accel")] {
        let s = scenario_1s(name);
        let chain = builtin_arm("openarm", None, &[]).unwrap();
        let mut rig = damiao_rig_for::<7>(&s, &chain, law, {
            let v =
                armbus_sim::runs::demo::gain_verdict::<armbus_sim::profiles::damiao::rig::Damiao, 7>(&s, &chain, law)
                    .unwrap();
            v.0
        })
        .unwrap();
        while !rig.sim.recording_done() {
            rig.step().unwrap();
        }
        let inproc = rig.sim.recorder.take().unwrap().csv;
        let (simr, ctl) = lockstep_pair(&s, &chain, law, &base, &ControlOptions::default());
        let two = std::fs::read_to_string(base.join(name).join(law).join("trajectory.csv")).unwrap();
        assert!(two.lines().count() > 200, "{name}");
        assert!(two == inproc, "{name}/{law}: the two-program CSV differs from the in-process one");
        assert_eq!(ctl["runtime"]["phase"], "Operational", "{ctl}");
        assert_eq!(ctl["runtime"]["missed_cycles"], 0);
        assert!(simr["lockstep"]["frames_in"].as_u64().unwrap() > 8 * 200);
        assert_eq!(ctl["gain_check"]["gain_scale"].as_f64().unwrap() < 1.0, name == "openarm-classic");
    }
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn real_time_over_threads_ends_with_every_motor_disabled() {
    use armbus_protocol::damiao::feedback::MotorStatus;
    use armbus_sim::bus::realtime::{control_played_realtime, serve_played_realtime};
    use armbus_sim::bus::transport::pair;
    use armbus_sim::profiles::damiao::rig::{damiao_master_for, motor_node_for};
    use std::time::Duration;
    // Two threads on the wall clock: whatever a busy machine does to the timing (a late cycle may
    // stop the master early, a stalled one may let a motor's watchdog fire), the run ends with the
    // master stopped and no motor left enabled; on an idle one the law ran and the stop was the
    // requested one.
    let s = Scenario::load("openarm-fd").unwrap();
    let chain = builtin_arm("openarm", None, &[]).unwrap();
    let mut master = damiao_master_for::<7>(&s, &chain, "gauss", 1.0, true).unwrap();
    let (mut a, mut b) = pair();
    let (s2, c2) = (s.clone(), chain.clone());
    let sim = std::thread::spawn(move || {
        let mut node = motor_node_for::<7>(&s2, &c2).unwrap();
        let out = serve_played_realtime(&mut a, &mut node, Duration::from_secs(20), Duration::from_secs(2)).unwrap();
        (out, node.drives.iter().map(|m| m.status()).collect::<Vec<_>>())
    });
    let stats = control_played_realtime(&mut b, &mut master, 1770, Duration::from_millis(1500), 300).unwrap();
    drop(b);
    let (out, statuses) = sim.join().unwrap();
    eprintln!(
        "real time over threads: {} cycles, {} missed, {:?}, {statuses:?}",
        stats.cycles, stats.missed_cycles, stats.stop_reason
    );
    assert!(matches!(stats.phase.as_str(), "Stopped" | "Failed"), "{}", stats.phase);
    assert!(statuses.iter().all(|st| *st != MotorStatus::Enabled), "{statuses:?}");
    assert!(out.frames_in > 0 && stats.cycles > 0);
    assert!(out.diverged_at_s.is_none(), "{:?}", out.divergence);
}
