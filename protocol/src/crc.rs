//! The cyclic redundancy checks the bus uses.
//!
//! * [`crc8_autosar`]: CRC-8/AUTOSAR (polynomial 0x2F, init 0xFF, no reflection, xor-out 0xFF; check
//!   value 0xDF over `"123456789"`), the end-to-end protection of every cyclic frame.
//! * [`Crc15Can`], [`CrcFd`]: the bit-serial CRCs of the CAN data link layer (ISO 11898-1), used by the
//!   timing model to build a frame's real bit sequence so that its stuff bits can be counted.

/// CRC-8/AUTOSAR over `data`, continuing from the register value `crc` (start with 0xFF).
///
/// Returns the register, not the final value: xor the result with 0xFF to finish (see
/// [`crc8_autosar`]). One lookup per byte in [`CRC8_AUTOSAR_TABLE`].
pub const fn crc8_autosar_update(mut crc: u8, mut data: &[u8]) -> u8 {
    while let [byte, rest @ ..] = data {
        crc = crc8_autosar_byte(crc ^ *byte);
        data = rest;
    }
    crc
}

/// The register after shifting the 8 bits of `x` through it (polynomial 0x2F), by table.
// A `u8` indexes a 256-entry table: always in range.
#[allow(clippy::indexing_slicing)]
const fn crc8_autosar_byte(x: u8) -> u8 {
    CRC8_AUTOSAR_TABLE[x as usize]
}

/// The register after 8 shifts from `x`, bit by bit: the definition the table is built from.
const fn crc8_autosar_bitwise_byte(mut x: u8) -> u8 {
    let mut b = 0;
    while b < 8 {
        x = if x & 0x80 != 0 { (x << 1) ^ 0x2F } else { x << 1 };
        b += 1;
    }
    x
}

/// The register after 8 bit-by-bit shifts from every byte value (polynomial 0x2F), built at compile
/// time (256 bytes of flash).
// Evaluated by the compiler over 0..256: in range by construction.
#[allow(clippy::indexing_slicing)]
pub const CRC8_AUTOSAR_TABLE: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = crc8_autosar_bitwise_byte(i as u8);
        i += 1;
    }
    t
};

/// CRC-8/AUTOSAR of `data` (init 0xFF, xor-out 0xFF).
pub const fn crc8_autosar(data: &[u8]) -> u8 {
    crc8_autosar_update(0xFF, data) ^ 0xFF
}

/// Bit-serial CRC-15/CAN (polynomial 0x4599, init 0): classic CAN's frame check sequence.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Crc15Can {
    reg: u16,
}

impl Crc15Can {
    /// A fresh register.
    pub const fn new() -> Self {
        Self { reg: 0 }
    }

    /// Shifts one bit in.
    pub fn push(&mut self, bit: bool) {
        let top = (self.reg >> 14) & 1 == 1;
        self.reg = (self.reg << 1) & 0x7FFF;
        if top ^ bit {
            self.reg ^= 0x4599;
        }
    }

    /// The 15-bit CRC sequence.
    pub const fn value(&self) -> u16 {
        self.reg
    }
}

/// Bit-serial CRC-17 or CRC-21 of CAN FD (ISO 11898-1:2015: polynomials 0x1685B and 0x102899, register
/// initialised with a one in its most significant bit).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CrcFd {
    reg: u32,
    width: u8,
    poly: u32,
}

impl CrcFd {
    /// CRC-17, used for FD payloads of up to 16 bytes.
    pub const fn crc17() -> Self {
        Self { reg: 1 << 16, width: 17, poly: 0x1685B }
    }

    /// CRC-21, used for FD payloads of more than 16 bytes.
    pub const fn crc21() -> Self {
        Self { reg: 1 << 20, width: 21, poly: 0x102899 }
    }

    /// The CRC an FD frame with `payload_len` bytes uses.
    pub const fn for_payload(payload_len: usize) -> Self {
        if payload_len <= 16 {
            Self::crc17()
        } else {
            Self::crc21()
        }
    }

    /// Width in bits (17 or 21).
    pub const fn width(&self) -> u8 {
        self.width
    }

    /// Shifts one bit in.
    pub fn push(&mut self, bit: bool) {
        let mask = (1u32 << self.width) - 1;
        let top = (self.reg >> (self.width - 1)) & 1 == 1;
        self.reg = (self.reg << 1) & mask;
        if top ^ bit {
            self.reg ^= self.poly & mask;
        }
    }

    /// The CRC sequence.
    pub const fn value(&self) -> u32 {
        self.reg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn autosar_check_value() {
        assert_eq!(crc8_autosar(b"123456789"), 0xDF);
        // AUTOSAR SWS CRC library examples.
        assert_eq!(crc8_autosar(&[0x00, 0x00, 0x00, 0x00]), 0x12);
        assert_eq!(crc8_autosar(&[0xF2, 0x01, 0x83]), 0xC2);
        assert_eq!(crc8_autosar(&[0xFF, 0xFF, 0xFF, 0xFF]), 0x6C);
        assert_eq!(crc8_autosar(&[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF]), 0x11);
    }

    #[test]
    fn crc15_check_value() {
        // CRC-15/CAN check value over "123456789" is 0x059E.
        let mut c = Crc15Can::new();
        for byte in b"123456789" {
            for k in (0..8).rev() {
                c.push((byte >> k) & 1 == 1);
            }
        }
        assert_eq!(c.value(), 0x059E);
    }
}
