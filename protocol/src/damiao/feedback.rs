//! The state reply, motor → master on the motor's reply id, 8 bytes (`docs/damiao.md` §4):
//!
//! | byte | bits |
//! |---|---|
//! | 0 | status (high nibble) and the low nibble of the motor's send id |
//! | 1, 2 | position code (16 bits, big-endian) |
//! | 3, 4 high nibble | velocity code (12 bits) |
//! | 4 low nibble, 5 | torque code (12 bits) |
//! | 6 | MOS temperature, °C |
//! | 7 | rotor temperature, °C |
//!
//! The motor sends one after each MIT command, enable, disable and refresh. It has no counter: a
//! reply does not say which command it answers.

use super::motor::MitScale;
use crate::fixed::Real;
use crate::macros::code_enum;
use crate::Error;

code_enum! {
    /// The status nibble (0 and 1 are states, 8 and above faults; 2–7 and 15 are unassigned).
    pub enum MotorStatus: u8 {
        /// Disabled (no torque).
        Disabled = 0x0,
        /// Enabled.
        Enabled = 0x1,
        /// Supply over-voltage.
        OverVoltage = 0x8,
        /// Supply under-voltage.
        UnderVoltage = 0x9,
        /// Over-current.
        OverCurrent = 0xA,
        /// Power stage (MOS) over-temperature.
        MosOverTemperature = 0xB,
        /// Rotor (coil) over-temperature.
        RotorOverTemperature = 0xC,
        /// No command within the motor's CAN timeout (register 9).
        CommunicationLost = 0xD,
        /// Overload.
        Overload = 0xE,
    }
}

impl MotorStatus {
    /// A fault (the motor has stopped driving and needs `clear_error`).
    pub const fn is_fault(self) -> bool {
        (self as u8) >= 0x8
    }
}

/// A state reply as codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FeedbackRepr {
    /// The status nibble, raw (an unassigned value is kept: [`FeedbackRepr::status`] is `None`).
    pub status_raw: u8,
    /// The low nibble of the motor's send id.
    pub id_nibble: u8,
    /// Position code (16 bits).
    pub position: u16,
    /// Velocity code (12 bits).
    pub velocity: u16,
    /// Torque code (12 bits).
    pub torque: u16,
    /// MOS temperature, °C.
    pub t_mos_c: u8,
    /// Rotor temperature, °C.
    pub t_rotor_c: u8,
}

/// A state reply in physical units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedback<S> {
    /// Position, rad.
    pub position_rad: S,
    /// Velocity, rad/s.
    pub velocity_rad_s: S,
    /// Torque, N·m.
    pub torque_nm: S,
}

impl FeedbackRepr {
    /// Parses the codes (every 8-byte payload is some reply; [`super::message`] tells a register
    /// reply on the same identifier apart).
    ///
    /// # Errors
    /// [`Error::WrongLength`] unless 8 bytes.
    pub fn parse(id: u16, payload: &[u8]) -> Result<Self, Error> {
        let b = super::eight(id, payload)?;
        Ok(Self {
            status_raw: b[0] >> 4,
            id_nibble: b[0] & 0x0F,
            position: u16::from_be_bytes([b[1], b[2]]),
            velocity: (u16::from(b[3]) << 4) | u16::from(b[4] >> 4),
            torque: (u16::from(b[4] & 0x0F) << 8) | u16::from(b[5]),
            t_mos_c: b[6],
            t_rotor_c: b[7],
        })
    }

    /// The 8 bytes (nibbles and codes above their width are cut to it).
    pub fn emit(&self) -> [u8; 8] {
        let (v, t) = (self.velocity & 0xFFF, self.torque & 0xFFF);
        [
            (self.status_raw << 4) | (self.id_nibble & 0x0F),
            (self.position >> 8) as u8,
            self.position as u8,
            (v >> 4) as u8,
            (((v & 0xF) << 4) | (t >> 8)) as u8,
            t as u8,
            self.t_mos_c,
            self.t_rotor_c,
        ]
    }

    /// The status, `None` for an unassigned nibble (which a master treats as a fault).
    pub fn status(&self) -> Option<MotorStatus> {
        MotorStatus::from_raw(self.status_raw)
    }

    /// The codes of a motor's state under `scale` (clamped to the ranges).
    ///
    /// # Errors
    /// [`Error::NonFinite`] when a value is NaN or infinite.
    pub fn encode<S: Real>(
        scale: &MitScale,
        status: MotorStatus,
        send_id: u16,
        state: &Feedback<S>,
        temperatures_c: (u8, u8),
    ) -> Result<Self, Error> {
        Ok(Self {
            status_raw: status as u8,
            id_nibble: (send_id & 0x0F) as u8,
            position: scale.position.encode(state.position_rad, "position")?.0,
            velocity: scale.velocity.encode(state.velocity_rad_s, "velocity")?.0,
            torque: scale.torque.encode(state.torque_nm, "torque")?.0,
            t_mos_c: temperatures_c.0,
            t_rotor_c: temperatures_c.1,
        })
    }

    /// The reply's values under `scale`.
    pub fn decode<S: Real>(&self, scale: &MitScale) -> Feedback<S> {
        Feedback {
            position_rad: scale.position.decode(self.position),
            velocity_rad_s: scale.velocity.decode(self.velocity),
            torque_nm: scale.torque.decode(self.torque),
        }
    }

    /// The state read without the truncation's bias ([`super::motor::Linear::decode_midpoint`]):
    /// a motor truncates as it encodes, so each code stands for the half-open step above it.
    pub fn decode_midpoint<S: Real>(&self, scale: &MitScale) -> Feedback<S> {
        Feedback {
            position_rad: scale.position.decode_midpoint(self.position),
            velocity_rad_s: scale.velocity.decode_midpoint(self.velocity),
            torque_nm: scale.torque.decode_midpoint(self.torque),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::motor::MotorType;
    use super::*;

    #[test]
    fn bytes_of_a_reply() {
        // Motor 0x07 enabled, position code 0x8000, velocity 0x7FF, torque 0xA00, 31 °C and 33 °C.
        let bytes = [0x17, 0x80, 0x00, 0x7F, 0xFA, 0x00, 31, 33];
        let r = FeedbackRepr::parse(0x17, &bytes).unwrap();
        assert_eq!(r.status(), Some(MotorStatus::Enabled));
        assert_eq!((r.id_nibble, r.position, r.velocity, r.torque), (7, 0x8000, 0x7FF, 0xA00));
        assert_eq!((r.t_mos_c, r.t_rotor_c), (31, 33));
        assert_eq!(r.emit(), bytes);
        let s = MitScale::of(MotorType::Dm4310);
        let f: Feedback<f64> = r.decode(&s);
        assert!((f.position_rad - (32768.0 * 25.0 / 65535.0 - 12.5)).abs() < 1e-15);
        assert!((f.torque_nm - (2560.0 * 20.0 / 4095.0 - 10.0)).abs() < 1e-15);
    }

    #[test]
    fn unassigned_status_and_faults() {
        let mut b = [0u8; 8];
        b[0] = 0x21;
        assert_eq!(FeedbackRepr::parse(0x11, &b).unwrap().status(), None);
        b[0] = 0xD1;
        let s = FeedbackRepr::parse(0x11, &b).unwrap().status().unwrap();
        assert!(s == MotorStatus::CommunicationLost && s.is_fault());
        assert!(!MotorStatus::Enabled.is_fault());
        assert!(FeedbackRepr::parse(0x11, &b[..6]).is_err());
    }
}
