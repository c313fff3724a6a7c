//! Little-endian ("Intel", DBC `@1`) bit fields inside a payload.
//!
//! Bit `i` of a payload is bit `i % 8` of byte `i / 8`; a field of `len` bits starting at bit `start`
//! holds its least significant bit at `start`. This is the numbering that `docs/protocol.md` and the
//! generated DBC file use for every signal.

/// A bit field: where it starts, how long it is and whether it is two's-complement signed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BitField {
    /// Index of the least significant bit in the payload.
    pub start: u16,
    /// Length in bits, 1..=32.
    pub len: u8,
    /// Two's-complement signed (`true`) or unsigned.
    pub signed: bool,
}

impl BitField {
    /// An unsigned field.
    pub const fn unsigned(start: u16, len: u8) -> Self {
        Self { start, len, signed: false }
    }

    /// A signed (two's-complement) field.
    pub const fn signed(start: u16, len: u8) -> Self {
        Self { start, len, signed: true }
    }

    /// One past the last bit of the field.
    pub const fn end(&self) -> u16 {
        self.start + self.len as u16
    }

    /// Smallest raw value the field holds.
    pub const fn raw_min(&self) -> i64 {
        if self.signed {
            -(1i64 << (self.len - 1))
        } else {
            0
        }
    }

    /// Largest raw value the field holds.
    pub const fn raw_max(&self) -> i64 {
        if self.signed {
            (1i64 << (self.len - 1)) - 1
        } else {
            (1i64 << self.len) - 1
        }
    }

    /// The bytes the field touches: first byte index and count (at most 5 for 32 bits).
    fn window(&self) -> (usize, usize) {
        let first = usize::from(self.start / 8);
        let last = usize::from((self.end() - 1) / 8);
        (first, last - first + 1)
    }

    /// Reads the field; `None` if it does not lie inside `data`.
    pub fn get(&self, data: &[u8]) -> Option<i64> {
        if self.len == 0 || self.len > 32 || usize::from(self.end()) > data.len() * 8 {
            return None;
        }
        // A little-endian window of the bytes it touches, shifted down to the field.
        let (first, n) = self.window();
        let mut word: u64 = 0;
        for (k, byte) in data.get(first..first + n)?.iter().enumerate() {
            word |= u64::from(*byte) << (8 * k);
        }
        let raw = (word >> (self.start % 8)) & ((1u64 << self.len) - 1);
        if self.signed && (raw >> (self.len - 1)) & 1 == 1 {
            Some(raw as i64 - (1i64 << self.len))
        } else {
            Some(raw as i64)
        }
    }

    /// Writes `value` into the field; `false` (and nothing written) if the field does not lie inside
    /// `data` or `value` does not fit.
    pub fn set(&self, data: &mut [u8], value: i64) -> bool {
        if self.len == 0
            || self.len > 32
            || usize::from(self.end()) > data.len() * 8
            || value < self.raw_min()
            || value > self.raw_max()
        {
            return false;
        }
        let (first, n) = self.window();
        let Some(bytes) = data.get_mut(first..first + n) else { return false };
        let shift = self.start % 8;
        let mask = ((1u64 << self.len) - 1) << shift;
        let bits = ((value as u64) << shift) & mask;
        for (k, byte) in bytes.iter_mut().enumerate() {
            let m = (mask >> (8 * k)) as u8;
            *byte = (*byte & !m) | ((bits >> (8 * k)) as u8 & m);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straddling_signed_field() {
        // 20-bit signed field at bit 16: value -2 = 0xFFFFE -> bytes 2,3 = FE FF, byte 4 low nibble = F.
        let f = BitField::signed(16, 20);
        let mut d = [0u8; 8];
        assert!(f.set(&mut d, -2));
        assert_eq!(d, [0, 0, 0xFE, 0xFF, 0x0F, 0, 0, 0]);
        assert_eq!(f.get(&d), Some(-2));
    }

    /// The bit-at-a-time definition, for comparison.
    fn reference_get(f: &BitField, data: &[u8]) -> i64 {
        let mut raw: u64 = 0;
        for k in 0..u16::from(f.len) {
            let bit = f.start + k;
            if (data[usize::from(bit / 8)] >> (bit % 8)) & 1 == 1 {
                raw |= 1 << k;
            }
        }
        if f.signed && (raw >> (f.len - 1)) & 1 == 1 {
            raw as i64 - (1i64 << f.len)
        } else {
            raw as i64
        }
    }

    #[test]
    fn window_arithmetic_matches_the_bitwise_definition() {
        // Every start and length in a 12-byte payload, signed and unsigned, with patterned data.
        let mut seed = 0x1234_5678_9ABC_DEF0u64;
        for start in 0..96u16 {
            for len in 1..=32u8 {
                if start + u16::from(len) > 96 {
                    continue;
                }
                for signed in [false, true] {
                    let f = BitField { start, len, signed };
                    let mut d = [0u8; 12];
                    for b in d.iter_mut() {
                        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                        *b = (seed >> 56) as u8;
                    }
                    assert_eq!(f.get(&d), Some(reference_get(&f, &d)), "{f:?}");
                    let before = d;
                    let v = (seed as i64).rem_euclid(f.raw_max() - f.raw_min() + 1) + f.raw_min();
                    assert!(f.set(&mut d, v));
                    assert_eq!(reference_get(&f, &d), v, "{f:?}");
                    // Bits outside the field are untouched.
                    for bit in 0..96u16 {
                        if bit < start || bit >= f.end() {
                            let (a, b) = (before[usize::from(bit / 8)], d[usize::from(bit / 8)]);
                            assert_eq!((a >> (bit % 8)) & 1, (b >> (bit % 8)) & 1, "{f:?} bit {bit}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn bounds() {
        let f = BitField::unsigned(60, 8);
        assert_eq!(f.get(&[0u8; 8]), None);
        assert!(!f.set(&mut [0u8; 8], 1));
        let g = BitField::unsigned(4, 4);
        assert!(!g.set(&mut [0u8; 1], 16));
        assert!(g.set(&mut [0u8; 1], 15));
    }
}
