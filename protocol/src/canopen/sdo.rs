//! Expedited SDO transfers (CiA 301 §7.2.4.3): the client's request on 0x600 + node, the server's
//! response on 0x580 + node, 8 bytes each: a command specifier, the index (little-endian), the
//! subindex, up to 4 data bytes. Every object armbus reads or writes on a CiA 402 drive fits in 4
//! bytes, so segmented and block transfers are not implemented (a segmented initiate is refused
//! as unknown); an abort carries a 32-bit code.

/// An object's address: index and subindex.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Address {
    /// Index, 0x0000..=0xFFFF.
    pub index: u16,
    /// Subindex.
    pub sub: u8,
}

/// Up to 4 data bytes of an expedited transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Data {
    /// The bytes, little-endian; those past `len` are 0.
    pub bytes: [u8; 4],
    /// How many are meant, 1..=4.
    pub len: u8,
}

impl Data {
    /// `len` (1..=4) bytes of `v`, little-endian.
    pub const fn of(v: u32, len: u8) -> Self {
        let len = if len == 0 {
            1
        } else if len > 4 {
            4
        } else {
            len
        };
        let mask = if len == 4 { u32::MAX } else { (1u32 << (8 * len as u32)) - 1 };
        Self { bytes: (v & mask).to_le_bytes(), len }
    }

    /// The value, unsigned.
    pub const fn value(&self) -> u32 {
        u32::from_le_bytes(self.bytes)
    }
}

/// A client's request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SdoRequest {
    /// Read an object (initiate upload, `0x40`).
    Upload(Address),
    /// Write an object, expedited with the size given (`0x23`/`0x27`/`0x2B`/`0x2F`).
    Download(Address, Data),
    /// Abort a transfer (`0x80`).
    Abort(Address, u32),
}

/// A server's response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SdoResponse {
    /// The object's value, expedited (`0x43`/`0x47`/`0x4B`/`0x4F`).
    Upload(Address, Data),
    /// The write was done (`0x60`).
    Download(Address),
    /// Refused, with the abort code (`0x80`).
    Abort(Address, u32),
}

/// Abort codes armbus uses (CiA 301 Table 22).
pub mod abort {
    /// Command specifier not valid or unknown (also: a segmented transfer, not supported here).
    pub const UNKNOWN_COMMAND: u32 = 0x0504_0001;
    /// Attempt to read a write-only object.
    pub const WRITE_ONLY: u32 = 0x0601_0001;
    /// Attempt to write a read-only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// Object does not exist in the object dictionary.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// Object cannot be mapped to the PDO.
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    /// The number and length of the objects to be mapped would exceed the PDO length.
    pub const PDO_TOO_LONG: u32 = 0x0604_0042;
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH: u32 = 0x0607_0010;
    /// Subindex does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range of parameter exceeded (written too high or too low).
    pub const RANGE: u32 = 0x0609_0030;
    /// Data cannot be transferred or stored (e.g. a store without its signature).
    pub const TRANSFER: u32 = 0x0800_0020;
    /// Data cannot be transferred or stored because of the present device state.
    pub const DEVICE_STATE: u32 = 0x0800_0022;
}

fn addr(lo: u8, hi: u8, sub: u8) -> Address {
    Address { index: u16::from_le_bytes([lo, hi]), sub }
}

fn frame(cs: u8, a: Address, d: [u8; 4]) -> [u8; 8] {
    let [lo, hi] = a.index.to_le_bytes();
    let [d0, d1, d2, d3] = d;
    [cs, lo, hi, a.sub, d0, d1, d2, d3]
}

/// The expedited command specifier bits for `len` bytes: `n` = 4 − len in bits 3..2, `e` = `s` = 1.
const fn expedited(base: u8, len: u8) -> u8 {
    base | ((4 - len) << 2) | 0x03
}

/// The data of an expedited command specifier's frame: `e` = `s` = 1 and the size in `n`.
fn expedited_data(cs: u8, d: [u8; 4]) -> Option<Data> {
    if cs & 0x03 != 0x03 {
        return None;
    }
    let len = 4 - ((cs >> 2) & 0x03);
    Some(Data { bytes: Data::of(u32::from_le_bytes(d), len).bytes, len })
}

impl SdoRequest {
    /// Parses the 8 bytes; `None` for another length or a command this subset does not have.
    pub fn parse(payload: &[u8]) -> Option<Self> {
        let [cs, lo, hi, sub, d0, d1, d2, d3] = payload else { return None };
        let a = addr(*lo, *hi, *sub);
        let d = [*d0, *d1, *d2, *d3];
        match cs >> 5 {
            2 if *cs == 0x40 => Some(Self::Upload(a)),
            1 if cs & 0x10 == 0 => expedited_data(*cs, d).map(|x| Self::Download(a, x)),
            4 if *cs == 0x80 => Some(Self::Abort(a, u32::from_le_bytes(d))),
            _ => None,
        }
    }

    /// The 8 bytes.
    pub fn emit(&self) -> [u8; 8] {
        match *self {
            Self::Upload(a) => frame(0x40, a, [0; 4]),
            Self::Download(a, d) => frame(expedited(0x20, d.len.clamp(1, 4)), a, d.bytes),
            Self::Abort(a, code) => frame(0x80, a, code.to_le_bytes()),
        }
    }
}

impl SdoResponse {
    /// Parses the 8 bytes; `None` for another length or a response this subset does not have.
    pub fn parse(payload: &[u8]) -> Option<Self> {
        let [cs, lo, hi, sub, d0, d1, d2, d3] = payload else { return None };
        let a = addr(*lo, *hi, *sub);
        let d = [*d0, *d1, *d2, *d3];
        match cs >> 5 {
            2 if cs & 0x10 == 0 => expedited_data(*cs, d).map(|x| Self::Upload(a, x)),
            3 if *cs == 0x60 => Some(Self::Download(a)),
            4 if *cs == 0x80 => Some(Self::Abort(a, u32::from_le_bytes(d))),
            _ => None,
        }
    }

    /// The 8 bytes.
    pub fn emit(&self) -> [u8; 8] {
        match *self {
            Self::Upload(a, d) => frame(expedited(0x40, d.len.clamp(1, 4)), a, d.bytes),
            Self::Download(a) => frame(0x60, a, [0; 4]),
            Self::Abort(a, code) => frame(0x80, a, code.to_le_bytes()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CW: Address = Address { index: 0x6040, sub: 0 };

    #[test]
    fn bytes_of_expedited_transfers() {
        // Write controlword 0x000F (2 bytes): 2B 40 60 00 0F 00 00 00.
        let w = SdoRequest::Download(CW, Data::of(0x0F, 2));
        assert_eq!(w.emit(), [0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00, 0x00, 0x00]);
        assert_eq!(SdoRequest::parse(&w.emit()), Some(w));
        // Read the device type: 40 00 10 00 ..., answered 43 00 10 00 92 01 02 00 (402, servo).
        let r = SdoRequest::Upload(Address { index: 0x1000, sub: 0 });
        assert_eq!(r.emit(), [0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0]);
        let a = SdoResponse::Upload(Address { index: 0x1000, sub: 0 }, Data::of(0x0002_0192, 4));
        assert_eq!(a.emit(), [0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]);
        assert_eq!(SdoResponse::parse(&a.emit()), Some(a));
        // A 1-byte value (modes of operation = 10): 2F 60 60 00 0A.
        let m = SdoRequest::Download(Address { index: 0x6060, sub: 0 }, Data::of(10, 1));
        assert_eq!(m.emit(), [0x2F, 0x60, 0x60, 0x00, 0x0A, 0, 0, 0]);
        // Write acknowledged; an abort with its code.
        assert_eq!(SdoResponse::Download(CW).emit(), [0x60, 0x40, 0x60, 0x00, 0, 0, 0, 0]);
        let ab = SdoResponse::Abort(Address { index: 0x6041, sub: 0 }, abort::READ_ONLY);
        assert_eq!(ab.emit(), [0x80, 0x41, 0x60, 0x00, 0x02, 0x00, 0x01, 0x06]);
        assert_eq!(SdoResponse::parse(&ab.emit()), Some(ab));
        // Segmented initiates (e = 0), toggled segments and short frames are refused.
        assert_eq!(SdoRequest::parse(&[0x21, 0x40, 0x60, 0, 4, 0, 0, 0]), None);
        assert_eq!(SdoResponse::parse(&[0x41, 0x08, 0x10, 0, 9, 0, 0, 0]), None);
        assert_eq!(SdoRequest::parse(&[0x40, 0x40, 0x60]), None);
        // Bytes past the size are not part of the value.
        let p = SdoRequest::parse(&[0x2F, 0x60, 0x60, 0x00, 0x0A, 0xAA, 0xBB, 0xCC]);
        assert_eq!(p, Some(SdoRequest::Download(Address { index: 0x6060, sub: 0 }, Data::of(10, 1))));
    }

    #[test]
    fn any_bytes_parse_without_a_panic() {
        let mut x = 0x1234_5678u32;
        for _ in 0..100_000 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            let b = [(x >> 24) as u8, x as u8, (x >> 8) as u8, 0, (x >> 16) as u8, 1, 2, 3];
            if let Some(r) = SdoRequest::parse(&b) {
                assert_eq!(SdoRequest::parse(&r.emit()), Some(r));
            }
            if let Some(r) = SdoResponse::parse(&b) {
                assert_eq!(SdoResponse::parse(&r.emit()), Some(r));
            }
        }
    }
}
