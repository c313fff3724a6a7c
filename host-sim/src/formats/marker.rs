//! The lockstep marker frames: a classic frame with a 29-bit identifier `0x1FFFFF00 + kind`,
//! outside the protocol (11-bit identifiers only); the table of kinds is in [`crate::bus::lockstep`].

use armbus_protocol::RawFrame;

/// Base of the lockstep markers' 29-bit identifiers.
pub const MARKER_BASE: u32 = 0x1FFF_FF00;

/// A lockstep marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// Controller: start.
    Hello = 0,
    /// Controller: the period's frames are sent.
    MasterDone = 1,
    /// Simulator: the arm moved, replies sent.
    SimReplied = 2,
    /// Simulator: timers ran.
    SimPolled = 3,
    /// Controller: the run is over.
    Bye = 4,
}

impl Marker {
    /// Every marker.
    pub const ALL: [Marker; 5] = [Self::Hello, Self::MasterDone, Self::SimReplied, Self::SimPolled, Self::Bye];

    /// The marker's name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Hello => "hello",
            Self::MasterDone => "master-done",
            Self::SimReplied => "sim-replied",
            Self::SimPolled => "sim-polled",
            Self::Bye => "bye",
        }
    }

    /// The frame of this marker at `t_us` with `flags`.
    pub fn frame(self, t_us: u64, flags: u8) -> RawFrame {
        use armbus_protocol::FdFrame as _;
        let mut data = [0u8; 8];
        data[..7].copy_from_slice(&t_us.to_le_bytes()[..7]);
        data[7] = flags;
        let id = embedded_can::ExtendedId::new(MARKER_BASE + self as u32).map(embedded_can::Id::Extended);
        id.and_then(|id| RawFrame::new_frame(id, &data, false, false)).unwrap_or_else(|| {
            // Unreachable: the identifier and length are valid by construction.
            RawFrame::new_standard(0, &[], false, false).unwrap_or_else(|| unreachable!())
        })
    }

    /// A marker frame's kind, time and flags; `None` for any other frame.
    pub fn parse(f: &RawFrame) -> Option<(Marker, u64, u8)> {
        if !f.is_extended() || f.fd() || f.payload().len() != 8 {
            return None;
        }
        let k = f.raw_id().checked_sub(MARKER_BASE)?;
        let kind = *Self::ALL.iter().find(|m| **m as u32 == k)?;
        let p = f.payload();
        let mut t = [0u8; 8];
        t[..7].copy_from_slice(&p[..7]);
        Some((kind, u64::from_le_bytes(t), p[7]))
    }
}
