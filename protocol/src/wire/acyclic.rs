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
