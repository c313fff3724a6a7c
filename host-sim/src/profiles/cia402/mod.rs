//! The CiA 402 profile (CANopen, `docs/cia402.md`): its own parts.

pub mod conformance;
