//! A drive's state reply, one per cycle frame 0 (`docs/protocol.md` §3.2). Length 8 bytes.
//!
//! | bits | field | encoding |
//! |---|---|---|
//! | 0..8 | `crc` | CRC-8/AUTOSAR over identifier, bytes 1..8 and the SYNC's 8-bit counter ([`e2e::state_crc`]) |
//! | 8..12 | `counter` | low 4 bits of the cycle counter of the SYNC that latched this state (all 8 in the CRC) |
//! | 12..15 | `state` | [`NodeState`] |
//! | 15 | `limit` | 1 when the drive clamped this cycle's torque to its `torque_limit` or a value below saturated its field |
//! | 16..36 | `position` | `i20`, LSB 2⁻¹⁶ rad (±8 rad) |
//! | 36..52 | `velocity` | `i16`, LSB 2⁻¹¹ rad/s (±16 rad/s) |
//! | 52..64 | `torque` | `i12`, LSB 2^(e+4) N·m, `e` the joint's torque exponent (same range as the command) |

use super::view;
use crate::bits::BitField;
use crate::e2e;
use crate::fixed::{Fixed, Real};
use crate::node::NodeState;
use crate::Error;

/// End-to-end CRC.
pub const CRC: BitField = BitField::unsigned(0, 8);
/// 4-bit reply counter.
pub const COUNTER: BitField = BitField::unsigned(8, 4);
/// Drive state.
pub const STATE: BitField = BitField::unsigned(12, 3);
/// Limit flag.
pub const LIMIT: BitField = BitField::unsigned(15, 1);
/// Joint position.
pub const POSITION: BitField = BitField::signed(16, 20);
/// Joint velocity.
pub const VELOCITY: BitField = BitField::signed(36, 16);
/// Measured joint torque.
pub const TORQUE: BitField = BitField::signed(52, 12);
/// LSB exponent of the position, rad.
pub const POSITION_LSB_EXP: i8 = -16;
/// LSB exponent of the velocity, rad/s.
pub const VELOCITY_LSB_EXP: i8 = -11;
/// The measured torque's LSB is `2^TORQUE_LSB_SHIFT` times the command's.
pub const TORQUE_LSB_SHIFT: i8 = 4;
/// Encoding of the position.
pub const POSITION_ENC: Fixed = Fixed::new(POSITION, POSITION_LSB_EXP);
/// Encoding of the velocity.
pub const VELOCITY_ENC: Fixed = Fixed::new(VELOCITY, VELOCITY_LSB_EXP);
/// Payload length.
pub const LEN: usize = 8;

view! {
    /// Zero-copy view of a state frame's payload.
    StateFrame, len: LEN, fields: {
        /// CRC byte.
        crc / set_crc: CRC,
        /// Reply counter.
        counter / set_counter: COUNTER,
        /// Raw drive state.
        state / set_state: STATE,
        /// Limit flag.
        limit / set_limit: LIMIT,
        /// Raw position.
        position_raw / set_position_raw: POSITION,
        /// Raw velocity.
        velocity_raw / set_velocity_raw: VELOCITY,
        /// Raw measured torque.
        torque_raw / set_torque_raw: TORQUE,
    }
}

/// A state frame's content, as raw fixed-point values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StateRepr {
    /// The cycle counter of the SYNC this reply answers: its low 4 bits are the frame's `counter`
    /// field, all 8 go into the CRC ([`e2e::state_crc`]) and come back out of it on parsing.
    pub counter: u8,
    /// Drive state.
    pub state: NodeState,
    /// The drive is limiting.
    pub limit: bool,
    /// Position, LSB 2⁻¹⁶ rad, 20-bit range.
    pub position_raw: i32,
    /// Velocity, LSB 2⁻¹¹ rad/s.
    pub velocity_raw: i16,
    /// Measured torque, 12-bit range, LSB `2^(e+4)` N·m.
    pub torque_raw: i16,
}

/// Which physical values saturated when a state was encoded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StateSaturation {
    /// Position clamped to ±8 rad.
    pub position: bool,
    /// Velocity clamped to ±16 rad/s.
    pub velocity: bool,
    /// Torque clamped to the joint's range.
    pub torque: bool,
}

impl StateRepr {
    /// Encodes physical values; the measured torque uses [`Fixed`] `torque` (from
    /// [`crate::Layout::measured_torque`]).
    ///
    /// # Errors
    /// [`Error::NonFinite`] if any value is NaN or infinite.
    pub fn from_physical<S: Real>(
        counter: u8,
        state: NodeState,
        limit: bool,
        position_rad: S,
        velocity_rad_s: S,
        torque_nm: S,
        torque: Fixed,
    ) -> Result<(Self, StateSaturation), Error> {
        let p = POSITION_ENC.encode(position_rad, "position")?;
        let v = VELOCITY_ENC.encode(velocity_rad_s, "velocity")?;
        let t = torque.encode(torque_nm, "torque")?;
        Ok((
            Self { counter, state, limit, position_raw: p.raw, velocity_raw: v.raw as i16, torque_raw: t.raw as i16 },
            StateSaturation { position: p.saturated, velocity: v.saturated, torque: t.saturated },
        ))
    }

    /// Position in rad.
    pub fn position_rad<S: Real>(&self) -> S {
        POSITION_ENC.decode(self.position_raw)
    }

    /// Velocity in rad/s.
    pub fn velocity_rad_s<S: Real>(&self) -> S {
        VELOCITY_ENC.decode(i32::from(self.velocity_raw))
    }

    /// Measured torque in N·m, with the joint's encoding.
    pub fn torque_nm<S: Real>(&self, torque: Fixed) -> S {
        torque.decode(i32::from(self.torque_raw))
    }

    /// Parses after checking the CRC against `id`, recovering the full cycle counter the reply
    /// answers from it ([`e2e::recover_cycle_counter`]).
    ///
    /// # Errors
    /// [`Error::BadCrc`], [`Error::BadField`] for an undefined state.
    pub fn parse<T: AsRef<[u8]>>(frame: &StateFrame<T>, id: u16) -> Result<Self, Error> {
        let counter = e2e::recover_cycle_counter(id, frame.as_bytes(), frame.counter() as u8)?;
        let raw_state = frame.state();
        let state = NodeState::from_raw(raw_state as u8).ok_or(Error::BadField {
            id,
            field: "state",
            value: raw_state as u32,
        })?;
        Ok(Self {
            counter,
            state,
            limit: frame.limit() == 1,
            position_raw: frame.position_raw() as i32,
            velocity_raw: frame.velocity_raw() as i16,
            torque_raw: frame.torque_raw() as i16,
        })
    }

    /// Writes every field and the CRC for `id`.
    ///
    /// # Errors
    /// [`Error::OutOfRange`] if a raw value does not fit its field (position outside 20 bits,
    /// torque outside 12 bits).
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut StateFrame<T>, id: u16) -> Result<(), Error> {
        if frame.as_bytes().len() != LEN {
            return Err(Error::BufferTooSmall);
        }
        let ok = frame.set_counter(i64::from(self.counter & 0x0F))
            && frame.set_state(self.state as i64)
            && frame.set_limit(i64::from(self.limit))
            && frame.set_position_raw(i64::from(self.position_raw))
            && frame.set_velocity_raw(i64::from(self.velocity_raw))
            && frame.set_torque_raw(i64::from(self.torque_raw));
        if !ok {
            return Err(Error::OutOfRange { field: "state frame field" });
        }
        e2e::fill_state(id, frame.buffer.as_mut(), self.counter);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Node 3 (0x103) answering SYNC 0x3A (counter field 0xA), Operational, limit set, 1.5 rad,
    /// −0.25 rad/s, raw torque 64; CRC-8/AUTOSAR over the identifier, bytes 1..8 and 0x3A
    /// (`docs/protocol.md` §4).
    const BYTES: [u8; 8] = [0xF7, 0xAA, 0x00, 0x80, 0x01, 0xE0, 0x0F, 0x04];
    const REPR: StateRepr = StateRepr {
        counter: 0x3A,
        state: NodeState::Operational,
        limit: true,
        position_raw: 0x18000,
        velocity_raw: -512,
        torque_raw: 64,
    };

    #[test]
    fn view_reads_each_field_at_its_bits() {
        let f = StateFrame::new_checked(&BYTES[..], 0x103).unwrap();
        assert_eq!((f.crc(), f.counter(), f.state(), f.limit()), (0xF7, 0xA, 2, 1));
        assert_eq!((f.position_raw(), f.velocity_raw(), f.torque_raw()), (0x18000, -512, 64));
    }

    #[test]
    fn repr_parses_and_emits_the_same_bytes() {
        let f = StateFrame::new_checked(&BYTES[..], 0x103).unwrap();
        assert_eq!(StateRepr::parse(&f, 0x103).unwrap(), REPR);
        let mut out = [0u8; LEN];
        REPR.emit(&mut StateFrame::new_unchecked(&mut out[..]), 0x103).unwrap();
        assert_eq!(out, BYTES);
    }

    #[test]
    fn wrong_length_crc_and_state_are_refused() {
        assert!(StateFrame::new_checked(&BYTES[..7], 0x103).is_err());
        let mut bad = BYTES;
        bad[0] ^= 1;
        assert!(StateRepr::parse(&StateFrame::new_checked(&bad[..], 0x103).unwrap(), 0x103).is_err());
        // A reply to SYNC 0x4A carries the same counter field but fails: the CRC binds all 8 bits.
        let mut other = [0u8; LEN];
        StateRepr { counter: 0x4A, ..REPR }.emit(&mut StateFrame::new_unchecked(&mut other[..]), 0x103).unwrap();
        assert_eq!(other[1..], BYTES[1..]);
        assert_ne!(other[0], BYTES[0]);
        assert_eq!(
            StateRepr::parse(&StateFrame::new_checked(&other[..], 0x103).unwrap(), 0x103).unwrap().counter,
            0x4A
        );
        // The same bytes under another node's identifier fail the CRC.
        assert!(StateRepr::parse(&StateFrame::new_checked(&BYTES[..], 0x104).unwrap(), 0x104).is_err());
    }
}
