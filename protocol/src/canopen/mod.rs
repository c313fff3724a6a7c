//! CANopen (CiA 301) and its drive profile CiA 402, as armbus will rely on them (`docs/cia402.md`,
//! issue 19; the first part: the frames and the state machine, no master or drive yet).
//!
//! * [`CobId`]: the predefined connection set (function code + node id 1..=127).
//! * [`nmt`]: NMT commands, boot-up and heartbeat.
//! * [`sync`]: SYNC with its optional counter.
//! * [`emcy`]: emergency frames.
//! * [`sdo`]: expedited SDO upload and download, and aborts.
//! * [`cia402`]: the drive profile's objects armbus uses, controlword and statusword, the state
//!   machine as pure functions both ways (the drive's next state, the master's next controlword).
//!
//! Frames in as byte slices, typed `Repr`s out; every parser takes any bytes without a panic.

pub mod cia402;
pub mod emcy;
pub mod nmt;
pub mod sdo;
pub mod sync;

/// The function of a frame in the predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Function {
    /// NMT command (0x000).
    Nmt,
    /// SYNC (0x080).
    Sync,
    /// Emergency of a node (0x080 + node).
    Emcy,
    /// Transmit PDO 1..=4 of a node (drive → master): 0x180, 0x280, 0x380, 0x480 + node.
    Tpdo(u8),
    /// Receive PDO 1..=4 of a node (master → drive): 0x200, 0x300, 0x400, 0x500 + node.
    Rpdo(u8),
    /// SDO response, server → client (0x580 + node).
    SdoTx,
    /// SDO request, client → server (0x600 + node).
    SdoRx,
    /// NMT error control: boot-up and heartbeat (0x700 + node).
    Heartbeat,
}

/// An 11-bit COB-ID of the predefined connection set: a function and a node (0 for NMT and SYNC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CobId {
    /// What the frame is.
    pub function: Function,
    /// The node, 1..=127 (0 for NMT and SYNC).
    pub node: u8,
}

/// The highest CANopen node id.
pub const MAX_NODE: u8 = 127;

impl CobId {
    /// The function and node of an 11-bit identifier; `None` outside the predefined set (or a node
    /// id of 0 where one is needed).
    pub fn classify(id: u16) -> Option<Self> {
        let node = (id & 0x7F) as u8;
        let base = id & 0x780;
        let with_node = |function| (node != 0).then_some(Self { function, node });
        match (base, node) {
            (0x000, 0) => Some(Self { function: Function::Nmt, node: 0 }),
            (0x080, 0) => Some(Self { function: Function::Sync, node: 0 }),
            (0x080, _) => with_node(Function::Emcy),
            (0x180, _) => with_node(Function::Tpdo(1)),
            (0x200, _) => with_node(Function::Rpdo(1)),
            (0x280, _) => with_node(Function::Tpdo(2)),
            (0x300, _) => with_node(Function::Rpdo(2)),
            (0x380, _) => with_node(Function::Tpdo(3)),
            (0x400, _) => with_node(Function::Rpdo(3)),
            (0x480, _) => with_node(Function::Tpdo(4)),
            (0x500, _) => with_node(Function::Rpdo(4)),
            (0x580, _) => with_node(Function::SdoTx),
            (0x600, _) => with_node(Function::SdoRx),
            (0x700, _) => with_node(Function::Heartbeat),
            _ => None,
        }
    }

    /// The 11-bit identifier; `None` for a node outside 1..=127 where one is needed, a PDO number
    /// outside 1..=4, or a node given to NMT or SYNC.
    pub fn raw(&self) -> Option<u16> {
        let n = u16::from(self.node);
        let needs_node = !matches!(self.function, Function::Nmt | Function::Sync);
        if needs_node != (1..=u16::from(MAX_NODE)).contains(&n) || (!needs_node && n != 0) {
            return None;
        }
        let base = match self.function {
            Function::Nmt => 0x000,
            Function::Sync | Function::Emcy => 0x080,
            Function::Tpdo(k @ 1..=4) => 0x080 + 0x100 * u16::from(k),
            Function::Rpdo(k @ 1..=4) => 0x100 + 0x100 * u16::from(k),
            Function::SdoTx => 0x580,
            Function::SdoRx => 0x600,
            Function::Heartbeat => 0x700,
            Function::Tpdo(_) | Function::Rpdo(_) => return None,
        };
        Some(base + n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_predefined_connection_set() {
        let c = |id| CobId::classify(id).map(|c| (c.function, c.node));
        assert_eq!(c(0x000), Some((Function::Nmt, 0)));
        assert_eq!(c(0x080), Some((Function::Sync, 0)));
        assert_eq!(c(0x085), Some((Function::Emcy, 5)));
        assert_eq!(c(0x185), Some((Function::Tpdo(1), 5)));
        assert_eq!(c(0x205), Some((Function::Rpdo(1), 5)));
        assert_eq!(c(0x4FF), Some((Function::Tpdo(4), 127)));
        assert_eq!(c(0x581), Some((Function::SdoTx, 1)));
        assert_eq!(c(0x601), Some((Function::SdoRx, 1)));
        assert_eq!(c(0x701), Some((Function::Heartbeat, 1)));
        // Node 0 where a node is needed, NMT with a node, nothing at 0x780.
        assert_eq!(c(0x180), None);
        assert_eq!(c(0x001), None);
        assert_eq!(c(0x780), None);
        // Every identifier classifies (or not) without a panic, and a classified one is its own raw.
        for id in 0..0x800u16 {
            if let Some(cob) = CobId::classify(id) {
                assert_eq!(cob.raw(), Some(id), "{id:#x}");
            }
        }
        assert_eq!(CobId { function: Function::Tpdo(5), node: 1 }.raw(), None);
        assert_eq!(CobId { function: Function::Sync, node: 1 }.raw(), None);
        assert_eq!(CobId { function: Function::SdoRx, node: 128 }.raw(), None);
    }
}
