//! The Damiao motors the conformance suite serves (`docs/damiao.md`): [`ServedMotors`], simulated
//! Damiao motors ([`crate::profiles::damiao::motor::DamiaoMotor`], each turning a free [`Rotor`]) sans
//! I/O, a [`ServedDrive`]; [`serve_damiao`] puts them on a transport in real time, so that other
//! software can talk to them (`armbus conformance --profile damiao --bus IFACE --serve SECONDS
//! [--node N]`), and [`VirtualMotorBus`] on a virtual clock.

use std::time::Duration;

use armbus_protocol::damiao::Motor;
use armbus_protocol::RawFrame;

use crate::bus::transport::{Transport, TransportError};
use crate::conformance::{serve, ServedDrive, Shafts, Step, VirtualBus};
use crate::profiles::damiao::motor::{DamiaoMotor, DamiaoOptions};
use crate::sim::drive::train::Rotor;

/// The served shaft: 0.01 kg·m² (a small link on the output) and 0.01 N·m·s/rad of friction.
pub const SERVED_INERTIA_KG_M2: f64 = 0.01;
/// Its viscous friction, N·m·s/rad.
pub const SERVED_VISCOUS_NM_S_RAD: f64 = 0.01;

/// The motors and their shafts ([`Shafts`]), sans I/O: frames in ([`ServedMotors::receive`]),
/// time passing ([`ServedMotors::advance`]), frames out.
pub struct ServedMotors {
    shafts: Shafts<DamiaoMotor>,
}

impl ServedMotors {
    /// `motors`, powered on at time 0, each on a free shaft.
    pub fn new(motors: &[Motor]) -> Self {
        Self::with_inertia(motors, SERVED_INERTIA_KG_M2)
    }

    /// [`ServedMotors::new`] with shafts of another inertia, kg·m² (a large one holds them still).
    pub fn with_inertia(motors: &[Motor], inertia_kg_m2: f64) -> Self {
        let o = DamiaoOptions::default();
        let step_us = (1e6 / o.loop_hz).max(1.0) as u64;
        let drives = motors
            .iter()
            .map(|m| (DamiaoMotor::new(*m, o, 0), Rotor::new(inertia_kg_m2, SERVED_VISCOUS_NM_S_RAD)))
            .collect();
        Self { shafts: Shafts::new(drives, step_us) }
    }

    /// Most motor ticks one [`ServedMotors::advance`] runs ([`Shafts::MAX_TICKS_PER_ADVANCE`]).
    pub const MAX_TICKS_PER_ADVANCE: u64 = Shafts::<DamiaoMotor>::MAX_TICKS_PER_ADVANCE;

    /// Advances every motor and shaft to `now_us` ([`Shafts::advance`]; the motors send nothing
    /// of their own accord).
    pub fn advance(&mut self, now_us: u64) {
        self.shafts.advance(now_us, &mut Vec::new());
    }

    /// A frame from the bus at the present time; the answers to `out`.
    pub fn receive(&mut self, f: &RawFrame, out: &mut Vec<RawFrame>) {
        self.shafts.receive(f, out);
    }

    /// The motors and their shafts.
    pub fn motors(&self) -> &[(DamiaoMotor, Rotor)] {
        self.shafts.drives()
    }

    /// The motors and their shafts, to change (a test's fault).
    pub fn motors_mut(&mut self) -> &mut [(DamiaoMotor, Rotor)] {
        self.shafts.drives_mut()
    }
}

impl ServedDrive for ServedMotors {
    const STEP: Step = Step::Whole;
    const POLL_BEFORE_WAIT: bool = false;

    fn poll(&mut self, now_us: u64, _out: &mut Vec<(u64, RawFrame)>) {
        self.advance(now_us);
    }

    fn take(&mut self, now_us: u64, f: &RawFrame, out: &mut Vec<(u64, RawFrame)>) {
        let mut answers = Vec::new();
        self.receive(f, &mut answers);
        out.extend(answers.into_iter().map(|a| (now_us, a)));
    }
}

/// Serves `motors` on `bus` in real time for `stop` (or until the transport closes).
///
/// # Errors
/// A transport failure.
pub fn serve_damiao<T: Transport>(bus: &mut T, motors: &[Motor], stop: Duration) -> Result<(), TransportError> {
    serve(bus, stop, |_| ServedMotors::new(motors))
}

/// The served motors on a virtual clock, for [`super::check_motor`] in one process (`--bus
/// in-process`): a frame reaches the motors at once, their answers come at once, and time passes
/// only while the checker waits (to the end of each wait at once).
pub type VirtualMotorBus = VirtualBus<ServedMotors>;

impl VirtualBus<ServedMotors> {
    /// `motors` at time 0.
    pub fn new(motors: &[Motor]) -> Self {
        Self::serving(ServedMotors::new(motors), 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armbus_protocol::damiao::feedback::{FeedbackRepr, MotorStatus};
    use armbus_protocol::damiao::mit::{MitCommand, MitCommandRepr};
    use armbus_protocol::damiao::motor::MitScale;
    use armbus_protocol::damiao::special::SpecialCommand;
    use armbus_protocol::damiao::OPENARM_V10;

    #[test]
    fn the_served_arm_answers_and_turns() {
        let mut s = ServedMotors::new(&OPENARM_V10);
        let mut out = Vec::new();
        for m in OPENARM_V10 {
            s.receive(
                &RawFrame::new_standard(m.ids.send, &SpecialCommand::Enable.emit(), false, false).unwrap(),
                &mut out,
            );
        }
        assert_eq!(out.len(), 8);
        assert!(out.iter().enumerate().all(|(k, f)| f.raw_id() == 0x11 + k as u32));
        // J5 (DM4310) to 0.5 rad with kp 4, kd 0.4, commanded at 1 kHz for 2 s.
        let scale = MitScale::of(OPENARM_V10[4].kind);
        let c =
            MitCommand { position_rad: 0.5f64, velocity_rad_s: 0.0, kp_nm_rad: 4.0, kd_nm_s_rad: 0.4, torque_nm: 0.0 };
        let bytes = MitCommandRepr::encode(&scale, &c).unwrap().0.emit(5).unwrap();
        for k in 0..2000u64 {
            out.clear();
            s.receive(&RawFrame::new_standard(5, &bytes, false, false).unwrap(), &mut out);
            s.advance((k + 1) * 1000);
        }
        let r = FeedbackRepr::parse(0x15, out[0].payload()).unwrap();
        assert_eq!(r.status(), Some(MotorStatus::Enabled));
        let p = r.decode::<f64>(&scale).position_rad;
        assert!((p - 0.5).abs() < 0.01, "{p}");
        // The others stayed where they were.
        assert!(s.motors()[0].1.sense.q_rad.abs() < 1e-9);
    }
}
