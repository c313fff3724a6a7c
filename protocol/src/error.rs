//! The one error type of the protocol crate.

/// Why a frame could not be parsed or a value could not be encoded.
///
/// Every failure of every decoder is one of these; no input makes a decoder panic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Error {
    /// A 29-bit identifier: the joint bus uses 11-bit identifiers only.
    ExtendedId {
        /// The identifier.
        id: u32,
    },
    /// A remote (RTR) frame: the joint bus uses none.
    RemoteFrame {
        /// The identifier.
        id: u16,
    },
    /// The identifier belongs to no frame of the protocol (or to a node id outside 1..=31, or to a
    /// cycle frame index the bus layout does not have).
    UnknownId {
        /// The identifier.
        id: u16,
    },
    /// The payload length is not the one the specification gives for this identifier.
    WrongLength {
        /// The identifier.
        id: u16,
        /// The length required.
        expected: u8,
        /// The length received.
        actual: u8,
    },
    /// A frame that must be CAN FD arrived as classic CAN, or the other way round.
    WrongFormat {
        /// The identifier.
        id: u16,
        /// `true` if the specification requires an FD frame here.
        fd_required: bool,
    },
    /// The end-to-end CRC-8 does not match identifier and payload.
    BadCrc {
        /// The identifier.
        id: u16,
        /// The CRC computed over identifier and payload.
        computed: u8,
        /// The CRC carried in the frame.
        received: u8,
    },
    /// The rolling counter did not advance: a repeated frame or a stuck sender.
    CounterRepeated {
        /// The identifier.
        id: u16,
        /// The counter value received twice.
        counter: u8,
    },
    /// The rolling counter jumped by more than the allowed number of lost frames.
    CounterJump {
        /// The identifier.
        id: u16,
        /// The counter expected next.
        expected: u8,
        /// The counter received.
        received: u8,
    },
    /// A reply to another cycle than the current one, or a cycle frame whose counter is behind
    /// the last accepted one (an old frame).
    Stale {
        /// The identifier.
        id: u16,
        /// The cycle counter (modulo the reply counter's range) expected.
        expected: u8,
        /// The counter received.
        received: u8,
    },
    /// A field holds a value the specification does not define (an unknown enumeration value, a
    /// reserved field that is not zero).
    BadField {
        /// The identifier.
        id: u16,
        /// The field's name as in `docs/protocol.md`.
        field: &'static str,
        /// The raw value found.
        value: u32,
    },
    /// A value to encode is NaN or infinite; nothing was encoded.
    NonFinite {
        /// The field's name.
        field: &'static str,
    },
    /// A value to encode lies outside the range the field or parameter allows.
    OutOfRange {
        /// The field's name.
        field: &'static str,
    },
    /// The bus layout is not one the protocol supports (joint count 0 or above 31, a frame that would
    /// not fit).
    BadLayout,
    /// The buffer given to an encoder is shorter than the frame.
    BufferTooSmall,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Error::ExtendedId { id } => write!(f, "29-bit identifier {id:#x} is not used on the joint bus"),
            Error::RemoteFrame { id } => write!(f, "remote frame on {id:#05x} is not used on the joint bus"),
            Error::UnknownId { id } => write!(f, "identifier {id:#05x} belongs to no frame of the protocol"),
            Error::WrongLength { id, expected, actual } => {
                write!(f, "frame {id:#05x}: length {actual} bytes, the specification requires {expected}")
            }
            Error::WrongFormat { id, fd_required } => write!(
                f,
                "frame {id:#05x}: must be {}",
                if fd_required { "a CAN FD frame" } else { "a classic CAN frame" }
            ),
            Error::BadCrc { id, computed, received } => {
                write!(f, "frame {id:#05x}: end-to-end CRC {received:#04x} does not match the computed {computed:#04x}")
            }
            Error::CounterRepeated { id, counter } => {
                write!(f, "frame {id:#05x}: counter {counter} repeated (lost update or stuck sender)")
            }
            Error::CounterJump { id, expected, received } => {
                write!(f, "frame {id:#05x}: counter jumped to {received}, expected {expected}")
            }
            Error::Stale { id, expected, received } => {
                write!(f, "frame {id:#05x}: stale (counter {received} of another cycle; expected {expected})")
            }
            Error::BadField { id, field, value } => {
                write!(f, "frame {id:#05x}: field `{field}` holds undefined value {value:#x}")
            }
            Error::NonFinite { field } => write!(f, "`{field}` is NaN or infinite; not encoded"),
            Error::OutOfRange { field } => write!(f, "`{field}` is out of range"),
            Error::BadLayout => write!(f, "unsupported bus layout (joints must be 1..=31)"),
            Error::BufferTooSmall => write!(f, "buffer too small for the frame"),
        }
    }
}

impl core::error::Error for Error {}
