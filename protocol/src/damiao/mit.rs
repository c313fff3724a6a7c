//! The MIT command, master → motor on the motor's send id, 8 bytes (`docs/damiao.md` §3):
//!
//! | byte | bits |
//! |---|---|
//! | 0, 1 | position code (16 bits, big-endian) |
//! | 2, 3 high nibble | velocity code (12 bits) |
//! | 3 low nibble, 4 | `kp` code (12 bits) |
//! | 5, 6 high nibble | `kd` code (12 bits) |
//! | 6 low nibble, 7 | torque code (12 bits) |
//!
//! The motor applies `τ = kp (p_des − p) + kd (v_des − v) + τ_ff` at its own loop rate. A command
//! whose bytes are `FF ×7` and `FB..=FE` is a special frame to the motor ([`super::special`]);
//! [`MitCommandRepr::emit`] refuses to write one.

use super::motor::MitScale;
use super::special::SpecialCommand;
use crate::fixed::Real;
use crate::Error;

/// A zero-copy view of an MIT command's 8 bytes.
#[derive(Debug, Clone, Copy)]
pub struct MitCommandFrame<'a>(&'a [u8; 8]);

impl<'a> MitCommandFrame<'a> {
    /// The view of `payload` on identifier `id`.
    ///
    /// # Errors
    /// [`Error::WrongLength`] unless 8 bytes.
    pub fn new_checked(id: u16, payload: &'a [u8]) -> Result<Self, Error> {
        super::eight(id, payload).map(Self)
    }

    /// Position code.
    pub fn position(&self) -> u16 {
        u16::from_be_bytes([self.0[0], self.0[1]])
    }
    /// Velocity code.
    pub fn velocity(&self) -> u16 {
        (u16::from(self.0[2]) << 4) | u16::from(self.0[3] >> 4)
    }
    /// `kp` code.
    pub fn kp(&self) -> u16 {
        (u16::from(self.0[3] & 0x0F) << 8) | u16::from(self.0[4])
    }
    /// `kd` code.
    pub fn kd(&self) -> u16 {
        (u16::from(self.0[5]) << 4) | u16::from(self.0[6] >> 4)
    }
    /// Torque code.
    pub fn torque(&self) -> u16 {
        (u16::from(self.0[6] & 0x0F) << 8) | u16::from(self.0[7])
    }
}

/// An MIT command as codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MitCommandRepr {
    /// Position code (16 bits).
    pub position: u16,
    /// Velocity code (12 bits).
    pub velocity: u16,
    /// `kp` code (12 bits).
    pub kp: u16,
    /// `kd` code (12 bits).
    pub kd: u16,
    /// Torque code (12 bits).
    pub torque: u16,
}

/// An MIT command in physical units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MitCommand<S> {
    /// Desired position, rad.
    pub position_rad: S,
    /// Desired velocity, rad/s.
    pub velocity_rad_s: S,
    /// Stiffness, N·m/rad.
    pub kp_nm_rad: S,
    /// Damping, N·m·s/rad.
    pub kd_nm_s_rad: S,
    /// Feed-forward torque, N·m.
    pub torque_nm: S,
}

/// Which values of an encoded command were clamped to their range (bit set: position 0,
/// velocity 1, kp 2, kd 3, torque 4).
pub type Saturated = u8;

impl MitCommandRepr {
    /// Parses the codes (every 8-byte payload is some command; see [`super::message`] for the
    /// special frames that share the identifier).
    ///
    /// # Errors
    /// [`Error::WrongLength`] unless 8 bytes.
    pub fn parse(id: u16, payload: &[u8]) -> Result<Self, Error> {
        let f = MitCommandFrame::new_checked(id, payload)?;
        Ok(Self { position: f.position(), velocity: f.velocity(), kp: f.kp(), kd: f.kd(), torque: f.torque() })
    }

    /// The 8 bytes (codes above their width are cut to it).
    ///
    /// # Errors
    /// [`Error::BadField`] when the bytes would read as a special frame (`FF ×7`, then `FB..=FE`):
    /// the motor would take the command for enable, disable, set zero or clear error.
    pub fn emit(&self, id: u16) -> Result<[u8; 8], Error> {
        let (p, v, kp, kd, t) =
            (self.position, self.velocity & 0xFFF, self.kp & 0xFFF, self.kd & 0xFFF, self.torque & 0xFFF);
        let bytes = [
            (p >> 8) as u8,
            p as u8,
            (v >> 4) as u8,
            (((v & 0xF) << 4) | (kp >> 8)) as u8,
            kp as u8,
            (kd >> 4) as u8,
            (((kd & 0xF) << 4) | (t >> 8)) as u8,
            t as u8,
        ];
        if SpecialCommand::parse(&bytes).is_some() {
            return Err(Error::BadField { id, field: "mit_command", value: u32::from(bytes[7]) });
        }
        Ok(bytes)
    }

    /// The codes of `c` under `scale`, each value clamped to its range first, and which were.
    ///
    /// # Errors
    /// [`Error::NonFinite`] when any value is NaN or infinite (nothing is encoded).
    pub fn encode<S: Real>(scale: &MitScale, c: &MitCommand<S>) -> Result<(Self, Saturated), Error> {
        let (position, s0) = scale.position.encode(c.position_rad, "position")?;
        let (velocity, s1) = scale.velocity.encode(c.velocity_rad_s, "velocity")?;
        let (kp, s2) = scale.kp.encode(c.kp_nm_rad, "kp")?;
        let (kd, s3) = scale.kd.encode(c.kd_nm_s_rad, "kd")?;
        let (torque, s4) = scale.torque.encode(c.torque_nm, "torque")?;
        let sat = u8::from(s0) | u8::from(s1) << 1 | u8::from(s2) << 2 | u8::from(s3) << 3 | u8::from(s4) << 4;
        Ok((Self { position, velocity, kp, kd, torque }, sat))
    }

    /// The command's values under `scale`.
    pub fn decode<S: Real>(&self, scale: &MitScale) -> MitCommand<S> {
        MitCommand {
            position_rad: scale.position.decode(self.position),
            velocity_rad_s: scale.velocity.decode(self.velocity),
            kp_nm_rad: scale.kp.decode(self.kp),
            kd_nm_s_rad: scale.kd.decode(self.kd),
            torque_nm: scale.torque.decode(self.torque),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::motor::MotorType;
    use super::*;

    #[test]
    fn bytes_of_a_torque_command() {
        // DM4310, kp = 0, kd = 1 N·m·s/rad, τ = 2.5 N·m, p = v = 0:
        // p: 32767.5 → 32767 = 7F FF; v: 2047.5 → 2047 = 7FF; kd: 819 = 0x333; τ: 2559.375 → 2559 = 0x9FF.
        let s = MitScale::of(MotorType::Dm4310);
        let c =
            MitCommand { position_rad: 0.0f64, velocity_rad_s: 0.0, kp_nm_rad: 0.0, kd_nm_s_rad: 1.0, torque_nm: 2.5 };
        let (r, sat) = MitCommandRepr::encode(&s, &c).unwrap();
        assert_eq!(sat, 0);
        assert_eq!(r, MitCommandRepr { position: 0x7FFF, velocity: 0x7FF, kp: 0, kd: 0x333, torque: 0x9FF });
        let bytes = r.emit(0x05).unwrap();
        assert_eq!(bytes, [0x7F, 0xFF, 0x7F, 0xF0, 0x00, 0x33, 0x39, 0xFF]);
        assert_eq!(MitCommandRepr::parse(0x05, &bytes), Ok(r));
        let back: MitCommand<f64> = r.decode(&s);
        assert!((back.kd_nm_s_rad - 819.0 * 5.0 / 4095.0).abs() < 1e-15);
    }

    #[test]
    fn refuses_the_bytes_of_a_special_frame_and_wrong_lengths() {
        let all = MitCommandRepr { position: 0xFFFF, velocity: 0xFFF, kp: 0xFFF, kd: 0xFFF, torque: 0xFFC };
        assert!(matches!(all.emit(1), Err(Error::BadField { field: "mit_command", .. })));
        let next = MitCommandRepr { torque: 0xFFA, ..all };
        assert!(next.emit(1).is_ok());
        assert_eq!(MitCommandRepr::parse(1, &[0; 7]), Err(Error::WrongLength { id: 1, expected: 8, actual: 7 }));
        let nan = MitCommand {
            position_rad: 0.0f32,
            velocity_rad_s: 0.0,
            kp_nm_rad: 0.0,
            kd_nm_s_rad: f32::NAN,
            torque_nm: 0.0,
        };
        assert_eq!(
            MitCommandRepr::encode(&MitScale::of(MotorType::Dm8009), &nan),
            Err(Error::NonFinite { field: "kd" })
        );
    }
}
