//! Emergency frames (CiA 301 §7.2.7) on 0x080 + node: the error code (little-endian u16; 0x0000 =
//! error reset), the error register (0x1001), five manufacturer bytes.

/// An emergency frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct EmcyRepr {
    /// The error code (CiA 301 Table 21 and the device profile's; 0: no error any more).
    pub error_code: u16,
    /// The error register (object 0x1001): bit 0 generic, 1 current, 2 voltage, 3 temperature, 4
    /// communication, 5 device profile, 7 manufacturer.
    pub error_register: u8,
    /// Manufacturer-specific bytes.
    pub manufacturer: [u8; 5],
}

impl EmcyRepr {
    /// Parses the 8 bytes; `None` for another length.
    pub fn parse(payload: &[u8]) -> Option<Self> {
        match payload {
            [a, b, r, m0, m1, m2, m3, m4] => Some(Self {
                error_code: u16::from_le_bytes([*a, *b]),
                error_register: *r,
                manufacturer: [*m0, *m1, *m2, *m3, *m4],
            }),
            _ => None,
        }
    }

    /// The 8 bytes.
    pub const fn emit(&self) -> [u8; 8] {
        let [a, b] = self.error_code.to_le_bytes();
        let [m0, m1, m2, m3, m4] = self.manufacturer;
        [a, b, self.error_register, m0, m1, m2, m3, m4]
    }

    /// `true` for the error-reset (no error) frame.
    pub const fn is_reset(&self) -> bool {
        self.error_code == 0
    }
}

/// Error codes armbus names (CiA 301 / CiA 402).
pub mod code {
    /// Generic error.
    pub const GENERIC: u16 = 0x1000;
    /// Continuous over-current (CiA 402).
    pub const OVER_CURRENT: u16 = 0x2310;
    /// DC-link over-voltage.
    pub const OVER_VOLTAGE: u16 = 0x3210;
    /// Excess temperature of the device.
    pub const OVER_TEMPERATURE: u16 = 0x4210;
    /// Heartbeat (or node guarding) error: the drive lost its master.
    pub const HEARTBEAT: u16 = 0x8130;
    /// Incremental sensor 1 fault (CiA 402): the drive's encoder gives no valid reading.
    pub const ENCODER: u16 = 0x7305;
    /// A PDO not processed because of its length.
    pub const PDO_LENGTH: u16 = 0x8210;
    /// An RPDO timeout (the SYNC-driven command did not come).
    pub const RPDO_TIMEOUT: u16 = 0x8250;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_of_an_emergency() {
        let e = EmcyRepr { error_code: code::OVER_TEMPERATURE, error_register: 0x09, manufacturer: [1, 2, 3, 4, 5] };
        assert_eq!(e.emit(), [0x10, 0x42, 0x09, 1, 2, 3, 4, 5]);
        assert_eq!(EmcyRepr::parse(&e.emit()), Some(e));
        assert!(!e.is_reset());
        assert!(EmcyRepr::parse(&[0; 8]).is_some_and(|r| r.is_reset()));
        assert_eq!(EmcyRepr::parse(&[0; 7]), None);
    }
}
