//! The types of `replay.rs`.

/// A recorded frame.
pub struct F {
    /// Identifier.
    pub id: u16,
    /// CAN FD.
    pub fd: bool,
    /// Bit-rate switch.
    pub brs: bool,
    /// Payload.
    pub data: &'static [u8],
}

/// One event of the master's recorded life.
pub enum Ev {
    /// A frame handed to the master at a time (µs).
    Rx(u64, F),
    /// `start_cycle` at a time.
    Start(u64),
    /// A frame the master transmitted.
    Tx(F),
    /// `end_cycle` at a time.
    End(u64),
}
