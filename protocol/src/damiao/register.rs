//! Register frames (`docs/damiao.md` §6): requests on identifier `0x7FF` to any motor, addressed by
//! its send id in bytes 0–1; the answer on the motor's reply id.
//!
//! | byte | request | reply |
//! |---|---|---|
//! | 0, 1 | send id, little-endian | the same |
//! | 2 | op: read `33`, write `55`, save `AA`, refresh `CC` | `33` (read) or `55` (write) |
//! | 3 | register id (RID) | the same |
//! | 4..8 | value to write, little-endian (0 otherwise) | the value, little-endian |
//!
//! A value is a `u32` for RIDs 7–10, 13–16, 35 and 36 and an `f32` otherwise. Save (to flash, the
//! motor disabled) and refresh (a state reply) carry no RID.

use crate::macros::code_enum;
use crate::Error;

/// The identifier of every register request.
pub const REQUEST_ID: u16 = 0x7FF;

code_enum! {
    /// What a register request asks.
    pub enum RegisterOp: u8 {
        /// Read a register.
        Read = 0x33,
        /// Write a register (in RAM until saved).
        Write = 0x55,
        /// Save every register to flash (the motor must be disabled).
        Save = 0xAA,
        /// Send a state reply.
        Refresh = 0xCC,
    }
}

code_enum! {
    /// The registers armbus reads or writes (others are carried by number, [`RegisterRequestRepr::rid`]).
    pub enum Rid: u8 {
        /// Under-voltage limit, V.
        UnderVoltage = 0,
        /// Torque constant, N·m/A.
        TorqueConstant = 1,
        /// Over-temperature limit, °C.
        OverTemperature = 2,
        /// Over-current limit.
        OverCurrent = 3,
        /// The reply id (master id), `u32`.
        MasterId = 7,
        /// The send id (ESC id), `u32`.
        EscId = 8,
        /// The CAN timeout, in 50 µs units (0: none), `u32`: no command for that long → fault
        /// `communication lost`.
        Timeout = 9,
        /// The control mode, `u32` (MIT 1, position-velocity 2, velocity 3, position-force 4).
        ControlMode = 10,
        /// Hardware version, `u32`.
        HardwareVersion = 13,
        /// Software version, `u32`.
        SoftwareVersion = 14,
        /// Serial number, `u32`.
        SerialNumber = 15,
        /// Pole pairs, `u32`.
        PolePairs = 16,
        /// Gear ratio.
        GearRatio = 20,
        /// `P_MAX` of the MIT position encoding, rad.
        PMax = 21,
        /// `V_MAX` of the MIT velocity encoding, rad/s.
        VMax = 22,
        /// `T_MAX` of the MIT torque encoding, N·m.
        TMax = 23,
        /// CAN bit-rate code, `u32`.
        CanBitrate = 35,
        /// Software sub-version, `u32`.
        SubVersion = 36,
    }
}

/// The control mode register's value for MIT mode.
pub const CONTROL_MODE_MIT: u32 = 1;
/// One unit of the timeout register, µs.
pub const TIMEOUT_UNIT_US: u32 = 50;

/// A register's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RegisterValue {
    /// An integer register.
    U32(u32),
    /// A floating-point register.
    F32(f32),
}

impl RegisterValue {
    /// Whether register `rid` holds a `u32` (else an `f32`).
    pub const fn is_u32(rid: u8) -> bool {
        matches!(rid, 7..=10 | 13..=16 | 35..=36)
    }

    /// The value of register `rid` in these 4 bytes.
    pub fn from_bytes(rid: u8, b: [u8; 4]) -> Self {
        if Self::is_u32(rid) {
            RegisterValue::U32(u32::from_le_bytes(b))
        } else {
            RegisterValue::F32(f32::from_le_bytes(b))
        }
    }

    /// The 4 bytes.
    pub fn to_bytes(self) -> [u8; 4] {
        match self {
            RegisterValue::U32(v) => v.to_le_bytes(),
            RegisterValue::F32(v) => v.to_le_bytes(),
        }
    }

    /// As `f64` (for reports and comparisons).
    pub fn as_f64(self) -> f64 {
        match self {
            RegisterValue::U32(v) => f64::from(v),
            RegisterValue::F32(v) => f64::from(v),
        }
    }
}

/// A register request (on [`REQUEST_ID`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterRequestRepr {
    /// The addressed motor's send id.
    pub motor: u16,
    /// What is asked.
    pub op: RegisterOp,
    /// The register (0 for save and refresh).
    pub rid: u8,
    /// The value to write (`None` unless `op` is write).
    pub value: Option<RegisterValue>,
}

impl RegisterRequestRepr {
    /// Parses a request.
    ///
    /// # Errors
    /// [`Error::WrongLength`] unless 8 bytes, [`Error::BadField`] for an unknown op.
    pub fn parse(payload: &[u8]) -> Result<Self, Error> {
        let b = super::eight(REQUEST_ID, payload)?;
        let op = RegisterOp::from_raw(b[2]).ok_or(Error::BadField {
            id: REQUEST_ID,
            field: "register_op",
            value: u32::from(b[2]),
        })?;
        let rid = b[3];
        let value = (op == RegisterOp::Write).then(|| RegisterValue::from_bytes(rid, [b[4], b[5], b[6], b[7]]));
        Ok(Self { motor: u16::from_le_bytes([b[0], b[1]]), op, rid, value })
    }

    /// The 8 bytes.
    pub fn emit(&self) -> [u8; 8] {
        let [lo, hi] = self.motor.to_le_bytes();
        let v = match (self.op, self.value) {
            (RegisterOp::Write, Some(v)) => v.to_bytes(),
            _ => [0; 4],
        };
        let rid = if matches!(self.op, RegisterOp::Read | RegisterOp::Write) { self.rid } else { 0 };
        [lo, hi, self.op as u8, rid, v[0], v[1], v[2], v[3]]
    }

    /// A read of `rid` from motor `motor`.
    pub const fn read(motor: u16, rid: u8) -> Self {
        Self { motor, op: RegisterOp::Read, rid, value: None }
    }

    /// A write of `value` to `rid` of motor `motor`.
    pub const fn write(motor: u16, rid: u8, value: RegisterValue) -> Self {
        Self { motor, op: RegisterOp::Write, rid, value: Some(value) }
    }
}

/// A register reply (on the motor's reply id).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterReplyRepr {
    /// The answering motor's send id.
    pub motor: u16,
    /// The request it answers: read or write.
    pub op: RegisterOp,
    /// The register.
    pub rid: u8,
    /// Its value (after the write, for a write).
    pub value: RegisterValue,
}

impl RegisterReplyRepr {
    /// Parses a reply on identifier `id`.
    ///
    /// # Errors
    /// [`Error::WrongLength`] unless 8 bytes; [`Error::BadField`] unless byte 2 is read or write.
    pub fn parse(id: u16, payload: &[u8]) -> Result<Self, Error> {
        let b = super::eight(id, payload)?;
        let op = match RegisterOp::from_raw(b[2]) {
            Some(op @ (RegisterOp::Read | RegisterOp::Write)) => op,
            _ => return Err(Error::BadField { id, field: "register_op", value: u32::from(b[2]) }),
        };
        Ok(Self {
            motor: u16::from_le_bytes([b[0], b[1]]),
            op,
            rid: b[3],
            value: RegisterValue::from_bytes(b[3], [b[4], b[5], b[6], b[7]]),
        })
    }

    /// The 8 bytes.
    pub fn emit(&self) -> [u8; 8] {
        let [lo, hi] = self.motor.to_le_bytes();
        let v = self.value.to_bytes();
        [lo, hi, self.op as u8, self.rid, v[0], v[1], v[2], v[3]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_and_reply_bytes() {
        // Read PMAX of motor 0x03; the reply 12.5 (f32 0x41480000).
        let r = RegisterRequestRepr::read(0x03, Rid::PMax as u8);
        assert_eq!(r.emit(), [0x03, 0x00, 0x33, 21, 0, 0, 0, 0]);
        assert_eq!(RegisterRequestRepr::parse(&r.emit()), Ok(r));
        let a = [0x03, 0x00, 0x33, 21, 0x00, 0x00, 0x48, 0x41];
        let p = RegisterReplyRepr::parse(0x13, &a).unwrap();
        assert_eq!(p.value, RegisterValue::F32(12.5));
        assert_eq!(p.emit(), a);
        // Write the timeout (u32): 20 units = 1 ms.
        let w = RegisterRequestRepr::write(0x03, Rid::Timeout as u8, RegisterValue::U32(20));
        assert_eq!(w.emit(), [0x03, 0x00, 0x55, 9, 20, 0, 0, 0]);
        assert_eq!(RegisterRequestRepr::parse(&w.emit()), Ok(w));
        // Save and refresh carry no register.
        let s = RegisterRequestRepr { motor: 0x08, op: RegisterOp::Save, rid: 9, value: None };
        assert_eq!(s.emit(), [0x08, 0x00, 0xAA, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn refusals() {
        assert!(matches!(RegisterRequestRepr::parse(&[1, 0, 0x44, 0, 0, 0, 0, 0]), Err(Error::BadField { .. })));
        assert!(matches!(RegisterReplyRepr::parse(0x11, &[1, 0, 0xAA, 0, 0, 0, 0, 0]), Err(Error::BadField { .. })));
        assert!(RegisterReplyRepr::parse(0x11, &[1, 0, 0x33]).is_err());
        assert!(RegisterValue::is_u32(10) && !RegisterValue::is_u32(21));
    }
}
