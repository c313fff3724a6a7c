//! A simulated Damiao motor in MIT mode (`docs/damiao.md`): frames in, state replies and a joint
//! torque out, as [`crate::profiles::native::drive::SimDrive`] is for armbus' own protocol.
//!
//! What it does, as the real motor does it (what is the simulation's own choice is said so):
//!
//! * MIT commands on its send id: `τ = kp (p_des − p) + kd (v_des − v) + τ_ff`, evaluated at its
//!   loop rate ([`DamiaoOptions::loop_hz`]) on its own sense of the joint and held between ticks,
//!   clamped at ±`T_MAX`; zero while disabled or in a fault. Every MIT command is answered by a
//!   state reply (the simulation answers a disabled motor's too, with status disabled).
//! * Special frames: enable, disable, set zero (the present position becomes 0), clear error; enable
//!   and disable are answered by a state reply.
//! * Registers on `0x7FF`: read and write (the answer on the reply id), save (to its "flash", kept
//!   over [`DamiaoMotor::power_cycle`]), refresh (a state reply). A write to `PMAX`/`VMAX`/`TMAX`
//!   changes the scale it encodes and decodes with; a write to a read-only register (versions,
//!   serial number) is answered with the unchanged value.
//! * Faults: communication lost when enabled and no command came within `TIMEOUT` (register 9,
//!   50 µs units, 0: none); MOS over-temperature when its temperature model reaches `OT_Value`
//!   (register 2); overload after `OVERLOAD_S` at ±`T_MAX`. A fault removes the torque until clear
//!   error (then disabled).
//! * The temperatures: a first-order model of each, `T' = (T_ambient + k τ² − T) / τ_thermal` (the
//!   simulation's own, for the anomaly rules).

use armbus_protocol::damiao::feedback::{Feedback, FeedbackRepr, MotorStatus};
use armbus_protocol::damiao::message::{DamiaoMessage, Expect};
use armbus_protocol::damiao::mit::MitCommand;
use armbus_protocol::damiao::motor::{MitRanges, MitScale};
use armbus_protocol::damiao::register::{
    RegisterOp, RegisterReplyRepr, RegisterRequestRepr, RegisterValue, Rid, CONTROL_MODE_MIT, TIMEOUT_UNIT_US,
};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::Motor;
use armbus_protocol::RawFrame;

use crate::sim::drive::JointSense;

/// How long a motor may sit at ±`T_MAX` before it reports overload, s (the simulation's choice).
pub const OVERLOAD_S: f64 = 1.0;

/// Settings of a simulated motor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DamiaoOptions {
    /// Rate of its MIT loop, Hz.
    pub loop_hz: f64,
    /// Ambient temperature, °C.
    pub ambient_c: f64,
    /// Temperature rise per N·m² at steady state (MOS, rotor), °C/(N·m)².
    pub heating_c_per_nm2: (f64, f64),
    /// Thermal time constants (MOS, rotor), s.
    pub thermal_s: (f64, f64),
    /// Answer in CAN FD frames with the bit-rate switch (a motor on the OpenArm bus); off: classic.
    pub fd_brs: bool,
}

impl Default for DamiaoOptions {
    fn default() -> Self {
        Self {
            loop_hz: 10_000.0,
            ambient_c: 30.0,
            heating_c_per_nm2: (0.05, 0.08),
            thermal_s: (20.0, 120.0),
            fd_brs: false,
        }
    }
}

/// Number of register slots (RIDs 0..=81).
const REGISTERS: usize = 82;

/// The motor's registers, as their 4-byte values.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Registers([[u8; 4]; REGISTERS]);

impl Registers {
    fn defaults(m: &Motor) -> Self {
        let mut r = Self([[0; 4]; REGISTERS]);
        let ranges = m.kind.ranges();
        let f = |x: f64| RegisterValue::F32(x as f32);
        let u = RegisterValue::U32;
        for (rid, v) in [
            (Rid::UnderVoltage, f(10.0)),
            (Rid::TorqueConstant, f(0.1)),
            (Rid::OverTemperature, f(100.0)),
            (Rid::OverCurrent, f(0.98)),
            (Rid::MasterId, u(u32::from(m.ids.reply))),
            (Rid::EscId, u(u32::from(m.ids.send))),
            (Rid::Timeout, u(0)),
            (Rid::ControlMode, u(CONTROL_MODE_MIT)),
            (Rid::HardwareVersion, u(1)),
            (Rid::SoftwareVersion, u(0x5A)),
            (Rid::SerialNumber, u(0x00A2_0000 | u32::from(m.ids.send))),
            (Rid::PolePairs, u(14)),
            (Rid::GearRatio, f(10.0)),
            (Rid::PMax, f(ranges.p_max_rad)),
            (Rid::VMax, f(ranges.v_max_rad_s)),
            (Rid::TMax, f(ranges.t_max_nm)),
            (Rid::CanBitrate, u(4)),
            (Rid::SubVersion, u(1)),
        ] {
            r.set(rid as u8, v);
        }
        r
    }

    fn get(&self, rid: u8) -> RegisterValue {
        RegisterValue::from_bytes(rid, self.0.get(usize::from(rid)).copied().unwrap_or([0; 4]))
    }

    fn set(&mut self, rid: u8, v: RegisterValue) {
        if let Some(slot) = self.0.get_mut(usize::from(rid)) {
            *slot = v.to_bytes();
        }
    }

    fn f64_of(&self, rid: Rid) -> f64 {
        self.get(rid as u8).as_f64()
    }
}

/// Whether register `rid` is read-only (versions, serial number, pole pairs).
const fn read_only(rid: u8) -> bool {
    matches!(rid, 13..=16)
}

/// One simulated Damiao motor.
#[derive(Debug, Clone)]
pub struct DamiaoMotor {
    motor: Motor,
    options: DamiaoOptions,
    registers: Registers,
    flash: Registers,
    status: MotorStatus,
    command: MitCommand<f64>,
    last_command_us: Option<u64>,
    /// Added to the joint's angle to give the motor's position (set zero changes it).
    offset_rad: f64,
    torque_nm: f64,
    next_tick_us: u64,
    temperatures_c: (f64, f64),
    saturated_s: f64,
    last_us: u64,
}

impl DamiaoMotor {
    /// Motor `motor`, powered on at `now_us` (disabled, its registers from its "flash").
    pub fn new(motor: Motor, options: DamiaoOptions, now_us: u64) -> Self {
        let registers = Registers::defaults(&motor);
        Self {
            motor,
            options,
            registers,
            flash: registers,
            status: MotorStatus::Disabled,
            command: MitCommand {
                position_rad: 0.0,
                velocity_rad_s: 0.0,
                kp_nm_rad: 0.0,
                kd_nm_s_rad: 0.0,
                torque_nm: 0.0,
            },
            last_command_us: None,
            offset_rad: 0.0,
            torque_nm: 0.0,
            next_tick_us: now_us,
            temperatures_c: (options.ambient_c, options.ambient_c),
            saturated_s: 0.0,
            last_us: now_us,
        }
    }

    /// Off and on again: the saved registers come back, the rest is as at power-on.
    pub fn power_cycle(&mut self, now_us: u64) {
        let flash = self.flash;
        *self = Self::new(self.motor, self.options, now_us);
        self.registers = flash;
        self.flash = flash;
    }

    /// The motor's identifiers and type.
    pub fn motor(&self) -> Motor {
        self.motor
    }

    /// Its status.
    pub fn status(&self) -> MotorStatus {
        self.status
    }

    /// The scale it encodes and decodes with: its `PMAX`, `VMAX`, `TMAX` registers.
    pub fn scale(&self) -> MitScale {
        let r = &self.registers;
        MitScale::new(MitRanges {
            p_max_rad: r.f64_of(Rid::PMax),
            v_max_rad_s: r.f64_of(Rid::VMax),
            t_max_nm: r.f64_of(Rid::TMax),
            ..self.motor.kind.ranges()
        })
    }

    /// The value of register `rid`.
    pub fn register(&self, rid: u8) -> RegisterValue {
        self.registers.get(rid)
    }

    /// The last MIT command it took.
    pub fn command(&self) -> MitCommand<f64> {
        self.command
    }

    /// The torque it holds on the joint now, N·m.
    pub fn held_torque_nm(&self) -> f64 {
        self.torque_nm
    }

    /// Its temperatures (MOS, rotor), °C.
    pub fn temperatures_c(&self) -> (f64, f64) {
        self.temperatures_c
    }

    fn driving(&self) -> bool {
        self.status == MotorStatus::Enabled
    }

    fn fault(&mut self, status: MotorStatus) {
        self.status = status;
        self.torque_nm = 0.0;
    }

    /// The state reply for `sense`.
    fn reply(&self, sense: JointSense) -> Option<RawFrame> {
        let state = Feedback {
            position_rad: sense.q_rad + self.offset_rad,
            velocity_rad_s: sense.qd_rad_s,
            torque_nm: self.torque_nm,
        };
        let t = |x: f64| x.clamp(0.0, 255.0) as u8;
        let temps = (t(self.temperatures_c.0), t(self.temperatures_c.1));
        let repr = FeedbackRepr::encode(&self.scale(), self.status, self.motor.ids.send, &state, temps).ok()?;
        RawFrame::new_standard(self.motor.ids.reply, &repr.emit(), self.options.fd_brs, self.options.fd_brs)
    }

    fn register_reply(&self, op: RegisterOp, rid: u8) -> Option<RawFrame> {
        let r = RegisterReplyRepr { motor: self.motor.ids.send, op, rid, value: self.registers.get(rid) };
        RawFrame::new_standard(self.motor.ids.reply, &r.emit(), self.options.fd_brs, self.options.fd_brs)
    }

    /// A frame from the bus at `now_us`, the joint as the motor senses it then; what it answers goes
    /// to `out`. Frames for other motors, and frames it cannot parse, are ignored (as the motor
    /// does: it has no error frame of its own).
    pub fn receive(&mut self, now_us: u64, f: &RawFrame, sense: JointSense, out: &mut Vec<RawFrame>) {
        if f.is_extended() {
            return;
        }
        let ids = [self.motor.ids];
        let Ok(m) = DamiaoMessage::parse(&ids, f.raw_id() as u16, f.payload(), Expect::Feedback) else { return };
        match m {
            DamiaoMessage::Mit { repr, .. } => {
                if self.registers.get(Rid::ControlMode as u8) != RegisterValue::U32(CONTROL_MODE_MIT) {
                    return;
                }
                self.last_command_us = Some(now_us);
                if self.driving() {
                    self.command = repr.decode(&self.scale());
                }
                out.extend(self.reply(sense));
            }
            DamiaoMessage::Special { command, .. } => match command {
                SpecialCommand::Enable => {
                    if !self.status.is_fault() {
                        self.status = MotorStatus::Enabled;
                        self.last_command_us = Some(now_us);
                        // A fresh enable starts from no command (the real motor's last command is
                        // not documented; zero torque is the safe reading).
                        self.command = MitCommand { torque_nm: 0.0, kp_nm_rad: 0.0, kd_nm_s_rad: 0.0, ..self.command };
                    }
                    out.extend(self.reply(sense));
                }
                SpecialCommand::Disable => {
                    if !self.status.is_fault() {
                        self.status = MotorStatus::Disabled;
                    }
                    self.torque_nm = 0.0;
                    out.extend(self.reply(sense));
                }
                SpecialCommand::SetZero => self.offset_rad = -sense.q_rad,
                SpecialCommand::ClearError => {
                    if self.status.is_fault() {
                        self.status = MotorStatus::Disabled;
                        self.saturated_s = 0.0;
                    }
                }
            },
            DamiaoMessage::RegisterRequest(r) if r.motor == self.motor.ids.send => self.register_request(r, sense, out),
            _ => {}
        }
    }

    fn register_request(&mut self, r: RegisterRequestRepr, sense: JointSense, out: &mut Vec<RawFrame>) {
        match r.op {
            RegisterOp::Read => out.extend(self.register_reply(RegisterOp::Read, r.rid)),
            RegisterOp::Write => {
                if let (Some(v), false) = (r.value, read_only(r.rid)) {
                    let ok = match v {
                        RegisterValue::F32(x) => x.is_finite(),
                        RegisterValue::U32(_) => true,
                    };
                    // A scale register must stay a positive range.
                    let scale = matches!(r.rid, 21..=23);
                    if ok && (!scale || v.as_f64() > 0.0) {
                        self.registers.set(r.rid, v);
                    }
                }
                out.extend(self.register_reply(RegisterOp::Write, r.rid));
            }
            RegisterOp::Save => {
                if !self.driving() {
                    self.flash = self.registers;
                }
            }
            RegisterOp::Refresh => out.extend(self.reply(sense)),
        }
    }

    /// The torque on the joint at `now_us` (held between the motor's ticks), with its watchdog and
    /// fault models advanced to then.
    pub fn torque(&mut self, now_us: u64, sense: JointSense) -> f64 {
        let dt = now_us.saturating_sub(self.last_us) as f64 * 1e-6;
        self.last_us = self.last_us.max(now_us);
        self.watch(now_us);
        if now_us >= self.next_tick_us {
            let period_us = (1e6 / self.options.loop_hz.max(1.0)).max(1.0) as u64;
            self.next_tick_us = now_us - (now_us - self.next_tick_us) % period_us + period_us;
            let c = self.command;
            let p = sense.q_rad + self.offset_rad;
            let t_max = self.registers.f64_of(Rid::TMax);
            self.torque_nm = if self.driving() {
                (c.kp_nm_rad * (c.position_rad - p) + c.kd_nm_s_rad * (c.velocity_rad_s - sense.qd_rad_s) + c.torque_nm)
                    .clamp(-t_max, t_max)
            } else {
                0.0
            };
            if !self.torque_nm.is_finite() {
                self.torque_nm = 0.0;
            }
        }
        self.heat(dt);
        self.torque_nm
    }

    /// The watchdog: enabled and no command within `TIMEOUT` → communication lost.
    fn watch(&mut self, now_us: u64) {
        let RegisterValue::U32(units) = self.registers.get(Rid::Timeout as u8) else { return };
        if units == 0 || !self.driving() {
            return;
        }
        let limit_us = u64::from(units) * u64::from(TIMEOUT_UNIT_US);
        if self.last_command_us.is_some_and(|t| now_us.saturating_sub(t) >= limit_us) {
            self.fault(MotorStatus::CommunicationLost);
        }
    }

    fn heat(&mut self, dt: f64) {
        if dt <= 0.0 || dt.is_nan() {
            return;
        }
        let o = self.options;
        let t2 = self.torque_nm * self.torque_nm;
        let step = |t: f64, k: f64, tau: f64| t + (o.ambient_c + k * t2 - t) * (dt / tau).min(1.0);
        self.temperatures_c = (
            step(self.temperatures_c.0, o.heating_c_per_nm2.0, o.thermal_s.0),
            step(self.temperatures_c.1, o.heating_c_per_nm2.1, o.thermal_s.1),
        );
        if self.driving() && self.temperatures_c.0 >= self.registers.f64_of(Rid::OverTemperature) {
            self.fault(MotorStatus::MosOverTemperature);
        }
        let t_max = self.registers.f64_of(Rid::TMax);
        if self.driving() && self.torque_nm.abs() >= t_max {
            self.saturated_s += dt;
            if self.saturated_s >= OVERLOAD_S {
                self.fault(MotorStatus::Overload);
            }
        } else {
            self.saturated_s = 0.0;
        }
    }

    /// Sets the temperatures (a test's or a fault injection's).
    pub fn set_temperatures_c(&mut self, mos: f64, rotor: f64) {
        self.temperatures_c = (mos, rotor);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::drive::train::Rotor;
    use armbus_protocol::damiao::mit::MitCommandRepr;
    use armbus_protocol::damiao::OPENARM_V10;

    const STILL: JointSense = JointSense { q_rad: 0.25, qd_rad_s: 0.0 };

    fn frame(id: u16, b: &[u8]) -> RawFrame {
        RawFrame::new_standard(id, b, false, false).unwrap()
    }

    fn mit(m: &DamiaoMotor, c: MitCommand<f64>) -> RawFrame {
        let (r, _) = MitCommandRepr::encode(&m.scale(), &c).unwrap();
        frame(m.motor().ids.send, &r.emit(m.motor().ids.send).unwrap())
    }

    fn state(out: &[RawFrame]) -> FeedbackRepr {
        FeedbackRepr::parse(0, out.last().unwrap().payload()).unwrap()
    }

    #[test]
    fn enable_command_reply_and_the_mit_law() {
        let mut m = DamiaoMotor::new(OPENARM_V10[4], DamiaoOptions::default(), 0);
        let mut out = Vec::new();
        let c =
            MitCommand { position_rad: 0.5, velocity_rad_s: 0.0, kp_nm_rad: 10.0, kd_nm_s_rad: 1.0, torque_nm: 0.5 };
        // Disabled: answered, no torque.
        m.receive(0, &mit(&m, c), STILL, &mut out);
        assert_eq!(state(&out).status(), Some(MotorStatus::Disabled));
        assert_eq!(m.torque(100, STILL), 0.0);
        m.receive(200, &frame(5, &SpecialCommand::Enable.emit()), STILL, &mut out);
        assert_eq!(out.last().unwrap().raw_id(), 0x15);
        assert_eq!(state(&out).status(), Some(MotorStatus::Enabled));
        m.receive(300, &mit(&m, c), STILL, &mut out);
        // τ = 10 (0.5 − 0.25) + 1 (0 − 0) + 0.5 = 3, with the values the codes carry: kp 81 codes
        // = 9.89 N·m/rad, v_des −0.0073 rad/s, τ_ff 0.4957 N·m (each truncated).
        let law = |c: MitCommand<f64>, s: JointSense| {
            c.kp_nm_rad * (c.position_rad - s.q_rad) + c.kd_nm_s_rad * (c.velocity_rad_s - s.qd_rad_s) + c.torque_nm
        };
        let tau = m.torque(400, STILL);
        assert_eq!(tau, law(m.command(), STILL));
        assert!((tau - 3.0).abs() < 0.05, "{tau}");
        // Held between ticks (10 kHz: next tick at 500 µs), re-evaluated at it.
        let moved = JointSense { q_rad: 0.35, qd_rad_s: 0.0 };
        assert_eq!(m.torque(450, moved), tau);
        assert_eq!(m.torque(500, moved), law(m.command(), moved));
        // The reply carries the torque and the position in codes.
        m.receive(
            600,
            &frame(0x7FF, &RegisterRequestRepr { motor: 5, op: RegisterOp::Refresh, rid: 0, value: None }.emit()),
            moved,
            &mut out,
        );
        let v = state(&out).decode::<f64>(&m.scale());
        assert!((v.position_rad - 0.35).abs() < 1e-3 && (v.torque_nm - law(m.command(), moved)).abs() < 0.005, "{v:?}");
    }

    #[test]
    fn registers_scale_flash_and_the_watchdog() {
        let mut m = DamiaoMotor::new(OPENARM_V10[2], DamiaoOptions::default(), 0);
        let mut out = Vec::new();
        let req = |r: RegisterRequestRepr| frame(0x7FF, &r.emit());
        m.receive(0, &req(RegisterRequestRepr::read(3, Rid::VMax as u8)), STILL, &mut out);
        let r = RegisterReplyRepr::parse(0x13, out.last().unwrap().payload()).unwrap();
        assert_eq!(r.value, RegisterValue::F32(10.0));
        // Another motor's request is not answered.
        let n = out.len();
        m.receive(0, &req(RegisterRequestRepr::read(4, Rid::VMax as u8)), STILL, &mut out);
        assert_eq!(out.len(), n);
        // Read-only registers stay; a scale register changes the encoding.
        m.receive(0, &req(RegisterRequestRepr::write(3, 15, RegisterValue::U32(7))), STILL, &mut out);
        assert_ne!(m.register(15), RegisterValue::U32(7));
        m.receive(0, &req(RegisterRequestRepr::write(3, Rid::VMax as u8, RegisterValue::F32(8.0))), STILL, &mut out);
        assert_eq!(m.scale().velocity.max, 8.0);
        m.receive(
            0,
            &req(RegisterRequestRepr::write(3, Rid::VMax as u8, RegisterValue::F32(f32::NAN))),
            STILL,
            &mut out,
        );
        assert_eq!(m.scale().velocity.max, 8.0);
        // Saved registers survive a power cycle; unsaved ones do not.
        m.receive(
            0,
            &req(RegisterRequestRepr { motor: 3, op: RegisterOp::Save, rid: 0, value: None }),
            STILL,
            &mut out,
        );
        m.receive(0, &req(RegisterRequestRepr::write(3, Rid::Timeout as u8, RegisterValue::U32(20))), STILL, &mut out);
        m.power_cycle(0);
        assert_eq!(m.scale().velocity.max, 8.0);
        assert_eq!(m.register(Rid::Timeout as u8), RegisterValue::U32(0));
        // The watchdog: 20 units = 1 ms without a command while enabled → communication lost.
        m.receive(0, &req(RegisterRequestRepr::write(3, Rid::Timeout as u8, RegisterValue::U32(20))), STILL, &mut out);
        m.receive(1000, &frame(3, &SpecialCommand::Enable.emit()), STILL, &mut out);
        m.torque(1900, STILL);
        assert_eq!(m.status(), MotorStatus::Enabled);
        m.torque(2000, STILL);
        assert_eq!(m.status(), MotorStatus::CommunicationLost);
        // Enable does not clear a fault; clear error does.
        m.receive(2100, &frame(3, &SpecialCommand::Enable.emit()), STILL, &mut out);
        assert_eq!(state(&out).status(), Some(MotorStatus::CommunicationLost));
        m.receive(2200, &frame(3, &SpecialCommand::ClearError.emit()), STILL, &mut out);
        assert_eq!(m.status(), MotorStatus::Disabled);
    }

    /// What a motor does when its master is gone (`docs/damiao.md` §14): its last MIT command goes on
    /// (here a position hold with a feedforward) until `TIMEOUT`, then communication lost and no
    /// torque.
    #[test]
    fn the_last_command_goes_on_until_the_timeout_then_no_torque() {
        let mut m = DamiaoMotor::new(OPENARM_V10[4], DamiaoOptions::default(), 0);
        let mut out = Vec::new();
        let w = RegisterRequestRepr::write(5, Rid::Timeout as u8, RegisterValue::U32(200));
        m.receive(0, &frame(0x7FF, &w.emit()), STILL, &mut out);
        m.receive(0, &frame(5, &SpecialCommand::Enable.emit()), STILL, &mut out);
        let hold =
            MitCommand { position_rad: 0.25, velocity_rad_s: 0.0, kp_nm_rad: 20.0, kd_nm_s_rad: 0.5, torque_nm: 1.5 };
        m.receive(1000, &mit(&m, hold), STILL, &mut out);
        let moved = JointSense { q_rad: 0.2, qd_rad_s: 0.0 };
        // 10 ms (200 units) after the last command: still its law (20 × 0.05 + 1.5 ≈ 2.5 N·m).
        let tau = m.torque(10_900, moved);
        assert!((tau - 2.5).abs() < 0.05, "{tau}");
        assert_eq!(m.status(), MotorStatus::Enabled);
        assert_eq!(m.torque(11_000, moved), 0.0);
        assert_eq!(m.status(), MotorStatus::CommunicationLost);
    }

    #[test]
    fn overload_over_temperature_and_set_zero() {
        let mut m = DamiaoMotor::new(OPENARM_V10[6], DamiaoOptions::default(), 0);
        let mut out = Vec::new();
        m.receive(0, &frame(7, &SpecialCommand::Enable.emit()), STILL, &mut out);
        let full =
            MitCommand { position_rad: 0.0, velocity_rad_s: 0.0, kp_nm_rad: 0.0, kd_nm_s_rad: 0.0, torque_nm: 50.0 };
        m.receive(0, &mit(&m, full), STILL, &mut out);
        let mut t = 0;
        while m.status() == MotorStatus::Enabled && t < 3_000_000 {
            t += 1000;
            m.torque(t, STILL);
        }
        assert_eq!(m.status(), MotorStatus::Overload);
        assert!((t as f64 - 1e6).abs() <= 1000.0, "{t}");
        assert_eq!(m.torque(t + 1000, STILL), 0.0);
        m.receive(t, &frame(7, &SpecialCommand::ClearError.emit()), STILL, &mut out);
        m.receive(t, &frame(7, &SpecialCommand::Enable.emit()), STILL, &mut out);
        m.set_temperatures_c(101.0, 60.0);
        m.torque(t + 2000, STILL);
        assert_eq!(m.status(), MotorStatus::MosOverTemperature);
        // Set zero: the present position reads 0 from then on.
        m.receive(t, &frame(7, &SpecialCommand::SetZero.emit()), STILL, &mut out);
        m.receive(
            t,
            &frame(0x7FF, &RegisterRequestRepr { motor: 7, op: RegisterOp::Refresh, rid: 0, value: None }.emit()),
            STILL,
            &mut out,
        );
        assert!(state(&out).decode::<f64>(&m.scale()).position_rad.abs() < 1e-3);
    }

    #[test]
    fn a_rotor_turns_under_mit_commands() {
        let mut m = DamiaoMotor::new(OPENARM_V10[4], DamiaoOptions::default(), 0);
        let mut rotor = Rotor::new(0.01, 0.01);
        let mut out = Vec::new();
        m.receive(0, &frame(5, &SpecialCommand::Enable.emit()), rotor.sense, &mut out);
        let c = MitCommand { position_rad: 1.0, velocity_rad_s: 0.0, kp_nm_rad: 5.0, kd_nm_s_rad: 0.5, torque_nm: 0.0 };
        for k in 0..20_000u64 {
            let t = k * 100;
            if k % 10 == 0 {
                m.receive(t, &mit(&m, c), rotor.sense, &mut out);
            }
            let tau = m.torque(t, rotor.sense);
            rotor.step(tau, 1e-4);
        }
        assert!((rotor.sense.q_rad - 1.0).abs() < 0.01, "{:?}", rotor.sense);
    }
}
