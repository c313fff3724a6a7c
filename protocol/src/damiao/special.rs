//! The special frames, master → motor on the motor's send id: `FF FF FF FF FF FF FF` and a code
//! (`docs/damiao.md` §5). Enable and disable are answered with a state reply.

use crate::macros::code_enum;

code_enum! {
    /// The code in byte 7.
    pub enum SpecialCommand: u8 {
        /// Clears a fault (the status returns to disabled).
        ClearError = 0xFB,
        /// Enables the motor (it starts its MIT loop).
        Enable = 0xFC,
        /// Disables the motor (no torque).
        Disable = 0xFD,
        /// Makes the present position the zero (stored in the motor).
        SetZero = 0xFE,
    }
}

impl SpecialCommand {
    /// The frame's 8 bytes.
    pub const fn emit(self) -> [u8; 8] {
        [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, self as u8]
    }

    /// The special command these bytes are, if any (exactly 8 bytes, the first seven `FF`).
    pub fn parse(payload: &[u8]) -> Option<Self> {
        match payload {
            [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, code] => Self::from_raw(*code),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_four_frames() {
        assert_eq!(SpecialCommand::Enable.emit(), [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC]);
        for c in SpecialCommand::ALL {
            assert_eq!(SpecialCommand::parse(&c.emit()), Some(*c));
        }
        assert_eq!(SpecialCommand::parse(&[0xFF; 8]), None);
        assert_eq!(SpecialCommand::parse(&[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC]), None);
        assert_eq!(SpecialCommand::parse(&[0xFE, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC]), None);
    }
}
