//! Parameter request (master → drive) and response (drive → master), 8 bytes each
//! (`docs/protocol.md` §5.4 and §7).

use super::view;
use crate::bits::BitField;
use crate::macros::code_enum;
use crate::params::ParamStatus;
use crate::Error;

code_enum! {
    /// Read or write.
    pub enum ParamOp: u8 {
        /// Read the parameter.
        Read = 1,
        /// Write the parameter.
        Write = 2,
    }
}

/// Operation.
pub const OP: BitField = BitField::unsigned(0, 8);
/// Parameter index.
pub const INDEX: BitField = BitField::unsigned(8, 8);
/// Request: reserved, 0.
pub const REQ_RESERVED: BitField = BitField::unsigned(16, 16);
/// Response: status.
pub const STATUS: BitField = BitField::unsigned(16, 8);
/// Response: reserved, 0.
pub const RESP_RESERVED: BitField = BitField::unsigned(24, 8);
/// The parameter's 32 bits.
pub const VALUE: BitField = BitField::unsigned(32, 32);

view! {
    /// Zero-copy view of a parameter request.
    ParamRequestFrame, len: 8, fields: {
        /// Raw operation.
        op / set_op: OP,
        /// Parameter index.
        index / set_index: INDEX,
        /// Reserved bits.
        reserved / set_reserved: REQ_RESERVED,
        /// Value bits.
        value / set_value: VALUE,
    }
}

view! {
    /// Zero-copy view of a parameter response.
    ParamResponseFrame, len: 8, fields: {
        /// Raw operation.
        op / set_op: OP,
        /// Parameter index.
        index / set_index: INDEX,
        /// Raw status.
        status / set_status: STATUS,
        /// Reserved bits.
        reserved / set_reserved: RESP_RESERVED,
        /// Value bits.
        value / set_value: VALUE,
    }
}

fn bad(id: u16, field: &'static str, value: i64) -> Error {
    Error::BadField { id, field, value: value as u32 }
}

/// A parameter request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ParamRequestRepr {
    /// Read or write.
    pub op: ParamOp,
    /// Parameter index (any value; an unknown one is answered `unknown_param`).
    pub index: u8,
    /// Value to write (0 for a read).
    pub value: u32,
}

impl ParamRequestRepr {
    /// Parses and validates.
    ///
    /// # Errors
    /// [`Error::BadField`] for an undefined operation or non-zero reserved bits.
    pub fn parse<T: AsRef<[u8]>>(f: &ParamRequestFrame<T>, id: u16) -> Result<Self, Error> {
        let op = ParamOp::from_raw(f.op() as u8).ok_or(bad(id, "op", f.op()))?;
        if f.reserved() != 0 {
            return Err(bad(id, "reserved", f.reserved()));
        }
        Ok(Self { op, index: f.index() as u8, value: f.value() as u32 })
    }

    /// Writes the payload.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, f: &mut ParamRequestFrame<T>) {
        f.set_op(self.op as i64);
        f.set_index(i64::from(self.index));
        f.set_reserved(0);
        f.set_value(i64::from(self.value));
    }
}

/// A parameter response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ParamResponseRepr {
    /// The request's operation.
    pub op: ParamOp,
    /// The request's index.
    pub index: u8,
    /// Outcome.
    pub status: ParamStatus,
    /// The parameter's value after the request (0 for an unknown index).
    pub value: u32,
}

impl ParamResponseRepr {
    /// Parses and validates.
    ///
    /// # Errors
    /// [`Error::BadField`] for an undefined operation or status or non-zero reserved bits.
    pub fn parse<T: AsRef<[u8]>>(f: &ParamResponseFrame<T>, id: u16) -> Result<Self, Error> {
        let op = ParamOp::from_raw(f.op() as u8).ok_or(bad(id, "op", f.op()))?;
        let status = ParamStatus::from_raw(f.status() as u8).ok_or(bad(id, "status", f.status()))?;
        if f.reserved() != 0 {
            return Err(bad(id, "reserved", f.reserved()));
        }
        Ok(Self { op, index: f.index() as u8, status, value: f.value() as u32 })
    }

    /// Writes the payload.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, f: &mut ParamResponseFrame<T>) {
        f.set_op(self.op as i64);
        f.set_index(i64::from(self.index));
        f.set_status(self.status as i64);
        f.set_reserved(0);
        f.set_value(i64::from(self.value));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Write torque_limit (index 1) = 2.5 N·m (f32 0x40200000): op, index, status/reserved, then the
    /// value little-endian in bytes 4..8.
    const WRITE: [u8; 8] = [0x02, 0x01, 0x00, 0x00, 0x00, 0x00, 0x20, 0x40];

    #[test]
    fn request_bytes() {
        let f = ParamRequestFrame::new_checked(&WRITE[..], 0x281).unwrap();
        let r = ParamRequestRepr::parse(&f, 0x281).unwrap();
        assert_eq!(r, ParamRequestRepr { op: ParamOp::Write, index: 1, value: 0x4020_0000 });
        let mut out = [0u8; 8];
        r.emit(&mut ParamRequestFrame::new_unchecked(&mut out[..]));
        assert_eq!(out, WRITE);
        assert!(ParamRequestFrame::new_checked(&WRITE[..7], 0x281).is_err());
        let mut bad_op = WRITE;
        bad_op[0] = 3;
        assert!(ParamRequestRepr::parse(&ParamRequestFrame::new_checked(&bad_op[..], 0x281).unwrap(), 0x281).is_err());
    }

    #[test]
    fn safe_hold_parameter_bytes() {
        // Write safe_stiffness (index 0x1A) = 1500 N·m/rad (f32 0x44BB8000) to node 2, and
        // standstill_window (0x1B) = 0.05 rad (f32 0x3D4CCCCD).
        for (index, value, bytes) in [
            (0x1A, 0x44BB_8000, [0x02, 0x1A, 0x00, 0x00, 0x00, 0x80, 0xBB, 0x44]),
            (0x1B, 0x3D4C_CCCD, [0x02, 0x1B, 0x00, 0x00, 0xCD, 0xCC, 0x4C, 0x3D]),
        ] {
            let r =
                ParamRequestRepr::parse(&ParamRequestFrame::new_checked(&bytes[..], 0x282).unwrap(), 0x282).unwrap();
            assert_eq!(r, ParamRequestRepr { op: ParamOp::Write, index, value });
            let mut out = [0u8; 8];
            r.emit(&mut ParamRequestFrame::new_unchecked(&mut out[..]));
            assert_eq!(out, bytes);
        }
        assert_eq!(f32::from_bits(0x44BB_8000), 1500.0);
        assert_eq!(0.05f32.to_bits(), 0x3D4C_CCCD);
    }

    #[test]
    fn response_bytes() {
        // Refused: watchdog_cycles (index 3) out of range; the response carries the unchanged 3.
        let b = [0x02, 0x03, 0x03, 0x00, 0x03, 0x00, 0x00, 0x00];
        let r = ParamResponseRepr::parse(&ParamResponseFrame::new_checked(&b[..], 0x304).unwrap(), 0x304).unwrap();
        assert_eq!(r, ParamResponseRepr { op: ParamOp::Write, index: 3, status: ParamStatus::OutOfRange, value: 3 });
        let mut out = [0u8; 8];
        r.emit(&mut ParamResponseFrame::new_unchecked(&mut out[..]));
        assert_eq!(out, b);
        let mut bad_status = b;
        bad_status[2] = 9;
        let f = ParamResponseFrame::new_checked(&bad_status[..], 0x304).unwrap();
        assert!(ParamResponseRepr::parse(&f, 0x304).is_err());
    }
}
