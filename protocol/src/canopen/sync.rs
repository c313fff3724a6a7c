//! SYNC (CiA 301 §7.2.5) on 0x080: no data, or one counter byte 1..=240 when the producer's
//! synchronous counter overflow value (0x1019) is set. The counter is the only sequence number
//! CANopen's cyclic traffic has (`docs/cia402.md`).

/// The largest counter value (0x1019 may be 2..=240).
pub const MAX_COUNTER: u8 = 240;

/// A SYNC frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SyncRepr {
    /// The counter, 1..=240, if the producer sends one.
    pub counter: Option<u8>,
}

impl SyncRepr {
    /// Parses 0 or 1 bytes; `None` for another length or a counter outside 1..=240.
    pub fn parse(payload: &[u8]) -> Option<Self> {
        match payload {
            [] => Some(Self { counter: None }),
            [c @ 1..=MAX_COUNTER] => Some(Self { counter: Some(*c) }),
            _ => None,
        }
    }

    /// The bytes (0 or 1) and their count.
    pub fn emit(&self) -> ([u8; 1], usize) {
        match self.counter {
            Some(c) => ([c], 1),
            None => ([0], 0),
        }
    }

    /// The counter after `c` for an overflow value `overflow` (it runs 1..=overflow).
    pub const fn next(c: u8, overflow: u8) -> u8 {
        if c >= overflow || c == 0 {
            1
        } else {
            c + 1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_and_without_a_counter() {
        assert_eq!(SyncRepr::parse(&[]), Some(SyncRepr { counter: None }));
        assert_eq!(SyncRepr::parse(&[7]), Some(SyncRepr { counter: Some(7) }));
        assert_eq!(SyncRepr::parse(&[0]), None);
        assert_eq!(SyncRepr::parse(&[241]), None);
        assert_eq!(SyncRepr::parse(&[1, 2]), None);
        assert_eq!(SyncRepr { counter: Some(9) }.emit(), ([9], 1));
        assert_eq!(SyncRepr { counter: None }.emit().1, 0);
        assert_eq!(SyncRepr::next(240, 240), 1);
        assert_eq!(SyncRepr::next(5, 10), 6);
        assert_eq!(SyncRepr::next(10, 10), 1);
    }
}
