//! NMT (CiA 301 §7.2.8): the master's command on 0x000 (`[command, node]`, node 0 = every node),
//! and each node's error control frame on 0x700 + node (one byte: its NMT state; 0 = boot-up).

use crate::macros::code_enum;

code_enum! {
    /// An NMT command specifier.
    pub enum NmtCommand: u8 {
        /// Start remote node: to operational (PDOs run).
        Start = 0x01,
        /// Stop remote node: to stopped (only NMT and heartbeat).
        Stop = 0x02,
        /// Enter pre-operational (SDOs, no PDOs).
        PreOperational = 0x80,
        /// Reset node (application and communication).
        ResetNode = 0x81,
        /// Reset communication.
        ResetCommunication = 0x82,
    }
}

code_enum! {
    /// The NMT state a heartbeat reports.
    pub enum NmtState: u8 {
        /// The boot-up message (sent once, on entering pre-operational after a reset).
        BootUp = 0x00,
        /// Stopped.
        Stopped = 0x04,
        /// Operational.
        Operational = 0x05,
        /// Pre-operational.
        PreOperational = 0x7F,
    }
}

/// An NMT command frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NmtRepr {
    /// What to do.
    pub command: NmtCommand,
    /// The node, 1..=127, or 0 for every node.
    pub node: u8,
}

impl NmtRepr {
    /// Parses the 2 bytes; `None` for another length, an unknown command or a node above 127.
    pub fn parse(payload: &[u8]) -> Option<Self> {
        match payload {
            [c, n] if *n <= super::MAX_NODE => Some(Self { command: NmtCommand::from_raw(*c)?, node: *n }),
            _ => None,
        }
    }

    /// The 2 bytes.
    pub const fn emit(&self) -> [u8; 2] {
        [self.command as u8, self.node]
    }
}

/// A heartbeat (or boot-up) frame: one byte, the state (the toggle bit of node guarding, bit 7, is
/// not used with heartbeats and must be 0).
pub fn parse_heartbeat(payload: &[u8]) -> Option<NmtState> {
    match payload {
        [s] => NmtState::from_raw(*s),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_and_heartbeats() {
        let start_all = NmtRepr { command: NmtCommand::Start, node: 0 };
        assert_eq!(start_all.emit(), [0x01, 0x00]);
        assert_eq!(NmtRepr::parse(&[0x81, 0x05]), Some(NmtRepr { command: NmtCommand::ResetNode, node: 5 }));
        assert_eq!(NmtRepr::parse(&[0x01, 0x80]), None);
        assert_eq!(NmtRepr::parse(&[0x03, 0x01]), None);
        assert_eq!(NmtRepr::parse(&[0x01]), None);
        for c in NmtCommand::ALL {
            let r = NmtRepr { command: *c, node: 127 };
            assert_eq!(NmtRepr::parse(&r.emit()), Some(r));
        }
        assert_eq!(parse_heartbeat(&[0x00]), Some(NmtState::BootUp));
        assert_eq!(parse_heartbeat(&[0x05]), Some(NmtState::Operational));
        assert_eq!(parse_heartbeat(&[0x7F]), Some(NmtState::PreOperational));
        assert_eq!(parse_heartbeat(&[0x85]), None);
        assert_eq!(parse_heartbeat(&[0x05, 0x00]), None);
    }
}
