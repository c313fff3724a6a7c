//! Fixed-point encodings of physical values.
//!
//! Every physical signal on the bus is a two's-complement integer times a least significant bit (LSB)
//! that is a power of two, `value = raw · 2^lsb_exp`. Because the LSB is a power of two, decoding is
//! exact in `f32` and `f64` (a multiplication by a power of two only changes the exponent), and the
//! DBC factor is an exact decimal. Encoding rounds to the nearest raw value (ties away from zero),
//! saturates at the ends of the range and says so, and refuses NaN and infinities.

use crate::bits::BitField;
use crate::Error;

/// A scalar the codecs convert to and from: `f32` on the MCU, `f64` on the host.
pub trait Real:
    Copy
    + PartialOrd
    + core::fmt::Debug
    + core::ops::Add<Output = Self>
    + core::ops::Sub<Output = Self>
    + core::ops::Mul<Output = Self>
    + core::ops::Div<Output = Self>
{
    /// `true` unless NaN or infinite.
    fn finite(self) -> bool;
    /// `self · 2^exp`, exact unless it over- or underflows.
    fn mul_pow2(self, exp: i32) -> Self;
    /// Rounds to the nearest integer, ties away from zero, saturating at the ends of `i64`.
    fn round_i64(self) -> i64;
    /// Rounds toward −∞, saturating at the ends of `i64`.
    fn floor_i64(self) -> i64;
    /// The value of an integer (exact for the field widths used here, at most 32 bits in `f64`,
    /// 24 bits in `f32`).
    fn from_i64(v: i64) -> Self;
    /// Conversion to `f64`, for reports.
    fn to_f64(self) -> f64;
    /// The nearest value of an `f64` constant (a range end of a linear encoding).
    fn from_f64(v: f64) -> Self;
    /// Rounds toward zero (C's cast to an integer), saturating at the ends of `i64`.
    fn trunc_i64(self) -> i64;
}

impl Real for f32 {
    fn finite(self) -> bool {
        self.is_finite()
    }
    fn mul_pow2(self, exp: i32) -> Self {
        libm::scalbnf(self, exp)
    }
    fn round_i64(self) -> i64 {
        libm::roundf(self) as i64
    }
    fn floor_i64(self) -> i64 {
        libm::floorf(self) as i64
    }
    fn from_i64(v: i64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn trunc_i64(self) -> i64 {
        libm::truncf(self) as i64
    }
}

impl Real for f64 {
    fn finite(self) -> bool {
        self.is_finite()
    }
    fn mul_pow2(self, exp: i32) -> Self {
        libm::scalbn(self, exp)
    }
    fn round_i64(self) -> i64 {
        libm::round(self) as i64
    }
    fn floor_i64(self) -> i64 {
        libm::floor(self) as i64
    }
    fn from_i64(v: i64) -> Self {
        v as f64
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn from_f64(v: f64) -> Self {
        v
    }
    fn trunc_i64(self) -> i64 {
        libm::trunc(self) as i64
    }
}

/// A fixed-point encoding: a bit field and the exponent of its LSB.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Fixed {
    /// Where the raw integer sits in the payload.
    pub field: BitField,
    /// `value = raw · 2^lsb_exp`.
    pub lsb_exp: i8,
}

/// The result of encoding one value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Encoded {
    /// The raw integer to put on the bus.
    pub raw: i32,
    /// The value lay outside the representable range and was clamped to its nearest end.
    pub saturated: bool,
}

impl Fixed {
    /// An encoding of `field` with LSB `2^lsb_exp`.
    pub const fn new(field: BitField, lsb_exp: i8) -> Self {
        Self { field, lsb_exp }
    }

    /// The LSB in physical units, `2^lsb_exp`.
    pub fn lsb(&self) -> f64 {
        libm::scalbn(1.0, i32::from(self.lsb_exp))
    }

    /// Smallest representable value.
    pub fn min(&self) -> f64 {
        self.field.raw_min() as f64 * self.lsb()
    }

    /// Largest representable value.
    pub fn max(&self) -> f64 {
        self.field.raw_max() as f64 * self.lsb()
    }

    /// Encodes `value`: round to nearest, saturate (flagged) at the range ends.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for NaN or an infinity; nothing is encoded.
    pub fn encode<S: Real>(&self, value: S, what: &'static str) -> Result<Encoded, Error> {
        if !value.finite() {
            return Err(Error::NonFinite { field: what });
        }
        let scaled = value.mul_pow2(-i32::from(self.lsb_exp)).round_i64();
        let lo = self.field.raw_min();
        let hi = self.field.raw_max();
        let raw = scaled.clamp(lo, hi);
        Ok(Encoded { raw: raw as i32, saturated: raw != scaled })
    }

    /// Encodes `value` rounding toward −∞ (never above the value, unless it lies below the range):
    /// the damping codes, of which a drive must not get more than the law asked for (§3.4).
    /// Saturates (flagged) at the range ends.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for NaN or an infinity; nothing is encoded.
    pub fn encode_down<S: Real>(&self, value: S, what: &'static str) -> Result<Encoded, Error> {
        if !value.finite() {
            return Err(Error::NonFinite { field: what });
        }
        let scaled = value.mul_pow2(-i32::from(self.lsb_exp)).floor_i64();
        let raw = scaled.clamp(self.field.raw_min(), self.field.raw_max());
        Ok(Encoded { raw: raw as i32, saturated: raw != scaled })
    }

    /// Decodes a raw integer, exactly.
    pub fn decode<S: Real>(&self, raw: i32) -> S {
        S::from_i64(i64::from(raw)).mul_pow2(i32::from(self.lsb_exp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: Fixed = Fixed::new(BitField::signed(0, 16), -8);

    #[test]
    fn round_saturate_refuse() {
        assert_eq!(T.encode(1.0f64, "t"), Ok(Encoded { raw: 256, saturated: false }));
        assert_eq!(T.encode(-1.0f32 / 512.0, "t"), Ok(Encoded { raw: -1, saturated: false }));
        assert_eq!(T.encode(1e6f64, "t"), Ok(Encoded { raw: 32767, saturated: true }));
        assert_eq!(T.encode(-1e6f64, "t"), Ok(Encoded { raw: -32768, saturated: true }));
        assert_eq!(T.encode(f64::NAN, "t"), Err(Error::NonFinite { field: "t" }));
        assert_eq!(T.encode(f32::INFINITY, "t"), Err(Error::NonFinite { field: "t" }));
        assert_eq!(T.max(), 32767.0 / 256.0);
    }

    #[test]
    fn encode_down_never_rounds_up() {
        let d = Fixed::new(BitField::unsigned(0, 4), 3);
        assert_eq!(d.encode_down(15.99f64, "d"), Ok(Encoded { raw: 1, saturated: false }));
        assert_eq!(d.encode_down(16.0f32, "d"), Ok(Encoded { raw: 2, saturated: false }));
        assert_eq!(d.encode_down(500.0f64, "d"), Ok(Encoded { raw: 15, saturated: true }));
        assert_eq!(d.encode_down(-1.0f64, "d"), Ok(Encoded { raw: 0, saturated: true }));
        assert!(d.encode_down(f64::NAN, "d").is_err());
    }

    #[test]
    fn decode_exact() {
        for raw in [-32768, -1, 0, 1, 12345, 32767] {
            let v: f32 = T.decode(raw);
            assert_eq!(f64::from(v), f64::from(raw) / 256.0);
            assert_eq!(T.encode(v, "t").map(|e| e.raw), Ok(raw));
        }
    }
}
