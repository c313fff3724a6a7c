//! The firmware's Damiao master (`firmware/src/runtime/damiao.rs`) against the simulated Damiao
//! motors of the OpenArm arm (`host-sim/src/profiles/damiao/motor.rs`), frames in and out on a virtual
//! clock: the bring-up reads and checks every motor's mode and scale and writes its watchdog before
//! enabling; each cycle one MIT command per motor with kp 0 and kd ≤ KD_MAX; a wrong scale refuses
//! to enable; a motor fault and a silent motor stop with damping-only commands, then disable.
//! The shafts are heavy (they hold still): the law's torques are checked as frames, not as motion.

use armbus_firmware::bus::{BusError, CanBus};
use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::runtime::damiao::{DamiaoConfig, DamiaoMaster, DamiaoPhase, DamiaoStop, CONFIG_STEPS};
use armbus_protocol::damiao::mit::MitCommandRepr;
use armbus_protocol::damiao::motor::MitScale;
use armbus_protocol::damiao::register::{RegisterRequestRepr, RegisterValue, Rid, REQUEST_ID};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::{Motor, OPENARM_V10};
use armbus_protocol::RawFrame;
use armbus_sim::profiles::damiao::conformance::ServedMotors;
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::assemble::builtin_arm;
use nalgebra::{SVector, Vector3};

/// Collects what the master transmits.
#[derive(Default)]
struct Wire(Vec<RawFrame>);

impl CanBus for Wire {
    fn transmit(&mut self, f: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        self.0.push(*f);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        Err(nb::Error::WouldBlock)
    }
}

const PERIOD_US: u64 = 2000;

/// The held pose, inside every joint's limits (J4's lower limit is 0: its zero code, −step/2,
/// would be outside) and away from the shoulder's singularity (J1 and J3 share an axis at q2 = 0).
const Q0: [f64; 7] = [0.0, 0.3, 0.0, 0.5, 0.0, 0.0, 0.0];

/// The served motors, their heavy shafts at `Q0`.
fn served_arm() -> ServedMotors {
    served_at(Q0)
}

/// The served motors, their heavy shafts at `q`.
fn served_at(q: [f64; 7]) -> ServedMotors {
    let mut s = ServedMotors::with_inertia(&OPENARM_V10[..7], 1e4);
    for ((_, rotor), q) in s.motors_mut().iter_mut().zip(q) {
        rotor.sense.q_rad = q;
    }
    s
}

fn arm() -> [Motor; 7] {
    core::array::from_fn(|k| OPENARM_V10[k])
}

fn master() -> DamiaoMaster<f64, 7> {
    let model = builtin_arm("openarm", None, &[]).unwrap().model::<7>(Vector3::new(0.0, 0.0, -9.81)).unwrap();
    let q0 = SVector::<f64, 7>::from_column_slice(&Q0);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let mut gains = Gains::<f64, 7>::isotropic(100.0, 20.0, 0.5);
    gains.joint_stiffness = nalgebra::SMatrix::identity() * 5.0;
    let ctl = Controller::new(model, Law::Gauss, gains);
    DamiaoMaster::new(
        ctl,
        reference,
        DamiaoConfig { period_us: PERIOD_US as u32, stop_cycles: 20, ..Default::default() },
        arm(),
    )
}

/// Runs `cycles` periods; `drop` filters the motors' answers (a silent motor). Returns every frame
/// the master sent, by cycle.
fn run(
    m: &mut DamiaoMaster<f64, 7>,
    served: &mut ServedMotors,
    cycles: u64,
    drop: impl Fn(&RawFrame) -> bool,
) -> Vec<Vec<RawFrame>> {
    run_with(m, served, cycles, |f| (!drop(f)).then_some(*f))
}

/// [`run`], each of the motors' answers passed through `wire` (`None`: lost; a changed frame: a
/// bit flipped past the CAN CRC).
fn run_with(
    m: &mut DamiaoMaster<f64, 7>,
    served: &mut ServedMotors,
    cycles: u64,
    wire_of: impl Fn(&RawFrame) -> Option<RawFrame>,
) -> Vec<Vec<RawFrame>> {
    let mut sent = Vec::new();
    // Time goes on from the cycles the master has run.
    let first = u64::from(m.diagnostics().cycles);
    for c in first..first + cycles {
        let t = c * PERIOD_US;
        m.start_cycle(t);
        let mut wire = Wire::default();
        m.flush(&mut wire);
        for f in &wire.0 {
            let mut out = Vec::new();
            served.receive(f, &mut out);
            for r in out.iter().filter_map(&wire_of) {
                m.handle_frame(t + 100, &r);
            }
        }
        served.advance(t + PERIOD_US);
        m.end_cycle(t + PERIOD_US - 100);
        sent.push(wire.0);
    }
    sent
}

fn mit_of(frames: &[RawFrame]) -> Vec<(u32, MitCommandRepr)> {
    frames
        .iter()
        .filter(|f| (1..=7).contains(&f.raw_id()) && f.payload()[..7] != [0xFF; 7])
        .map(|f| (f.raw_id(), MitCommandRepr::parse(f.raw_id() as u16, f.payload()).unwrap()))
        .collect()
}

#[test]
fn bring_up_then_mit_commands_with_the_damping_in_the_motors() {
    let mut m = master();
    let mut served = served_arm();
    let bring_up = 7 * u64::from(CONFIG_STEPS) + 7;
    let sent = run(&mut m, &mut served, bring_up + 300, |_| false);
    assert_eq!(m.phase(), DamiaoPhase::Operational, "{:?}", m.stop_reason());
    // The first motor's bring-up, one request a cycle: disable, clear error, the four reads, the write.
    let first: Vec<[u8; 8]> = sent[..7].iter().map(|c| c[0].payload().try_into().unwrap()).collect();
    assert_eq!(first[0], SpecialCommand::Disable.emit());
    assert_eq!(first[1], SpecialCommand::ClearError.emit());
    for (k, rid) in [(2, Rid::ControlMode), (3, Rid::PMax), (4, Rid::VMax), (5, Rid::TMax)] {
        assert_eq!(first[k], RegisterRequestRepr::read(1, rid as u8).emit());
    }
    assert_eq!(first[6], RegisterRequestRepr::write(1, Rid::Timeout as u8, RegisterValue::U32(400)).emit());
    // Every motor has its watchdog (400 × 50 µs = 20 ms) before any enable.
    assert!(served.motors().iter().all(|(mo, _)| mo.register(Rid::Timeout as u8) == RegisterValue::U32(400)));
    // Operational: one MIT command per motor per cycle, kp 0, kd at most KD_MAX.
    for cycle in &sent[bring_up as usize + 1..] {
        let c = mit_of(cycle);
        assert_eq!(c.iter().map(|x| x.0).collect::<Vec<_>>(), (1..=7).collect::<Vec<_>>());
        assert!(c.iter().all(|(_, r)| r.kp == 0 && r.kd <= 4095));
    }
    let d = m.diagnostics();
    assert_eq!((d.missing_replies, d.duplicate_replies, d.unexpected_frames), (0, 0, 0), "{d:?}");
    assert!(d.commanded_cycles >= 299, "{d:?}");
    // Damping in the motors: the law's velocity-gain diagonal, some joints at KD_MAX.
    let last = mit_of(sent.last().unwrap());
    assert!(last.iter().any(|(_, r)| r.kd > 0), "{last:?}");
    // The motors hold the torque they were commanded (kp 0, the shaft at rest: τ = τ_ff − kd v).
    let (mo, _) = &served.motors()[1];
    let s = MitScale::of(OPENARM_V10[1].kind);
    let c = last[1].1.decode::<f64>(&s);
    assert!((mo.held_torque_nm() - (c.torque_nm + c.kd_nm_s_rad * c.velocity_rad_s)).abs() < 1e-3);
}

#[test]
fn a_wrong_scale_refuses_to_enable() {
    let mut m = master();
    let mut served = served_arm();
    // Motor 3 (DM4340) with the older VMAX of 8 rad/s.
    let w = RegisterRequestRepr::write(3, Rid::VMax as u8, RegisterValue::F32(8.0)).emit();
    served.receive(&RawFrame::new_standard(REQUEST_ID, &w, false, false).unwrap(), &mut Vec::new());
    let sent = run(&mut m, &mut served, 100, |_| false);
    assert_eq!(m.phase(), DamiaoPhase::Failed);
    assert_eq!(m.stop_reason(), Some(DamiaoStop::Mismatch { motor: 2, rid: Rid::VMax as u8 }));
    let enables = sent.iter().flatten().filter(|f| f.payload() == SpecialCommand::Enable.emit()).count();
    assert_eq!(enables, 0);
}

#[test]
fn a_fault_and_a_silent_motor_stop_with_damping_then_disable() {
    let bring_up = 7 * u64::from(CONFIG_STEPS) + 7;
    // The master's own temperature limit (80 °C): motor 5 reports 85 °C.
    let mut m = master();
    let mut served = served_arm();
    run(&mut m, &mut served, bring_up + 50, |_| false);
    served.motors_mut()[4].0.set_temperatures_c(85.0, 60.0);
    run(&mut m, &mut served, 5, |_| false);
    assert_eq!(m.stop_reason(), Some(DamiaoStop::Temperature { motor: 4 }));
    // The motor's own over-temperature fault (its OT_Value lowered to 70 °C, at 75 °C): status B.
    let mut m = master();
    let mut served = served_arm();
    let w = RegisterRequestRepr::write(5, Rid::OverTemperature as u8, RegisterValue::F32(70.0)).emit();
    served.receive(&RawFrame::new_standard(REQUEST_ID, &w, false, false).unwrap(), &mut Vec::new());
    run(&mut m, &mut served, bring_up + 50, |_| false);
    served.motors_mut()[4].0.set_temperatures_c(75.0, 60.0);
    let sent = run(&mut m, &mut served, 40, |_| false);
    assert_eq!(m.stop_reason(), Some(DamiaoStop::MotorFault { motor: 4, status: 0xB }));
    assert_eq!(m.phase(), DamiaoPhase::Stopped);
    // Damping only after the stop (kp 0, τ the zero code, kd 0.4 × KD_MAX), then a disable each.
    let stop_cmds: Vec<_> = sent[3..15].iter().flat_map(|c| mit_of(c)).collect();
    assert!(!stop_cmds.is_empty());
    assert!(stop_cmds.iter().all(|(_, r)| r.kp == 0 && r.torque == 2047 && r.kd == 1638), "{stop_cmds:?}");
    let disables = sent.iter().flatten().filter(|f| f.payload() == SpecialCommand::Disable.emit()).count();
    assert_eq!(disables, 7);
    // A silent motor 2: its reply missing beyond hold_cycles (1) → stop.
    let mut m = master();
    let mut served = served_arm();
    run(&mut m, &mut served, bring_up + 10, |_| false);
    run(&mut m, &mut served, 5, |f| f.raw_id() == 0x12);
    assert_eq!(m.stop_reason(), Some(DamiaoStop::MissingReply { motor: 1 }));
    assert!(m.diagnostics().missing_replies >= 2);
}

/// The master conformance suite on the Damiao profile (`armbus conformance --profile damiao --role
/// master --bus in-process`): the firmware master passes every rule, each broken master fails
/// exactly its own.
#[test]
fn the_master_conformance_suite_on_the_damiao_profile() {
    use armbus_sim::formats::scenario::Scenario;
    use armbus_sim::profiles::damiao::conformance::{
        check_damiao_master, DamiaoMasterPort, DamiaoMasterQuirk, Quirked,
    };
    let (classic, fd) = (Scenario::load("openarm-classic").unwrap(), Scenario::load("openarm-fd").unwrap());
    let chain = builtin_arm("openarm", None, &[]).unwrap();
    let verdict = |q: DamiaoMasterQuirk| {
        let mut make = |period_us: u64| -> Result<Box<dyn DamiaoMasterPort>, armbus_sim::Error> {
            let s = if u64::from(fd.control.period_us) == period_us { &fd } else { &classic };
            let m = armbus_sim::profiles::damiao::rig::damiao_master_for::<7>(s, &chain, "gauss", 1.0, true)?;
            Ok(Box::new(Quirked::new(m, q)))
        };
        let checks = check_damiao_master(&mut make).unwrap();
        assert_eq!(checks.len(), 8);
        checks.iter().filter(|c| !c.pass).map(|c| c.name).collect::<Vec<_>>()
    };
    assert_eq!(verdict(DamiaoMasterQuirk::None), Vec::<&str>::new());
    for (q, rule) in [
        (DamiaoMasterQuirk::IgnoresScale, "refuses-wrong-scale"),
        (DamiaoMasterQuirk::SkipsWatchdog, "watchdog-before-enable"),
        (DamiaoMasterQuirk::StarvesInBringUp, "fed-within-timeout"),
        (DamiaoMasterQuirk::NoDisable, "stop-damps-then-disables"),
        (DamiaoMasterQuirk::DoubleCommand, "one-command-per-cycle"),
        (DamiaoMasterQuirk::IgnoresFaults, "stops-on-motor-fault"),
        (DamiaoMasterQuirk::IgnoresSilence, "stops-on-silent-motor"),
    ] {
        assert_eq!(verdict(q), vec![rule], "{q:?}");
    }
}

/// At the shoulder's singularity (q2 = 0: J1 and J3 on one axis) the master refuses before any
/// enable: the gain check at the pose of the disable replies, where the law would run its damped
/// least squares (`runtime::check_before_enable`).
#[test]
fn a_singular_pose_is_refused_before_any_enable() {
    let mut m = master();
    let mut served = served_at([0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]);
    let sent = run(&mut m, &mut served, 7 * u64::from(CONFIG_STEPS) + 20, |_| false);
    assert_eq!(m.phase(), DamiaoPhase::Failed);
    assert_eq!(m.stop_reason(), Some(DamiaoStop::GainCheck));
    let enables = sent.iter().flatten().filter(|f| f.payload() == SpecialCommand::Enable.emit()).count();
    assert_eq!(enables, 0);
    // The same master at a regular pose brings every motor up.
    let mut m = master();
    let mut served = served_arm();
    run(&mut m, &mut served, 7 * u64::from(CONFIG_STEPS) + 20, |_| false);
    assert_eq!(m.phase(), DamiaoPhase::Operational, "{:?}", m.stop_reason());
}

/// A reply has no CRC of its own (`docs/damiao.md` §9): one reply with a bit flipped past the CAN
/// CRC (motor 3's speed at the end of its range) is taken as missing and ridden through; the same
/// in two replies in a row is no reading, and stops.
#[test]
fn one_corrupted_reply_is_ridden_through_two_in_a_row_stop() {
    let bring_up = 7 * u64::from(CONFIG_STEPS) + 7;
    // Bit 7 of byte 3 is the speed's top bit: at rest (code 0x7FF or 0x800) its flip is ±VMAX.
    let flip = |f: &RawFrame| {
        let mut p = [0u8; 8];
        p.copy_from_slice(f.payload());
        p[3] ^= 0x80;
        RawFrame::new_standard(f.raw_id() as u16, &p, false, false)
    };
    let corrupt_motor_3 = |f: &RawFrame| if f.raw_id() == 0x13 { flip(f) } else { Some(*f) };
    let mut m = master();
    let mut served = served_arm();
    run(&mut m, &mut served, bring_up + 10, |_| false);
    run_with(&mut m, &mut served, 1, corrupt_motor_3);
    run(&mut m, &mut served, 20, |_| false);
    assert_eq!(m.phase(), DamiaoPhase::Operational, "{:?}", m.stop_reason());
    assert_eq!(m.diagnostics().missing_replies, 1);
    run_with(&mut m, &mut served, 2, corrupt_motor_3);
    assert_eq!(m.stop_reason(), Some(DamiaoStop::MissingReply { motor: 2 }));
}

/// With a policy that holds (SS2, a brakeless arm) the master writes the long `TIMEOUT`
/// (`hold_timeout_units`, 60 s) and its operational commands carry a position hold around the
/// measured position (kp > 0, within `KP_MAX`): what a motor whose master is gone keeps executing.
/// With the default policy (SS1): 20 ms and kp 0.
#[test]
fn a_holding_master_leaves_its_motors_a_position_hold_and_a_long_watchdog() {
    use armbus_firmware::runtime::StopPolicy;
    let bring_up = 7 * u64::from(CONFIG_STEPS) + 7;
    for (policy, timeout, holds) in [(None, 400, false), (Some(StopPolicy::brakeless_arm()), 1_200_000, true)] {
        let mut m = master();
        if let Some(p) = policy {
            m.set_stop_policy(p);
        }
        let mut served = served_arm();
        let sent = run(&mut m, &mut served, bring_up + 20, |_| false);
        let writes: Vec<_> = sent
            .iter()
            .flatten()
            .filter(|f| {
                f.raw_id() == u32::from(REQUEST_ID) && f.payload()[2] == 0x55 && f.payload()[3] == Rid::Timeout as u8
            })
            .map(|f| u32::from_le_bytes([f.payload()[4], f.payload()[5], f.payload()[6], f.payload()[7]]))
            .collect();
        assert_eq!(writes, vec![timeout; 7], "{policy:?}");
        assert_eq!(served.motors_mut()[0].0.register(Rid::Timeout as u8), RegisterValue::U32(timeout));
        let last: Vec<_> = mit_of(sent.last().unwrap());
        assert_eq!(last.len(), 7);
        assert_eq!(m.phase(), DamiaoPhase::Operational);
        assert!(last.iter().all(|(_, r)| (r.kp > 0) == holds), "{policy:?}: {last:?}");
        for (id, r) in &last {
            // p_des is where the joint is (Q0), within a code step of the scale.
            let scale = MitScale::of(OPENARM_V10[*id as usize - 1].kind);
            let p: f64 = scale.position.decode(r.position);
            let want = if holds { Q0[*id as usize - 1] } else { 0.0 };
            assert!((p - want).abs() < 1e-3, "motor {id}: p_des {p}, {want}");
        }
    }
}
