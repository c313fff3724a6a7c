//! Damiao motors in MIT mode (the OpenArm arm's DM8009, DM4340 and DM4310), `docs/damiao.md`.
//!
//! A second drive profile beside armbus' own: what no armbus drive needs and a Damiao motor
//! speaks. Every frame is 8 bytes with an 11-bit identifier (classic CAN, or CAN FD with bit-rate
//! switching on the OpenArm bus); there is no end-to-end CRC and no counter.
//!
//! * [`motor`]: the motor types and the ranges of their MIT encodings (`P_MAX`, `V_MAX`, `T_MAX`,
//!   `KP`, `KD`), and [`motor::MitScale`], which turns physical values into codes and back
//!   (truncation as the motors' reference code does it).
//! * [`mit`]: the MIT command (master → motor, on the motor's send id).
//! * [`feedback`]: the state reply (motor → master, on its reply id): status nibble, position,
//!   velocity, torque, two temperatures.
//! * [`special`]: enable, disable, set zero, clear error (`FF ×7` and a code, on the send id).
//! * [`register`]: register read, write, save and refresh (`0x7FF`) and their replies.
//! * [`message`]: a frame of a Damiao bus classified by identifier and content.
//!
//! Codes in, codes out: the views read and write bytes, the `Repr`s hold the integer codes, and
//! [`motor::MitScale`] is the only place where physical units meet them. No panics on any bytes.

pub mod dbc;
pub mod feedback;
pub mod message;
pub mod mit;
pub mod motor;
pub mod register;
pub mod special;

use message::MotorIds;
use motor::MotorType;

/// One motor on a Damiao bus: its identifiers and its type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Motor {
    /// Send and reply identifiers.
    pub ids: MotorIds,
    /// The type (its MIT ranges).
    pub kind: MotorType,
}

/// The OpenArm v1.0 arm (`../shared/openarm/motors.json`): J1–J7 and the gripper, motor `k` on send
/// id `k` and reply id `0x10 + k`.
pub const OPENARM_V10: [Motor; 8] = [
    Motor { ids: MotorIds::openarm(1), kind: MotorType::Dm8009 },
    Motor { ids: MotorIds::openarm(2), kind: MotorType::Dm8009 },
    Motor { ids: MotorIds::openarm(3), kind: MotorType::Dm4340 },
    Motor { ids: MotorIds::openarm(4), kind: MotorType::Dm4340 },
    Motor { ids: MotorIds::openarm(5), kind: MotorType::Dm4310 },
    Motor { ids: MotorIds::openarm(6), kind: MotorType::Dm4310 },
    Motor { ids: MotorIds::openarm(7), kind: MotorType::Dm4310 },
    Motor { ids: MotorIds::openarm(8), kind: MotorType::Dm4310 },
];

/// Every Damiao frame is 8 bytes long.
pub const FRAME_LEN: usize = 8;

/// The 8 bytes of a frame, or [`crate::Error::WrongLength`] for identifier `id`.
pub(crate) fn eight(id: u16, payload: &[u8]) -> Result<&[u8; FRAME_LEN], crate::Error> {
    payload.try_into().map_err(|_| crate::Error::WrongLength {
        id,
        expected: FRAME_LEN as u8,
        actual: payload.len().min(255) as u8,
    })
}
