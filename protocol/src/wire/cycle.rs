//! The master's cycle frame(s): cycle counter and every joint's torque command; frame 0 is the SYNC
//! (`docs/protocol.md` §3.1).
//!
//! | bits | field | encoding |
//! |---|---|---|
//! | 0..8 | `crc` | CRC-8/AUTOSAR over identifier and bytes 1.. |
//! | 8..16 | `counter` | cycle counter, +1 (mod 256) every cycle |
//! | 16+16·s .. 32+16·s | `torque` of slot `s` | `i16`, LSB `2^e` N·m, `e` per joint |
//!
//! CAN FD: one frame `0x080` with slots 0..N−1 for joints 1..N, payload `2 + 2N` rounded up to an FD
//! length (padding bytes must be 0; they are covered by the CRC). Classic: frames `0x081 + k` with
//! slots 0..2 for joints `3k+1 ..= 3k+3`, payload `2 + 2m` for the `m` torques in the frame.

use crate::bits::BitField;
use crate::e2e;
use crate::id::MAX_NODES;
use crate::Error;

/// Bytes before the first torque: CRC and counter.
pub const HEADER_LEN: usize = 2;
/// End-to-end CRC.
pub const CRC: BitField = BitField::unsigned(0, 8);
/// Cycle counter.
pub const COUNTER: BitField = BitField::unsigned(8, 8);

/// Field of the torque command in slot `slot`.
pub const fn torque_field(slot: usize) -> BitField {
    BitField::signed((16 + 16 * slot) as u16, 16)
}

/// Zero-copy view of a cycle frame's payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleFrame<T: AsRef<[u8]>> {
    buffer: T,
}

impl<T: AsRef<[u8]>> CycleFrame<T> {
    /// Wraps a buffer without checking it.
    pub const fn new_unchecked(buffer: T) -> Self {
        Self { buffer }
    }

    /// Wraps a buffer after checking that it is `expected_len` bytes long.
    ///
    /// # Errors
    /// [`Error::WrongLength`].
    pub fn new_checked(buffer: T, id: u16, expected_len: usize) -> Result<Self, Error> {
        super::check_len(id, buffer.as_ref().len(), expected_len)?;
        Ok(Self { buffer })
    }

    /// The payload bytes.
    pub fn as_bytes(&self) -> &[u8] {
        self.buffer.as_ref()
    }

    /// The wrapped buffer.
    pub fn into_inner(self) -> T {
        self.buffer
    }

    /// CRC byte.
    pub fn crc(&self) -> u8 {
        self.buffer.as_ref().first().copied().unwrap_or(0)
    }

    /// Cycle counter.
    pub fn counter(&self) -> u8 {
        self.buffer.as_ref().get(1).copied().unwrap_or(0)
    }

    /// Number of whole torque slots in the buffer.
    pub fn slots(&self) -> usize {
        self.buffer.as_ref().len().saturating_sub(HEADER_LEN) / 2
    }

    /// Raw torque of slot `slot`, `None` past the end.
    pub fn torque_raw(&self, slot: usize) -> Option<i16> {
        torque_field(slot).get(self.buffer.as_ref()).map(|v| v as i16)
    }

    /// Checks the CRC for identifier `id`.
    ///
    /// # Errors
    /// [`Error::BadCrc`].
    pub fn verify_crc(&self, id: u16) -> Result<(), Error> {
        e2e::verify(id, self.buffer.as_ref())
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> CycleFrame<T> {
    /// Sets the counter.
    pub fn set_counter(&mut self, counter: u8) {
        if let Some(b) = self.buffer.as_mut().get_mut(1) {
            *b = counter;
        }
    }

    /// Sets slot `slot`'s raw torque; `false` past the end.
    pub fn set_torque_raw(&mut self, slot: usize, raw: i16) -> bool {
        torque_field(slot).set(self.buffer.as_mut(), i64::from(raw))
    }

    /// Computes and writes the CRC for identifier `id`.
    pub fn fill_crc(&mut self, id: u16) {
        e2e::fill(id, self.buffer.as_mut());
    }
}

/// A cycle frame's content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CycleRepr {
    /// Cycle counter.
    pub counter: u8,
    count: u8,
    torque_raw: [i16; MAX_NODES],
}

impl CycleRepr {
    /// A frame with `torque_raw.len()` (at most 31) raw torques.
    ///
    /// # Errors
    /// [`Error::BadLayout`] for more than 31 torques.
    pub fn new(counter: u8, torque_raw: &[i16]) -> Result<Self, Error> {
        if torque_raw.len() > MAX_NODES {
            return Err(Error::BadLayout);
        }
        let mut t = [0i16; MAX_NODES];
        for (d, s) in t.iter_mut().zip(torque_raw) {
            *d = *s;
        }
        Ok(Self { counter, count: torque_raw.len() as u8, torque_raw: t })
    }

    /// The raw torques, slot 0 first.
    pub fn torques(&self) -> &[i16] {
        self.torque_raw.get(..usize::from(self.count)).unwrap_or(&[])
    }

    /// Parses a frame carrying `count` torques after checking its CRC against `id`.
    ///
    /// # Errors
    /// [`Error::BadCrc`]; [`Error::BadField`] for a non-zero padding byte; [`Error::BadLayout`] if the
    /// buffer is too short for `count` torques.
    pub fn parse<T: AsRef<[u8]>>(frame: &CycleFrame<T>, id: u16, count: usize) -> Result<Self, Error> {
        frame.verify_crc(id)?;
        if count > MAX_NODES || frame.slots() < count {
            return Err(Error::BadLayout);
        }
        let mut t = [0i16; MAX_NODES];
        for (s, d) in t.iter_mut().take(count).enumerate() {
            *d = frame.torque_raw(s).ok_or(Error::BadLayout)?;
        }
        let padding = frame.as_bytes().get(HEADER_LEN + 2 * count..).unwrap_or(&[]);
        if let Some(b) = padding.iter().find(|b| **b != 0) {
            return Err(Error::BadField { id, field: "padding", value: u32::from(*b) });
        }
        Ok(Self { counter: frame.counter(), count: count as u8, torque_raw: t })
    }

    /// Writes counter, torques, zero padding and CRC (for `id`) into `frame`.
    ///
    /// # Errors
    /// [`Error::BufferTooSmall`] if the frame has fewer slots than torques.
    pub fn emit<T: AsRef<[u8]> + AsMut<[u8]>>(&self, frame: &mut CycleFrame<T>, id: u16) -> Result<(), Error> {
        if frame.slots() < self.torques().len() || frame.as_bytes().len() < HEADER_LEN {
            return Err(Error::BufferTooSmall);
        }
        for b in frame.buffer.as_mut().iter_mut() {
            *b = 0;
        }
        frame.set_counter(self.counter);
        for (s, t) in self.torques().iter().enumerate() {
            frame.set_torque_raw(s, *t);
        }
        frame.fill_crc(id);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TORQUES: [i16; 7] = [256, -256, 512, -1, 1024, 4096, -4096];
    /// The FD cycle frame 0x080 of 7 joints, counter 0x2A: CRC, counter, 7 little-endian i16.
    const BYTES: [u8; 16] =
        [0x1E, 0x2A, 0x00, 0x01, 0x00, 0xFF, 0x00, 0x02, 0xFF, 0xFF, 0x00, 0x04, 0x00, 0x10, 0x00, 0xF0];

    #[test]
    fn view_reads_counter_and_torques() {
        let f = CycleFrame::new_checked(&BYTES[..], 0x080, BYTES.len()).unwrap();
        assert_eq!((f.crc(), f.counter(), f.slots()), (0x1E, 0x2A, 7));
        assert_eq!(f.torque_raw(3), Some(-1));
        assert_eq!(f.torque_raw(7), None);
        assert!(f.verify_crc(0x080).is_ok());
        assert!(f.verify_crc(0x081).is_err());
    }

    #[test]
    fn repr_round_trips_to_the_same_bytes() {
        let f = CycleFrame::new_checked(&BYTES[..], 0x080, BYTES.len()).unwrap();
        let r = CycleRepr::parse(&f, 0x080, 7).unwrap();
        assert_eq!((r.counter, r.torques()), (0x2A, &TORQUES[..]));
        let mut out = [0u8; 16];
        r.emit(&mut CycleFrame::new_unchecked(&mut out[..]), 0x080).unwrap();
        assert_eq!(out, BYTES);
    }

    #[test]
    fn a_classic_frame_of_one_torque() {
        // Classic frame 3 (0x083) of the default arm: joint 7's torque alone.
        let bytes = [0xE4, 0x2A, 0x00, 0xF0];
        let f = CycleFrame::new_checked(&bytes[..], 0x083, 4).unwrap();
        assert_eq!(CycleRepr::parse(&f, 0x083, 1).unwrap().torques(), &[-4096]);
        assert!(CycleFrame::new_checked(&bytes[..3], 0x083, 4).is_err());
    }
}
