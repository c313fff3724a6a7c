//! A frame of a Damiao bus, classified by identifier and content (`docs/damiao.md` §7).
//!
//! The identifier says the direction: `0x7FF` is a register request; a motor's send id carries
//! its MIT commands and special frames; its reply id its state replies and register replies. Two
//! kinds share each of the last two, told apart by content:
//!
//! * on the send id, the bytes `FF ×7` then `FB..=FE` are a special frame (an MIT command with
//!   those bytes cannot be sent: [`super::mit::MitCommandRepr::emit`] refuses it);
//! * on the reply id, bytes 0–1 equal to the motor's send id and byte 2 `33` or `55` are a register
//!   reply. A state reply looks the same only from a disabled motor (status 0, so byte 0 is the id)
//!   at a position within 0.1 rad of −`P_MAX` (byte 1 zero) whose velocity code starts `33` or `55`:
//!   a master that knows whether it asked a register (it asks none while cycling) decides by that
//!   instead ([`Expect`]).

use super::feedback::FeedbackRepr;
use super::mit::MitCommandRepr;
use super::register::{RegisterOp, RegisterReplyRepr, RegisterRequestRepr, REQUEST_ID};
use super::special::SpecialCommand;
use crate::Error;

/// The two identifiers of one motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MotorIds {
    /// The identifier the motor listens on (its ESC id, register 8).
    pub send: u16,
    /// The identifier it answers on (its master id, register 7).
    pub reply: u16,
}

impl MotorIds {
    /// The OpenArm assignment: motor `k` (1-based) listens on `k` and answers on `0x10 + k`.
    pub const fn openarm(k: u16) -> Self {
        Self { send: k, reply: 0x10 + k }
    }
}

/// What the receiver knows about a frame on a reply id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// Nothing: classify by content.
    Any,
    /// A register reply is awaited from this motor (and no state reply).
    Register,
    /// A state reply is awaited (no register request is outstanding).
    Feedback,
}

/// A frame of a Damiao bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DamiaoMessage {
    /// An MIT command to motor `motor` (the index in the motor table).
    Mit {
        /// Index of the motor.
        motor: usize,
        /// The command's codes.
        repr: MitCommandRepr,
    },
    /// A special frame to a motor.
    Special {
        /// Index of the motor.
        motor: usize,
        /// Which.
        command: SpecialCommand,
    },
    /// A register request (to the motor whose send id it names, which may not be in the table).
    RegisterRequest(RegisterRequestRepr),
    /// A state reply from a motor.
    Feedback {
        /// Index of the motor.
        motor: usize,
        /// The reply's codes.
        repr: FeedbackRepr,
    },
    /// A register reply from a motor.
    RegisterReply {
        /// Index of the motor.
        motor: usize,
        /// The reply.
        repr: RegisterReplyRepr,
    },
}

impl DamiaoMessage {
    /// Classifies and parses a frame of a bus with `motors`.
    ///
    /// # Errors
    /// [`Error::UnknownId`] for an identifier no motor uses, and the parsers' errors.
    pub fn parse(motors: &[MotorIds], id: u16, payload: &[u8], expect: Expect) -> Result<Self, Error> {
        if id == REQUEST_ID {
            return RegisterRequestRepr::parse(payload).map(DamiaoMessage::RegisterRequest);
        }
        if let Some(motor) = motors.iter().position(|m| m.send == id) {
            return Ok(match SpecialCommand::parse(payload) {
                Some(command) => DamiaoMessage::Special { motor, command },
                None => DamiaoMessage::Mit { motor, repr: MitCommandRepr::parse(id, payload)? },
            });
        }
        let Some((motor, ids)) = motors.iter().enumerate().find(|(_, m)| m.reply == id) else {
            return Err(Error::UnknownId { id });
        };
        let register = match expect {
            Expect::Register => true,
            Expect::Feedback => false,
            Expect::Any => looks_like_register_reply(ids.send, payload),
        };
        if register {
            Ok(DamiaoMessage::RegisterReply { motor, repr: RegisterReplyRepr::parse(id, payload)? })
        } else {
            Ok(DamiaoMessage::Feedback { motor, repr: FeedbackRepr::parse(id, payload)? })
        }
    }
}

/// Bytes 0–1 the motor's send id and byte 2 read or write (see the module docs).
pub fn looks_like_register_reply(send_id: u16, payload: &[u8]) -> bool {
    let [lo, hi] = send_id.to_le_bytes();
    match payload {
        [a, b, op, ..] => {
            *a == lo && *b == hi && matches!(RegisterOp::from_raw(*op), Some(RegisterOp::Read | RegisterOp::Write))
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ARM: [MotorIds; 2] = [MotorIds::openarm(1), MotorIds::openarm(2)];

    #[test]
    fn classification() {
        let enable = SpecialCommand::Enable.emit();
        assert_eq!(
            DamiaoMessage::parse(&ARM, 2, &enable, Expect::Any),
            Ok(DamiaoMessage::Special { motor: 1, command: SpecialCommand::Enable })
        );
        assert!(matches!(
            DamiaoMessage::parse(&ARM, 1, &[0x7F; 8], Expect::Any),
            Ok(DamiaoMessage::Mit { motor: 0, .. })
        ));
        let reply = [0x02, 0x00, 0x33, 21, 0x00, 0x00, 0x48, 0x41];
        assert!(matches!(
            DamiaoMessage::parse(&ARM, 0x12, &reply, Expect::Any),
            Ok(DamiaoMessage::RegisterReply { motor: 1, .. })
        ));
        // The same bytes from a disabled motor near −P_MAX, when the master awaits a state reply.
        assert!(matches!(
            DamiaoMessage::parse(&ARM, 0x12, &reply, Expect::Feedback),
            Ok(DamiaoMessage::Feedback { motor: 1, .. })
        ));
        let state = [0x12, 0x80, 0x00, 0x7F, 0xF8, 0x00, 30, 30];
        assert!(matches!(
            DamiaoMessage::parse(&ARM, 0x12, &state, Expect::Any),
            Ok(DamiaoMessage::Feedback { motor: 1, .. })
        ));
        assert!(matches!(
            DamiaoMessage::parse(&ARM, 0x7FF, &[1, 0, 0x33, 9, 0, 0, 0, 0], Expect::Any),
            Ok(DamiaoMessage::RegisterRequest(_))
        ));
        assert_eq!(DamiaoMessage::parse(&ARM, 0x13, &state, Expect::Any), Err(Error::UnknownId { id: 0x13 }));
        assert!(DamiaoMessage::parse(&ARM, 0x12, &state[..5], Expect::Any).is_err());
    }
}
