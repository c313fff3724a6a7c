//! The Damiao profile's side of `armbus conformance` (`docs/damiao.md`): [`serve_damiao`] puts
//! simulated Damiao motors ([`crate::profiles::damiao::motor::DamiaoMotor`], each turning a free
//! [`Rotor`]) on a transport in real time, so that other software can talk to them
//! (`armbus conformance --profile damiao --bus IFACE --serve SECONDS [--node N]`).
//! [`check_motor`] runs the bench-safe checks of one motor (`--role drive --node N`), on a
//! SocketCAN bus or, in one process, against the served motors on a virtual clock
//! ([`VirtualMotorBus`]). The checks of a master on this profile are not built yet (issue 18).

use std::time::{Duration, Instant};

use armbus_protocol::damiao::feedback::{FeedbackRepr, MotorStatus};
use armbus_protocol::damiao::mit::{MitCommand, MitCommandRepr};
use armbus_protocol::damiao::motor::MitScale;
use armbus_protocol::damiao::register::{
    RegisterOp, RegisterReplyRepr, RegisterRequestRepr, RegisterValue, Rid, CONTROL_MODE_MIT, REQUEST_ID,
    TIMEOUT_UNIT_US,
};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::Motor;
use armbus_protocol::RawFrame;

use super::Check;
use crate::bus::transport::{Transport, TransportError};
use crate::profiles::damiao::motor::{DamiaoMotor, DamiaoOptions};
use crate::sim::drive::train::Rotor;
use crate::Error;

/// The served shaft: 0.01 kg·m² (a small link on the output) and 0.01 N·m·s/rad of friction.
pub const SERVED_INERTIA_KG_M2: f64 = 0.01;
/// Its viscous friction, N·m·s/rad.
pub const SERVED_VISCOUS_NM_S_RAD: f64 = 0.01;

/// The motors and their shafts, sans I/O: frames in ([`ServedMotors::receive`]), time passing
/// ([`ServedMotors::advance`]), frames out.
pub struct ServedMotors {
    motors: Vec<(DamiaoMotor, Rotor)>,
    now_us: u64,
    step_us: u64,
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
        Self {
            motors: motors
                .iter()
                .map(|m| (DamiaoMotor::new(*m, o, 0), Rotor::new(inertia_kg_m2, SERVED_VISCOUS_NM_S_RAD)))
                .collect(),
            now_us: 0,
            step_us,
        }
    }

    /// Most motor ticks one [`ServedMotors::advance`] runs: a machine that cannot keep up (an
    /// emulated CPU) lets the shafts' time run slower than the wall clock instead of answering late.
    pub const MAX_TICKS_PER_ADVANCE: u64 = 20;

    /// Advances every motor and shaft to `now_us`, one motor tick at a time (at most
    /// [`ServedMotors::MAX_TICKS_PER_ADVANCE`]; the rest of the time is skipped).
    pub fn advance(&mut self, now_us: u64) {
        let behind = now_us.saturating_sub(self.now_us);
        let most = self.step_us * Self::MAX_TICKS_PER_ADVANCE;
        if behind > most {
            self.now_us = now_us - most;
        }
        while self.now_us + self.step_us <= now_us {
            self.now_us += self.step_us;
            let dt = self.step_us as f64 * 1e-6;
            for (m, r) in &mut self.motors {
                let tau = m.torque(self.now_us, r.sense);
                r.step(tau, dt);
            }
        }
    }

    /// A frame from the bus at the present time; the answers to `out`.
    pub fn receive(&mut self, f: &RawFrame, out: &mut Vec<RawFrame>) {
        for (m, r) in &mut self.motors {
            m.receive(self.now_us, f, r.sense, out);
        }
    }

    /// The motors and their shafts.
    pub fn motors(&self) -> &[(DamiaoMotor, Rotor)] {
        &self.motors
    }

    /// The motors and their shafts, to change (a test's fault).
    pub fn motors_mut(&mut self) -> &mut [(DamiaoMotor, Rotor)] {
        &mut self.motors
    }
}

/// Serves `motors` on `bus` in real time for `stop` (or until the transport closes).
///
/// # Errors
/// A transport failure.
pub fn serve_damiao<T: Transport>(bus: &mut T, motors: &[Motor], stop: Duration) -> Result<(), TransportError> {
    let start = Instant::now();
    let mut served = ServedMotors::new(motors);
    let mut out = Vec::new();
    while start.elapsed() < stop {
        let got = match bus.recv(Duration::from_micros(200)) {
            Err(TransportError::Closed) => return Ok(()),
            other => other?,
        };
        served.advance(start.elapsed().as_micros() as u64);
        if let Some(f) = got {
            served.receive(&f, &mut out);
        }
        for f in out.drain(..) {
            match bus.send(&f) {
                Err(TransportError::Closed) => return Ok(()),
                other => other?,
            }
        }
    }
    Ok(())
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

/// Transport-level helpers of [`check_motor`]: frames to one motor, its answers by time.
struct MotorTester<'a, T: Transport> {
    bus: &'a mut T,
    motor: Motor,
    deadline: Duration,
}

impl<T: Transport> MotorTester<'_, T> {
    fn send(&mut self, id: u16, payload: &[u8]) -> Result<(), Error> {
        let f = RawFrame::new_standard(id, payload, false, false).ok_or_else(|| Error::run("frame"))?;
        Ok(self.bus.send(&f)?)
    }

    /// The motor's frames (on its reply id) within `window`, each with its time since the send.
    fn collect(&mut self, window: Duration) -> Result<Vec<(Duration, RawFrame)>, Error> {
        let t0 = self.bus.now();
        let mut got = Vec::new();
        loop {
            let left = (t0 + window).saturating_sub(self.bus.now());
            if left.is_zero() {
                return Ok(got);
            }
            if let Some(f) = self.bus.recv(left)? {
                if !f.is_extended() && f.raw_id() == u32::from(self.motor.ids.reply) {
                    got.push((self.bus.now().saturating_sub(t0), f));
                }
            }
        }
    }

    /// The first answer within the deadline (and its latency).
    fn ask(&mut self, id: u16, payload: &[u8]) -> Result<Option<(Duration, RawFrame)>, Error> {
        self.send(id, payload)?;
        let t0 = self.bus.now();
        loop {
            let left = (t0 + self.deadline).saturating_sub(self.bus.now());
            if left.is_zero() {
                return Ok(None);
            }
            match self.bus.recv(left)? {
                Some(f) if !f.is_extended() && f.raw_id() == u32::from(self.motor.ids.reply) => {
                    return Ok(Some((self.bus.now().saturating_sub(t0), f)));
                }
                _ => {}
            }
        }
    }

    fn read(&mut self, rid: u8) -> Result<Option<RegisterValue>, Error> {
        let req = RegisterRequestRepr::read(self.motor.ids.send, rid).emit();
        Ok(self
            .ask(REQUEST_ID, &req)?
            .and_then(|(_, f)| RegisterReplyRepr::parse(self.motor.ids.reply, f.payload()).ok())
            .filter(|r| r.rid == rid && r.op == RegisterOp::Read)
            .map(|r| r.value))
    }

    fn write(&mut self, rid: u8, v: RegisterValue) -> Result<Option<RegisterValue>, Error> {
        let req = RegisterRequestRepr::write(self.motor.ids.send, rid, v).emit();
        Ok(self
            .ask(REQUEST_ID, &req)?
            .and_then(|(_, f)| RegisterReplyRepr::parse(self.motor.ids.reply, f.payload()).ok())
            .filter(|r| r.rid == rid && r.op == RegisterOp::Write)
            .map(|r| r.value))
    }

    fn special(&mut self, c: SpecialCommand) -> Result<Option<FeedbackRepr>, Error> {
        Ok(self
            .ask(self.motor.ids.send, &c.emit())?
            .and_then(|(_, f)| FeedbackRepr::parse(self.motor.ids.reply, f.payload()).ok()))
    }

    fn refresh(&mut self) -> Result<Option<(Duration, FeedbackRepr)>, Error> {
        let req = RegisterRequestRepr { motor: self.motor.ids.send, op: RegisterOp::Refresh, rid: 0, value: None };
        Ok(self
            .ask(REQUEST_ID, &req.emit())?
            .and_then(|(t, f)| Some((t, FeedbackRepr::parse(self.motor.ids.reply, f.payload()).ok()?))))
    }
}

/// The damping of the checker's MIT commands, N·m·s/rad: enough to see the motor hold still, small
/// enough for any motor on a bench.
pub const CHECK_KD_NM_S_RAD: f64 = 0.2;
/// The `TIMEOUT` the watchdog check writes, in 50 µs units (100 ms).
pub const CHECK_TIMEOUT_UNITS: u32 = 2000;

/// The bench-safe checks of one Damiao motor (`armbus conformance --profile damiao --role drive
/// --node N`, `docs/damiao.md` §12): its registers, reply timing, an enable at zero torque with small
/// damping, its `TIMEOUT` watchdog, and a malformed frame ignored. It never commands a torque or a
/// stiffness: the motor only damps (kd 0.2 N·m·s/rad) while enabled. It restores `TIMEOUT`.
///
/// # Errors
/// A transport failure.
pub fn check_motor<T: Transport>(bus: &mut T, motor: Motor, deadline: Duration) -> Result<Vec<Check>, Error> {
    let mut t = MotorTester { bus, motor, deadline };
    let mut out = Vec::new();
    let mut push = |name, section, rule, pass, detail: String| out.push(Check { name, section, rule, pass, detail });
    // A motor left enabled or in a fault by an earlier run starts from disabled.
    t.special(SpecialCommand::Disable)?;
    t.special(SpecialCommand::ClearError)?;
    t.collect(Duration::from_millis(20))?;

    // Registers: ids, MIT mode, the type's scale.
    let r = motor.kind.ranges();
    let want = [
        (Rid::MasterId, RegisterValue::U32(u32::from(motor.ids.reply))),
        (Rid::EscId, RegisterValue::U32(u32::from(motor.ids.send))),
        (Rid::ControlMode, RegisterValue::U32(CONTROL_MODE_MIT)),
        (Rid::PMax, RegisterValue::F32(r.p_max_rad as f32)),
        (Rid::VMax, RegisterValue::F32(r.v_max_rad_s as f32)),
        (Rid::TMax, RegisterValue::F32(r.t_max_nm as f32)),
    ];
    let mut seen = Vec::new();
    let mut ok = true;
    for (rid, v) in want {
        let got = t.read(rid as u8)?;
        ok &= got == Some(v);
        seen.push(format!("{rid:?} {}", got.map_or("no answer".to_string(), |g| format!("{}", g.as_f64()))));
    }
    push(
        "registers",
        "§2, §6",
        "MST_ID and ESC_ID are the ids in use, CTRL_MODE is MIT, PMAX/VMAX/TMAX are the type's ranges (a wrong scale makes a torque command another torque)",
        ok,
        format!("{} ({})", seen.join(", "), motor.kind.name()),
    );

    // Reply timing: 20 refreshes.
    let mut lat = Vec::new();
    for _ in 0..20 {
        if let Some((d, _)) = t.refresh()? {
            lat.push(d.as_secs_f64() * 1e6);
        }
    }
    lat.sort_by(f64::total_cmp);
    let worst = lat.last().copied().unwrap_or(f64::NAN);
    push(
        "reply-timing",
        "§4, §8",
        "every refresh answered by a state reply within the deadline",
        lat.len() == 20,
        format!(
            "{}/20 answered, median {:.0} µs, worst {worst:.0} µs (deadline {} µs)",
            lat.len(),
            lat.get(lat.len() / 2).copied().unwrap_or(f64::NAN),
            deadline.as_micros()
        ),
    );

    // Enable, damping-only MIT commands at 100 Hz for 0.5 s, disable.
    let scale = MitScale::new(r);
    let enabled = t.special(SpecialCommand::Enable)?;
    let mut answered = 0;
    let mut statuses_ok = true;
    let mut worst_torque = 0.0f64;
    for _ in 0..50 {
        let c = MitCommand {
            position_rad: 0.0,
            velocity_rad_s: 0.0,
            kp_nm_rad: 0.0,
            kd_nm_s_rad: CHECK_KD_NM_S_RAD,
            torque_nm: 0.0,
        };
        let bytes =
            MitCommandRepr::encode(&scale, &c).map_err(Error::from)?.0.emit(motor.ids.send).map_err(Error::from)?;
        if let Some((_, f)) = t.ask(motor.ids.send, &bytes)? {
            if let Ok(s) = FeedbackRepr::parse(motor.ids.reply, f.payload()) {
                answered += 1;
                statuses_ok &= s.status() == Some(MotorStatus::Enabled);
                worst_torque = worst_torque.max(s.decode::<f64>(&scale).torque_nm.abs());
            }
        }
        t.collect(Duration::from_millis(10))?;
    }
    let disabled = t.special(SpecialCommand::Disable)?;
    let tol = 2.0 * scale.torque.step() + CHECK_KD_NM_S_RAD * 0.5;
    push(
        "enable-damping-only",
        "§3, §4, §5",
        "enable answered enabled; 50 damping-only MIT commands (kp 0, τ 0, kd 0.2) each answered enabled with a torque near zero; disable answered disabled",
        enabled.and_then(|s| s.status()) == Some(MotorStatus::Enabled)
            && answered == 50
            && statuses_ok
            && worst_torque <= tol
            && disabled.and_then(|s| s.status()) == Some(MotorStatus::Disabled),
        format!(
            "enable → {:?}, {answered}/50 answered, largest |τ| {worst_torque:.4} N·m (allowed {tol:.4}), disable → {:?}",
            enabled.and_then(|s| s.status()),
            disabled.and_then(|s| s.status())
        ),
    );

    // The TIMEOUT watchdog: 100 ms without a command while enabled → communication lost.
    let before = t.read(Rid::Timeout as u8)?;
    let written = t.write(Rid::Timeout as u8, RegisterValue::U32(CHECK_TIMEOUT_UNITS))?;
    t.special(SpecialCommand::Enable)?;
    let quiet = Duration::from_micros(u64::from(CHECK_TIMEOUT_UNITS) * u64::from(TIMEOUT_UNIT_US) * 3);
    t.collect(quiet)?;
    let after = t.refresh()?.and_then(|(_, s)| s.status());
    let cleared = {
        t.special(SpecialCommand::ClearError)?;
        t.collect(Duration::from_millis(20))?;
        t.refresh()?.and_then(|(_, s)| s.status())
    };
    let restored = match before {
        Some(v) => t.write(Rid::Timeout as u8, v)? == Some(v),
        None => false,
    };
    push(
        "timeout-watchdog",
        "§6, §9",
        "TIMEOUT written; enabled and no command for three times it → status communication lost; clear error → disabled; TIMEOUT restored",
        written == Some(RegisterValue::U32(CHECK_TIMEOUT_UNITS))
            && after == Some(MotorStatus::CommunicationLost)
            && cleared == Some(MotorStatus::Disabled)
            && restored,
        format!(
            "TIMEOUT {:?} → {:?}; after {} ms: {after:?}; after clear error: {cleared:?}; restored: {restored}",
            before.map(RegisterValue::as_f64),
            written.map(RegisterValue::as_f64),
            quiet.as_millis()
        ),
    );

    // A malformed frame (7 bytes) on the send id: no answer.
    t.send(motor.ids.send, &[0; 7])?;
    let got = t.collect(deadline.max(Duration::from_millis(20)))?;
    push(
        "malformed-ignored",
        "§3, §7",
        "a 7-byte frame on the send id is not answered (and not taken for a command)",
        got.is_empty(),
        format!("{} frames in answer", got.len()),
    );
    Ok(out)
}

/// The served motors on a virtual clock, for [`check_motor`] in one process (`--bus in-process`):
/// a frame reaches the motors at once, their answers come at once, and time passes only while the
/// checker waits.
pub struct VirtualMotorBus {
    served: ServedMotors,
    now_us: u64,
    pending: std::collections::VecDeque<RawFrame>,
    stats: crate::bus::transport::TransportStats,
}

impl VirtualMotorBus {
    /// `motors` at time 0.
    pub fn new(motors: &[Motor]) -> Self {
        Self { served: ServedMotors::new(motors), now_us: 0, pending: Default::default(), stats: Default::default() }
    }

    /// The motors (to break one for a test).
    pub fn served_mut(&mut self) -> &mut ServedMotors {
        &mut self.served
    }
}

impl Transport for VirtualMotorBus {
    fn send(&mut self, frame: &RawFrame) -> Result<(), TransportError> {
        let mut out = Vec::new();
        self.served.receive(frame, &mut out);
        self.pending.extend(out);
        self.stats.sent += 1;
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, TransportError> {
        if let Some(f) = self.pending.pop_front() {
            self.stats.received += 1;
            return Ok(Some(f));
        }
        self.now_us = self.now_us.saturating_add(u64::try_from(timeout.as_micros()).unwrap_or(u64::MAX));
        self.served.advance(self.now_us);
        Ok(None)
    }

    fn stats(&self) -> crate::bus::transport::TransportStats {
        self.stats
    }

    fn now(&self) -> Duration {
        Duration::from_micros(self.now_us)
    }
}

#[cfg(test)]
mod check_tests {
    use super::*;
    use armbus_protocol::damiao::OPENARM_V10;

    fn failed(c: &[Check]) -> Vec<&'static str> {
        c.iter().filter(|c| !c.pass).map(|c| c.name).collect()
    }

    #[test]
    fn the_served_motor_passes_and_a_wrong_scale_fails_its_rule() {
        let mut bus = VirtualMotorBus::new(&OPENARM_V10);
        let checks = check_motor(&mut bus, OPENARM_V10[2], Duration::from_micros(900)).unwrap();
        assert_eq!(checks.len(), 5);
        assert!(failed(&checks).is_empty(), "{}", super::super::report(&checks));
        // TIMEOUT restored.
        assert_eq!(bus.served_mut().motors()[2].0.register(Rid::Timeout as u8), RegisterValue::U32(0));
        // A motor whose VMAX register is not its type's (the DM4340's older 8 rad/s).
        let mut bus = VirtualMotorBus::new(&OPENARM_V10);
        let w = RegisterRequestRepr::write(3, Rid::VMax as u8, RegisterValue::F32(8.0)).emit();
        bus.send(&RawFrame::new_standard(REQUEST_ID, &w, false, false).unwrap()).unwrap();
        let _ = bus.recv(Duration::from_millis(1));
        let checks = check_motor(&mut bus, OPENARM_V10[2], Duration::from_micros(900)).unwrap();
        assert_eq!(failed(&checks), ["registers"], "{}", super::super::report(&checks));
    }
}
