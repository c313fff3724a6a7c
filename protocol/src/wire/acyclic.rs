//! Acyclic frames: emergency stop, node command, heartbeat, fault (`docs/protocol.md` §5). They are
//! classic CAN frames on both bus kinds and carry no end-to-end counter.

use super::view;
use crate::bits::BitField;
use crate::macros::code_enum;
use crate::node::{FaultCode, NodeCommand, NodeState};
use crate::Error;

code_enum! {
    /// Why an emergency stop was sent.
    pub enum StopReason: u8 {
        /// An operator pressed the stop button.
        Operator = 1,
        /// The master detected a fault it cannot ride through.
        MasterFault = 2,
        /// A drive requested the stop.
        DriveRequest = 3,
        /// An external safety device.
        External = 4,
    }
}

/// Emergency stop: reason.
pub const ESTOP_REASON: BitField = BitField::unsigned(0, 8);
/// Emergency stop: sender (0 master, else a node id).
pub const ESTOP_SOURCE: BitField = BitField::unsigned(8, 8);
/// Node command: command.
pub const COMMAND: BitField = BitField::unsigned(0, 8);
/// Heartbeat: drive state.
pub const HB_STATE: BitField = BitField::unsigned(0, 8);
/// Heartbeat: active fault code.
pub const HB_FAULT: BitField = BitField::unsigned(8, 8);
/// Fault frame: fault code.
pub const FAULT_CODE: BitField = BitField::unsigned(0, 8);
/// Fault frame: state entered.
pub const FAULT_STATE: BitField = BitField::unsigned(8, 8);
/// Fault frame: code-specific detail.
pub const FAULT_DETAIL: BitField = BitField::unsigned(16, 16);

view! {
    /// Zero-copy view of an emergency-stop payload (2 bytes).
    EmergencyStopFrame, len: 2, fields: {
        /// Raw reason.
        reason / set_reason: ESTOP_REASON,
        /// Raw source.
        source / set_source: ESTOP_SOURCE,
    }
}

view! {
    /// Zero-copy view of a node-command payload (1 byte).
    NodeCommandFrame, len: 1, fields: {
        /// Raw command.
        command / set_command: COMMAND,
    }
}

view! {
    /// Zero-copy view of a heartbeat payload (2 bytes).
    HeartbeatFrame, len: 2, fields: {
        /// Raw state.
        state / set_state: HB_STATE,
        /// Raw fault code.
        fault / set_fault: HB_FAULT,
    }
}

view! {
    /// Zero-copy view of a fault payload (4 bytes).
    FaultFrame, len: 4, fields: {
        /// Raw fault code.
        code / set_code: FAULT_CODE,
        /// Raw state.
        state / set_state: FAULT_STATE,
        /// Raw detail.
        detail / set_detail: FAULT_DETAIL,
    }
}

fn bad(id: u16, field: &'static str, value: i64) -> Error {
    Error::BadField { id, field, value: value as u32 }
}

/// Emergency stop content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct EmergencyStopRepr {
    /// Why.
    pub reason: StopReason,
    /// Who: 0 for the master, else a node id 1..=31.
    pub source: u8,
}

impl EmergencyStopRepr {
    /// Parses and validates.
    ///
    /// # Errors
    /// [`Error::BadField`] for an undefined reason or a source above 31.
    pub fn parse<T: AsRef<[u8]>>(f: &EmergencyStopFrame<T>, id: u16) -> Result<Self, Error> {
        let reason = StopReason::from_raw(f.reason() as u8).ok_or(bad(id, "reason", f.reason()))?;
        if f.source() > 31 {
            return Err(bad(id, "source", f.source()));
        }
        Ok(Self { reason, source: f.source() as u8 })
    }

    /// Writes the payload.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, f: &mut EmergencyStopFrame<T>) {
        f.set_reason(self.reason as i64);
        f.set_source(i64::from(self.source));
    }
}

/// Parses a node command payload.
///
/// # Errors
/// [`Error::BadField`] for an undefined command.
pub fn parse_command<T: AsRef<[u8]>>(f: &NodeCommandFrame<T>, id: u16) -> Result<NodeCommand, Error> {
    NodeCommand::from_raw(f.command() as u8).ok_or(bad(id, "command", f.command()))
}

/// Heartbeat content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct HeartbeatRepr {
    /// Drive state.
    pub state: NodeState,
    /// Active fault, [`FaultCode::None`] if none.
    pub fault: FaultCode,
}

impl HeartbeatRepr {
    /// Parses and validates.
    ///
    /// # Errors
    /// [`Error::BadField`] for an undefined state or fault code.
    pub fn parse<T: AsRef<[u8]>>(f: &HeartbeatFrame<T>, id: u16) -> Result<Self, Error> {
        let state = NodeState::from_raw(f.state() as u8).ok_or(bad(id, "state", f.state()))?;
        let fault = FaultCode::from_raw(f.fault() as u8).ok_or(bad(id, "fault", f.fault()))?;
        Ok(Self { state, fault })
    }

    /// Writes the payload.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, f: &mut HeartbeatFrame<T>) {
        f.set_state(self.state as i64);
        f.set_fault(self.fault as i64);
    }
}

/// Fault frame content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FaultRepr {
    /// The fault (never [`FaultCode::None`]).
    pub code: FaultCode,
    /// The state the drive entered.
    pub state: NodeState,
    /// Code-specific detail (watchdog: cycles since the last valid command; end-to-end: the error
    /// count; others: 0 or vendor-specific).
    pub detail: u16,
}

impl FaultRepr {
    /// Parses and validates.
    ///
    /// # Errors
    /// [`Error::BadField`] for an undefined or `none` fault code or an undefined state.
    pub fn parse<T: AsRef<[u8]>>(f: &FaultFrame<T>, id: u16) -> Result<Self, Error> {
        let code = match FaultCode::from_raw(f.code() as u8) {
            Some(FaultCode::None) | None => return Err(bad(id, "code", f.code())),
            Some(c) => c,
        };
        let state = NodeState::from_raw(f.state() as u8).ok_or(bad(id, "state", f.state()))?;
        Ok(Self { code, state, detail: f.detail() as u16 })
    }

    /// Writes the payload.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, f: &mut FaultFrame<T>) {
        f.set_code(self.code as i64);
        f.set_state(self.state as i64);
        f.set_detail(i64::from(self.detail));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn emergency_stop_bytes() {
        let b = [0x01, 0x00];
        let f = EmergencyStopFrame::new_checked(&b[..], 0x000).unwrap();
        assert_eq!((f.reason(), f.source()), (1, 0));
        let r = EmergencyStopRepr::parse(&f, 0x000).unwrap();
        assert_eq!(r, EmergencyStopRepr { reason: StopReason::Operator, source: 0 });
        let mut out = [0u8; 2];
        r.emit(&mut EmergencyStopFrame::new_unchecked(&mut out[..]));
        assert_eq!(out, b);
        assert!(EmergencyStopFrame::new_checked(&b[..1], 0x000).is_err());
    }

    #[test]
    fn node_command_bytes() {
        let b = [0x04];
        let f = NodeCommandFrame::new_checked(&b[..], 0x207).unwrap();
        assert_eq!(parse_command(&f, 0x207).unwrap(), NodeCommand::GoSafe);
        assert!(parse_command(&NodeCommandFrame::new_checked(&[0x09][..], 0x207).unwrap(), 0x207).is_err());
        assert!(NodeCommandFrame::new_checked(&[][..], 0x207).is_err());
    }

    #[test]
    fn heartbeat_and_fault_bytes() {
        let b = [0x01, 0x00];
        let r = HeartbeatRepr::parse(&HeartbeatFrame::new_checked(&b[..], 0x705).unwrap(), 0x705).unwrap();
        assert_eq!(r, HeartbeatRepr { state: NodeState::PreOperational, fault: FaultCode::None });
        let mut out = [0u8; 2];
        r.emit(&mut HeartbeatFrame::new_unchecked(&mut out[..]));
        assert_eq!(out, b);

        let b = [0x01, 0x03, 0x03, 0x00];
        let f = FaultFrame::new_checked(&b[..], 0x182).unwrap();
        assert_eq!((f.code(), f.state(), f.detail()), (1, 3, 3));
        let r = FaultRepr::parse(&f, 0x182).unwrap();
        assert_eq!(r, FaultRepr { code: FaultCode::Watchdog, state: NodeState::SafeState, detail: 3 });
        let mut out = [0u8; 4];
        r.emit(&mut FaultFrame::new_unchecked(&mut out[..]));
        assert_eq!(out, b);
        // An unknown state byte is refused.
        assert!(FaultRepr::parse(&FaultFrame::new_checked(&[0x01, 0x09, 0, 0][..], 0x182).unwrap(), 0x182).is_err());
    }

    #[test]
    fn standstill_fault_bytes() {
        // Node 4 left its standstill window in safe state: code 11, state 4 (fault), 52 mrad away.
        let b = [0x0B, 0x04, 0x34, 0x00];
        let r = FaultRepr::parse(&FaultFrame::new_checked(&b[..], 0x184).unwrap(), 0x184).unwrap();
        assert_eq!(r, FaultRepr { code: FaultCode::Standstill, state: NodeState::Fault, detail: 52 });
        let mut out = [0u8; 4];
        r.emit(&mut FaultFrame::new_unchecked(&mut out[..]));
        assert_eq!(out, b);
        // The first code past the table is refused.
        assert!(FaultRepr::parse(&FaultFrame::new_checked(&[0x0C, 0x04, 0, 0][..], 0x184).unwrap(), 0x184).is_err());
    }
}
