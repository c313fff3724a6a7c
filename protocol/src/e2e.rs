//! End-to-end protection of the cyclic frames (`docs/protocol.md` §4).
//!
//! Every cycle and state frame carries in byte 0 the CRC-8/AUTOSAR (polynomial 0x2F, init 0xFF,
//! xor-out 0xFF) computed over the two bytes of the 11-bit identifier, low byte first, followed by
//! payload bytes 1..len, and a rolling counter. The CRC binds a payload to its identifier (a frame
//! that a faulty controller sends under the wrong identifier fails), and the counter lets the receiver
//! tell lost, repeated and stale frames and a stuck sender from fresh ones.

use crate::crc::crc8_autosar_update;
use crate::Error;

/// The end-to-end CRC of a cyclic frame with identifier `id` and payload `payload` (byte 0, where the
/// CRC goes, is not covered). A payload shorter than one byte gets the CRC of the identifier alone.
pub fn crc(id: u16, payload: &[u8]) -> u8 {
    let head = crc8_autosar_update(0xFF, &id.to_le_bytes());
    crc8_autosar_update(head, payload.get(1..).unwrap_or(&[])) ^ 0xFF
}

/// Checks byte 0 of `payload` against [`crc`].
///
/// # Errors
/// [`Error::BadCrc`] on mismatch, [`Error::WrongLength`] for an empty payload.
pub fn verify(id: u16, payload: &[u8]) -> Result<(), Error> {
    let received = *payload.first().ok_or(Error::WrongLength { id, expected: 1, actual: 0 })?;
    let computed = crc(id, payload);
    if computed == received {
        Ok(())
    } else {
        Err(Error::BadCrc { id, computed, received })
    }
}

/// Writes [`crc`] into byte 0 of `payload` (nothing for an empty payload).
pub fn fill(id: u16, payload: &mut [u8]) {
    let c = crc(id, payload);
    if let Some(b) = payload.first_mut() {
        *b = c;
    }
}

/// The end-to-end CRC of a state frame (`docs/protocol.md` §4): as [`crc`], followed by the full
/// 8-bit counter of the SYNC that the reply answers. Only its low 4 bits travel in the frame; the
/// high 4 are implicit, so a reply to another cycle fails the receiver's check even when its 4-bit
/// counter matches.
pub fn state_crc(id: u16, payload: &[u8], cycle_counter: u8) -> u8 {
    crc8_autosar_update(state_prefix(id, payload), &[cycle_counter]) ^ 0xFF
}

fn state_prefix(id: u16, payload: &[u8]) -> u8 {
    let head = crc8_autosar_update(0xFF, &id.to_le_bytes());
    crc8_autosar_update(head, payload.get(1..).unwrap_or(&[]))
}

/// Writes [`state_crc`] into byte 0 of `payload` (nothing for an empty payload).
pub fn fill_state(id: u16, payload: &mut [u8], cycle_counter: u8) {
    let c = state_crc(id, payload, cycle_counter);
    if let Some(b) = payload.first_mut() {
        *b = c;
    }
}

/// The full 8-bit cycle counter that a state frame answers, recovered from its CRC and its 4-bit
/// counter `reply_counter` (the low 4 bits of byte 1).
///
/// The CRC's last step is a bijection of the byte it absorbs, so the 16 candidate counters with
/// these low bits give 16 different CRCs: at most one matches, and a receiver that accepts only
/// its own current counter accepts exactly the frames whose [`state_crc`] it computes itself.
///
/// # Errors
/// [`Error::BadCrc`] when no candidate matches (`computed` is the CRC for high bits 0),
/// [`Error::WrongLength`] for an empty payload.
pub fn recover_cycle_counter(id: u16, payload: &[u8], reply_counter: u8) -> Result<u8, Error> {
    let received = *payload.first().ok_or(Error::WrongLength { id, expected: 1, actual: 0 })?;
    let prefix = state_prefix(id, payload);
    let low = reply_counter & 0x0F;
    (0u8..16)
        .map(|high| (high << 4) | low)
        .find(|&c| crc8_autosar_update(prefix, &[c]) ^ 0xFF == received)
        .ok_or(Error::BadCrc { id, computed: crc8_autosar_update(prefix, &[low]) ^ 0xFF, received })
}

/// Checks a rolling counter of one sender, frame after frame.
///
/// A counter that advances by 1 is fresh. One that advances by 2..=`1 + max_lost` is accepted with
/// `max_lost` frames reported lost; one that does not advance is a repeat (or a stuck sender) and is
/// rejected; one *behind* the last (by 1 up to half the counter's range: an old frame arriving late)
/// is stale and rejected without re-synchronising, so the next frame in sequence is still taken; a
/// jump forward beyond the allowed losses is rejected and the checker re-synchronises on it, so the
/// next frame in sequence after it is accepted again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SequenceChecker {
    last: Option<u8>,
    modulus: u16,
    max_lost: u8,
}

/// What a fresh frame's counter said.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Fresh {
    /// Frames lost since the previous accepted one (0 in normal operation).
    pub lost: u8,
}

impl SequenceChecker {
    /// A checker for an 8-bit counter (the master's cycle counter) allowing `max_lost` lost frames.
    pub const fn new_u8(max_lost: u8) -> Self {
        Self { last: None, modulus: 256, max_lost }
    }

    /// A checker for a 4-bit counter (the state frame's) allowing `max_lost` lost frames.
    pub const fn new_u4(max_lost: u8) -> Self {
        Self { last: None, modulus: 16, max_lost: if max_lost > 14 { 14 } else { max_lost } }
    }

    /// Forgets the history: the next counter is accepted whatever it is.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// The last accepted counter.
    pub const fn last(&self) -> Option<u8> {
        self.last
    }

    /// Checks `counter` of frame `id`.
    ///
    /// # Errors
    /// [`Error::CounterRepeated`], [`Error::Stale`] or [`Error::CounterJump`]; [`Error::OutOfRange`]
    /// if `counter` does not fit the counter's width.
    pub fn check(&mut self, id: u16, counter: u8) -> Result<Fresh, Error> {
        if u16::from(counter) >= self.modulus {
            return Err(Error::OutOfRange { field: "counter" });
        }
        let Some(last) = self.last else {
            self.last = Some(counter);
            return Ok(Fresh { lost: 0 });
        };
        let delta = (u16::from(counter) + self.modulus - u16::from(last)) % self.modulus;
        if delta == 0 {
            return Err(Error::CounterRepeated { id, counter });
        }
        let expected = ((u16::from(last) + 1) % self.modulus) as u8;
        if delta > self.modulus / 2 {
            return Err(Error::Stale { id, expected, received: counter });
        }
        self.last = Some(counter);
        if delta <= u16::from(self.max_lost) + 1 {
            Ok(Fresh { lost: (delta - 1) as u8 })
        } else {
            Err(Error::CounterJump { id, expected, received: counter })
        }
    }
}

/// Checks that a state reply answers the current cycle: the cycle counter it answers (the 8 bits
/// recovered by [`recover_cycle_counter`]) must equal the counter of the current cycle frame.
///
/// # Errors
/// [`Error::Stale`] otherwise.
pub fn check_reply_fresh(id: u16, cycle_counter: u8, reply_counter: u8) -> Result<(), Error> {
    if reply_counter == cycle_counter {
        Ok(())
    } else {
        Err(Error::Stale { id, expected: cycle_counter, received: reply_counter })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crc::crc8_autosar;

    #[test]
    fn crc_covers_identifier() {
        let p = [0u8, 1, 2, 3];
        assert_ne!(crc(0x101, &p), crc(0x102, &p));
        assert_eq!(crc(0x101, &p), crc8_autosar(&[0x01, 0x01, 1, 2, 3]));
        let mut q = p;
        fill(0x101, &mut q);
        assert_eq!(verify(0x101, &q), Ok(()));
        q[2] ^= 0x10;
        assert!(matches!(verify(0x101, &q), Err(Error::BadCrc { .. })));
    }

    #[test]
    fn state_crc_binds_the_whole_cycle_counter() {
        let mut p = [0u8, 0x2A, 0, 0x80, 1, 0xE0, 0x0F, 4];
        for c in 0..=255u8 {
            p[1] = (p[1] & 0xF0) | (c & 0x0F);
            fill_state(0x103, &mut p, c);
            assert_eq!(recover_cycle_counter(0x103, &p, c & 0x0F), Ok(c), "counter {c}");
            // Every other cycle with the same low bits (16, 32, … 240 cycles away) fails.
            for k in 1..16u8 {
                let other = c.wrapping_add(k << 4);
                assert_ne!(state_crc(0x103, &p, other), p[0], "{c} vs {other}");
            }
        }
        fill_state(0x103, &mut p, 0x35);
        p[3] ^= 0x04;
        assert!(matches!(recover_cycle_counter(0x103, &p, 5), Err(Error::BadCrc { .. })));
        assert!(recover_cycle_counter(0x103, &[], 0).is_err());
    }

    #[test]
    fn sequence() {
        let mut s = SequenceChecker::new_u8(1);
        assert_eq!(s.check(1, 254), Ok(Fresh { lost: 0 }));
        assert_eq!(s.check(1, 255), Ok(Fresh { lost: 0 }));
        assert_eq!(s.check(1, 1), Ok(Fresh { lost: 1 }));
        assert_eq!(s.check(1, 1), Err(Error::CounterRepeated { id: 1, counter: 1 }));
        assert_eq!(s.check(1, 9), Err(Error::CounterJump { id: 1, expected: 2, received: 9 }));
        assert_eq!(s.check(1, 10), Ok(Fresh { lost: 0 }));
        // An old frame, three behind: stale, and the sequence is kept (11 is still next).
        assert_eq!(s.check(1, 7), Err(Error::Stale { id: 1, expected: 11, received: 7 }));
        assert_eq!(s.check(1, 11), Ok(Fresh { lost: 0 }));
        // Half the range ahead is a jump; 129 ahead is behind by 127: stale.
        assert_eq!(s.check(1, 11 + 127), Err(Error::CounterJump { id: 1, expected: 12, received: 138 }));
        assert_eq!(s.check(1, 138u8.wrapping_add(129)), Err(Error::Stale { id: 1, expected: 139, received: 11 }));
        let mut t = SequenceChecker::new_u4(0);
        assert_eq!(t.check(1, 15), Ok(Fresh { lost: 0 }));
        assert_eq!(t.check(1, 0), Ok(Fresh { lost: 0 }));
        assert!(t.check(1, 16).is_err());
        assert_eq!(check_reply_fresh(1, 0x23, 0x23), Ok(()));
        assert!(check_reply_fresh(1, 0x23, 0x22).is_err());
        // 16 cycles old: the same 4-bit field, another cycle.
        assert_eq!(check_reply_fresh(1, 0x23, 0x13), Err(Error::Stale { id: 1, expected: 0x23, received: 0x13 }));
    }
}
