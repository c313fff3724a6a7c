//! The native profile (the armbus protocol, `docs/protocol.md`): its own parts.

pub mod conformance;
