//! The master's cycle frame(s): cycle counter and every joint's torque command; frame 0 is the SYNC
//! (`docs/protocol.md` §3.1).
//!
//! | bits | field | encoding |
//! |---|---|---|
//! | 0..8 | `crc` | CRC-8/AUTOSAR over identifier and bytes 1.. |
//! | 8..16 | `counter` | cycle counter, +1 (mod 256) every cycle |
//! | 16+16·s .. 32+16·s | `torque` of slot `s` | `i16`, LSB `2^e` N·m, `e` per joint |
//!
//! | after the torques, `w` bits each | `damping` codes (with `local_damping`, §3.4) | unsigned, `w` = 8 on FD, 4 on classic |
//!
//! CAN FD: one frame `0x080` with slots 0..N−1 for joints 1..N, payload `2 + 2N` rounded up to an FD
//! length (padding bytes must be 0; they are covered by the CRC). Classic: frames `0x081 + k` with
//! slots 0..2 for joints `3k+1 ..= 3k+3`, payload `2 + 2m` for the `m` torques in the frame. With
//! drive-local damping the codes follow the torques ([`crate::Layout::frame_damping_joints`] says
//! whose), in whole bytes; on classic they fill the last torque frame, then frames of their own.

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

/// Field of damping code `slot` in a frame of `torques` torques, codes `width` bits wide.
pub const fn damping_field(torques: usize, slot: usize, width: usize) -> BitField {
    BitField::unsigned((16 + 16 * torques + width * slot) as u16, width as u8)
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

    /// Raw damping code `slot` of a frame of `torques` torques and `width`-bit codes, `None` past the
    /// end.
    pub fn damping_raw(&self, torques: usize, slot: usize, width: usize) -> Option<u8> {
        damping_field(torques, slot, width).get(self.buffer.as_ref()).map(|v| v as u8)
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

    /// Sets a raw damping code (see [`damping_field`]); `false` past the end.
    pub fn set_damping_raw(&mut self, torques: usize, slot: usize, width: usize, raw: u8) -> bool {
        damping_field(torques, slot, width).set(self.buffer.as_mut(), i64::from(raw))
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
    damping_count: u8,
    damping_width: u8,
    damping_raw: [u8; MAX_NODES],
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
        Ok(Self {
            counter,
            count: torque_raw.len() as u8,
            torque_raw: t,
            damping_count: 0,
            damping_width: 0,
            damping_raw: [0; MAX_NODES],
        })
    }

    /// This frame with damping codes `damping_raw` of `width` bits (4 or 8) after its torques.
    ///
    /// # Errors
    /// [`Error::BadLayout`] for more than 31 codes or another width; [`Error::OutOfRange`] for a
    /// code that does not fit the width.
    pub fn with_damping(mut self, damping_raw: &[u8], width: usize) -> Result<Self, Error> {
        if damping_raw.len() > MAX_NODES || !(width == 4 || width == 8) {
            return Err(Error::BadLayout);
        }
        if damping_raw.iter().any(|d| usize::from(*d) >= 1 << width) {
            return Err(Error::OutOfRange { field: "damping" });
        }
        for (d, s) in self.damping_raw.iter_mut().zip(damping_raw) {
            *d = *s;
        }
        self.damping_count = damping_raw.len() as u8;
        self.damping_width = width as u8;
        Ok(self)
    }

    /// Width of the damping codes, bits (0 without codes).
    pub fn damping_width(&self) -> usize {
        usize::from(self.damping_width)
    }

    /// The raw damping codes, the first joint of [`crate::Layout::frame_damping_joints`] first.
    pub fn dampings(&self) -> &[u8] {
        self.damping_raw.get(..usize::from(self.damping_count)).unwrap_or(&[])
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
        Self::parse_damped(frame, id, count, 0, 0)
    }

    /// Parses a frame carrying `count` torques and `dampings` damping codes of `width` bits after
    /// checking its CRC against `id`. The bits after the last field must be 0.
    ///
    /// # Errors
    /// As [`CycleRepr::parse`]; [`Error::BadLayout`] also for a width other than 4 or 8 with codes.
    pub fn parse_damped<T: AsRef<[u8]>>(
        frame: &CycleFrame<T>,
        id: u16,
        count: usize,
        dampings: usize,
        width: usize,
    ) -> Result<Self, Error> {
        frame.verify_crc(id)?;
        if count > MAX_NODES || frame.slots() < count || dampings > MAX_NODES {
            return Err(Error::BadLayout);
        }
        let width = if dampings == 0 { 0 } else { width };
        if dampings > 0 && !(width == 4 || width == 8) {
            return Err(Error::BadLayout);
        }
        let mut t = [0i16; MAX_NODES];
        for (s, d) in t.iter_mut().take(count).enumerate() {
            *d = frame.torque_raw(s).ok_or(Error::BadLayout)?;
        }
        let mut dr = [0u8; MAX_NODES];
        for (s, d) in dr.iter_mut().take(dampings).enumerate() {
            *d = frame.damping_raw(count, s, width).ok_or(Error::BadLayout)?;
        }
        // Everything after the last field is padding: whole bytes, and the bits left in the last
        // byte of the codes.
        let used_bits = 8 * HEADER_LEN + 16 * count + width * dampings;
        let bytes = frame.as_bytes();
        let first_pad = used_bits.div_ceil(8);
        if let Some(b) = bytes.get(first_pad..).unwrap_or(&[]).iter().find(|b| **b != 0) {
            return Err(Error::BadField { id, field: "padding", value: u32::from(*b) });
        }
        if !used_bits.is_multiple_of(8) {
            let last = bytes.get(used_bits / 8).copied().unwrap_or(0);
            let spare = last >> (used_bits % 8);
            if spare != 0 {
                return Err(Error::BadField { id, field: "padding", value: u32::from(spare) });
            }
        }
        Ok(Self {
            counter: frame.counter(),
            count: count as u8,
            torque_raw: t,
            damping_count: dampings as u8,
            damping_width: width as u8,
            damping_raw: dr,
        })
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
        let (count, width) = (self.torques().len(), usize::from(self.damping_width));
        for (s, d) in self.dampings().iter().enumerate() {
            if !frame.set_damping_raw(count, s, width, *d) {
                return Err(Error::BufferTooSmall);
            }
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
    fn damping_codes_after_the_torques() {
        // Classic frame 2 (0x083) of the default arm with local damping: J7's torque −4096, then the
        // seven 4-bit codes 1..7, low nibble first; the last nibble is padding.
        let r = CycleRepr::new(0x2A, &[-4096]).unwrap().with_damping(&[1, 2, 3, 4, 5, 6, 7], 4).unwrap();
        let mut out = [0u8; 8];
        r.emit(&mut CycleFrame::new_unchecked(&mut out[..]), 0x083).unwrap();
        assert_eq!(&out[1..], &[0x2A, 0x00, 0xF0, 0x21, 0x43, 0x65, 0x07]);
        let f = CycleFrame::new_checked(&out[..], 0x083, 8).unwrap();
        let back = CycleRepr::parse_damped(&f, 0x083, 1, 7, 4).unwrap();
        assert_eq!((back.torques(), back.dampings()), (&[-4096][..], &[1, 2, 3, 4, 5, 6, 7][..]));
        assert_eq!(back, r);
        // A set padding nibble is refused (after the CRC is made to match).
        out[7] |= 0x10;
        CycleFrame::new_unchecked(&mut out[..]).fill_crc(0x083);
        let f = CycleFrame::new_checked(&out[..], 0x083, 8).unwrap();
        assert!(matches!(CycleRepr::parse_damped(&f, 0x083, 1, 7, 4), Err(Error::BadField { field: "padding", .. })));
        // Codes must fit their width.
        assert!(CycleRepr::new(0, &[]).unwrap().with_damping(&[16], 4).is_err());
        assert!(CycleRepr::new(0, &[]).unwrap().with_damping(&[1], 5).is_err());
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
