//! Controller (the firmware bus master), seven simulated drives and the arm in lockstep on the
//! ideal in-process bus: bring-up, the paper's Simulation 2 through the bus against the direct
//! simulation, the gain check refusing to enable, and the safe stop when a drive goes silent.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::{Phase, RuntimeConfig, StopReason};
use armbus_protocol::node::NodeState;
use armbus_protocol::{BusKind, Layout};
use armbus_sim::formats::faults::FaultSpec;
use armbus_sim::profiles::native::rig::Rig;
use armbus_sim::sim::drive::Latch;
use armbus_sim::sim::faults::FaultInjector;
use armbus_sim::sim::plant::Plant;
use nalgebra::{SVector, Vector3, Vector6};

fn q0() -> SVector<f64, 7> {
    SVector::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0])
}

fn model() -> Model<f64, 7> {
    let mut m = Model::<f64, 7>::r2();
    m.gravity_m_s2 = Vector3::zeros();
    m
}

fn force_at(step_s: f64) -> impl Fn(f64) -> Vector6<f64> {
    move |t| if t >= step_s - 1e-12 { Vector6::new(0.0, 0.0, 20.0, 0.0, 0.0, 0.0) } else { Vector6::zeros() }
}

fn rig(law: Law<f64, 7>, gains: Gains<f64, 7>, period_us: u32, delay: u8, latch: Latch) -> Rig<7> {
    let ctl = Controller::new(model(), law, gains);
    let reference = Reference::hold(ctl.model(), &mut Data::default(), &q0());
    let config = RuntimeConfig { period_us, command_delay_periods: delay, ..Default::default() };
    Rig::new(Layout::r2(BusKind::Fd { brs: true }), ctl, reference, config, q0(), latch).unwrap()
}

#[test]
fn bring_up_reaches_operational() {
    let mut r = rig(Law::Gauss, Gains::paper_sim2(), 100, 0, Latch::EndOfPeriod);
    let mut cycles_to_op = None;
    for k in 0..400 {
        r.step().unwrap();
        if cycles_to_op.is_none() && r.master.phase() == Phase::Operational {
            cycles_to_op = Some(k);
        }
    }
    let k = cycles_to_op.expect("operational");
    eprintln!("operational after {k} periods (7 drives: protocol version checked, 10 parameters written and read back, damping_max read)");
    assert!(r.sim.drives.iter().all(|d| d.state() == NodeState::Operational));
    let d = r.master.diagnostics();
    assert_eq!((d.missing_replies, d.stale_replies, d.malformed_frames, d.law_errors), (0, 0, 0, 0));
    // Every cycle after the enable carries the law's torques.
    assert!(d.commanded_cycles + 2 >= 400 - k as u64, "{} commanded after {k}", d.commanded_cycles);
    assert!(k < 200, "bring-up took {k} periods");
    // At rest at the reference: the arm has hardly moved (the bus quantises positions to 2⁻¹⁶ rad).
    assert!((r.sim.plant.q_rad - q0()).amax() < 1e-4, "{:?}", r.sim.plant.q_rad - q0());
}

/// The paper's Sim 2 at 10 kHz through the bus (every torque, position and speed quantised by the
/// protocol) against the direct simulation of the same law.
#[test]
fn paper_sim2_through_the_bus_matches_the_direct_loop() {
    for law in [Law::Gauss, Law::MinAcceleration] {
        let mut r = rig(law, Gains::paper_sim2(), 100, 0, Latch::EndOfPeriod);
        let mut t_op = None;
        while t_op.is_none() {
            r.step().unwrap();
            assert!(r.t_us() < 100_000, "stuck in {:?} ({:?})", r.master.phase(), r.master.stop_reason());
            if !r.braked() {
                t_op = Some(r.t_us() as f64 * 1e-6);
            }
        }
        let _ = t_op;
        // Forces are in scenario time: 0 is the first operational period (already simulated).
        let f = force_at(0.3);
        r.sim.wrench = Box::new(force_at(0.3));
        // The direct loop, started from the same state at the same time.
        let ctl = Controller::new(model(), law, Gains::paper_sim2());
        let reference = Reference::hold(ctl.model(), &mut Data::default(), &q0());
        let mut p = Plant::new(*ctl.model(), q0());
        let mut data = Data::default();
        let mut max_dz: f64 = 0.0;
        let mut max_dq3: f64 = 0.0;
        for k in 0..10_000 {
            r.step().unwrap();
            let t = (k + 1) as f64 * 1e-4;
            let cmd = ctl.step(&mut data, &Measured::state(p.q_rad, p.qd_rad_s), &reference).unwrap();
            p.t_s = t;
            p.advance_held(1e-4, &cmd.torque_nm, &f).unwrap();
            let (a, _) = r.sim.plant.tip();
            let (b, _) = p.tip();
            max_dz = max_dz.max((a - b).norm());
            max_dq3 = max_dq3.max((r.sim.plant.q_rad[2] - p.q_rad[2]).abs());
        }
        let (tip, _) = r.sim.plant.tip();
        eprintln!(
            "{law:?} via the bus: tip z {:.5} m at 1 s; vs direct: tip {max_dz:.2e} m, q3 {max_dq3:.2e} rad",
            tip.z
        );
        assert!(tip.z > 0.05, "the force moved the tip: {tip:?}");
        assert!(max_dz < 2e-4, "{law:?}: {max_dz}");
        assert!(max_dq3 < 1e-3, "{law:?}: {max_dq3}");
        assert_eq!(r.master.phase(), Phase::Operational);
    }
}

#[test]
fn gains_that_fail_the_check_are_not_enabled() {
    // The paper's gains with the real bus's one-period delay: refused before any torque.
    let mut r = rig(Law::Gauss, Gains::paper_sim2(), 1000, 1, Latch::OnSync);
    for _ in 0..200 {
        r.step().unwrap();
    }
    assert_eq!(r.master.phase(), Phase::SafeStop);
    assert_eq!(r.master.stop_reason(), Some(StopReason::GainCheck));
    assert!(r.sim.drives.iter().all(|d| d.state() == NodeState::SafeState), "go_safe sent");
    assert_eq!(r.master.diagnostics().commanded_cycles, 0);
}

#[test]
fn a_silent_drive_stops_the_arm_within_two_cycles() {
    // Gains stable at 1 kHz with the delay (the gain check passes).
    let gains = Gains::<f64, 7>::isotropic(50.0, 0.2, 0.05);
    let mut r = rig(Law::Gauss, gains, 1000, 1, Latch::OnSync);
    while r.master.phase() != Phase::Operational {
        r.step().unwrap();
        assert!(r.t_us() < 1_000_000, "stuck in {:?} ({:?})", r.master.phase(), r.master.stop_reason());
    }
    for _ in 0..20 {
        r.step().unwrap();
    }
    // Drive 4 goes silent from now on (fault injection on the bus).
    let now_s = (r.t_us() - r.sim.t0_us.unwrap()) as f64 * 1e-6;
    r.bus.faults = FaultInjector::new(&[FaultSpec { node: Some(4), t_s: now_s, ..FaultSpec::new("silent") }], 7);
    let mut cycles = 0;
    while r.master.phase() == Phase::Operational {
        r.step().unwrap();
        cycles += 1;
        assert!(cycles < 10);
    }
    assert_eq!(r.master.stop_reason(), Some(StopReason::MissingReply { node: 4 }));
    assert!(cycles <= 2, "detected after {cycles} cycles");
    assert_eq!(r.master.diagnostics().held_states, 1, "held for hold_cycles = 1");
}

/// Pin test doubles for the board's safety I/O: a shared level, and a switch to make the pin fail.
mod pins {
    use std::cell::Cell;
    use std::rc::Rc;

    #[derive(Debug)]
    pub struct PinError;
    impl embedded_hal::digital::Error for PinError {
        fn kind(&self) -> embedded_hal::digital::ErrorKind {
            embedded_hal::digital::ErrorKind::Other
        }
    }

    /// A pin whose level (and failure) the test holds.
    #[derive(Debug, Clone, Default)]
    pub struct Pin {
        pub high: Rc<Cell<bool>>,
        pub broken: Rc<Cell<bool>>,
    }
    impl embedded_hal::digital::ErrorType for Pin {
        type Error = PinError;
    }
    impl Pin {
        /// Drives the level (a broken pin still moves, and reports the error).
        fn drive(&mut self, high: bool) -> Result<(), PinError> {
            self.high.set(high);
            if self.broken.get() {
                Err(PinError)
            } else {
                Ok(())
            }
        }
    }
    impl embedded_hal::digital::OutputPin for Pin {
        fn set_low(&mut self) -> Result<(), PinError> {
            self.drive(false)
        }
        fn set_high(&mut self) -> Result<(), PinError> {
            self.drive(true)
        }
    }
    impl embedded_hal::digital::InputPin for Pin {
        fn is_high(&mut self) -> Result<bool, PinError> {
            if self.broken.get() {
                Err(PinError)
            } else {
                Ok(self.high.get())
            }
        }
        fn is_low(&mut self) -> Result<bool, PinError> {
            self.is_high().map(|h| !h)
        }
    }
}

fn safety_rig() -> (Rig<7>, armbus_firmware::runtime::SafetyIo<pins::Pin, pins::Pin>, pins::Pin, pins::Pin) {
    use armbus_firmware::runtime::{ActiveLevel, SafetyIo};
    let mut r = rig(Law::Gauss, Gains::paper_sim1(), 100, 0, Latch::EndOfPeriod);
    r.bus.log = Some(Vec::new());
    let (brake, estop) = (pins::Pin::default(), pins::Pin::default());
    // A normally-closed stop button: high while not pressed (active low); the brake line high =
    // engaged.
    estop.high.set(true);
    let io = SafetyIo::new(Some((brake.clone(), ActiveLevel::High)), Some((estop.clone(), ActiveLevel::Low)));
    (r, io, brake, estop)
}

#[test]
fn the_safety_io_holds_the_brake_until_operational_and_an_estop_input_stops_everything() {
    let (mut r, mut io, brake, estop) = safety_rig();
    assert!(brake.high.get(), "engaged from the start");
    while r.master.phase() != Phase::Operational {
        io.poll(&mut r.master);
        assert!(brake.high.get(), "engaged during bring-up ({:?})", r.master.phase());
        r.step().unwrap();
        assert!(r.t_us() < 1_000_000, "no bring-up");
    }
    for _ in 0..50 {
        io.poll(&mut r.master);
        r.step().unwrap();
    }
    assert!(!brake.high.get(), "released in operation");
    assert_eq!(r.master.phase(), Phase::Operational);
    // The button is pressed: the emergency stop frame from the master, every drive in safe state,
    // the brake engaged, and it stays engaged after the button is released.
    estop.high.set(false);
    let pressed_at = r.t_us();
    io.poll(&mut r.master);
    assert_eq!(r.master.stop_reason(), Some(StopReason::EmergencyStopInput));
    assert!(brake.high.get());
    for _ in 0..20 {
        r.step().unwrap();
        estop.high.set(true);
        io.poll(&mut r.master);
        assert!(brake.high.get(), "stays engaged");
    }
    let estop_frames =
        r.bus.log.as_ref().unwrap().iter().filter(|(t, f)| *t >= pressed_at && f.raw_id() == 0x000).count();
    assert_eq!(estop_frames, 1, "one emergency stop frame on the bus");
    assert!(r.sim.drives.iter().all(|d| d.state() == NodeState::SafeState));
}

#[test]
fn a_stop_without_the_button_and_a_broken_pin_engage_the_brake_too() {
    // The bus loses a drive: the master's own safe stop engages the brake.
    let (mut r, mut io, brake, _estop) = safety_rig();
    while r.master.phase() != Phase::Operational {
        io.poll(&mut r.master);
        r.step().unwrap();
        assert!(r.t_us() < 1_000_000, "no bring-up");
    }
    io.poll(&mut r.master);
    assert!(!brake.high.get());
    r.bus.faults = FaultInjector::new(&[FaultSpec { node: Some(4), ..FaultSpec::new("silent") }], 7);
    for _ in 0..10 {
        r.step().unwrap();
        io.poll(&mut r.master);
    }
    assert!(matches!(r.master.stop_reason(), Some(StopReason::MissingReply { .. })), "{:?}", r.master.stop_reason());
    assert!(brake.high.get());
    // An input that cannot be read is a pressed button.
    let (mut r, mut io, brake, estop) = safety_rig();
    while r.master.phase() != Phase::Operational {
        io.poll(&mut r.master);
        r.step().unwrap();
        assert!(r.t_us() < 1_000_000, "no bring-up");
    }
    estop.broken.set(true);
    let s = io.poll(&mut r.master);
    assert!(s.estop_pressed && s.pin_errors == 1 && s.engaged);
    assert_eq!(r.master.stop_reason(), Some(StopReason::EmergencyStopInput));
    assert!(brake.high.get());
}

#[test]
fn safe_damping_is_sized_from_the_joint_inertia_and_written_to_every_drive() {
    use armbus_firmware::dynamics::crba;
    use armbus_firmware::kinematics::forward_kinematics;
    use armbus_protocol::params::{ParamId, ParamValue};
    let mut r = rig(Law::Gauss, Gains::paper_sim2(), 100, 0, Latch::EndOfPeriod);
    let d = r.master.safe_damping();
    let mut data = Data::default();
    forward_kinematics(&model(), &mut data, &q0());
    let m = crba(&model(), &data);
    for (j, dj) in d.iter().enumerate() {
        let want = (m[(j, j)] / 0.010 * 64.0).round() / 64.0;
        assert!((f64::from(*dj) - want).abs() < 1e-9, "joint {}: {dj} vs M_jj / 10 ms = {want}", j + 1);
    }
    eprintln!("safe damping at the start pose, N·m·s/rad: {d:?}");
    // Shoulder far above the wrist, and the wrist not below the grid.
    assert!(d[0] > 10.0 * d[6] && d[6] >= 1.0 / 64.0, "{d:?}");
    while r.master.phase() != Phase::Operational {
        r.step().unwrap();
        assert!(r.t_us() < 1_000_000);
    }
    for (drive, dj) in r.sim.drives.iter().zip(d) {
        assert_eq!(drive.params().get(ParamId::SafeDamping), ParamValue::F32(dj));
    }
}
