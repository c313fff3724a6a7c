//! # armbus-protocol
//!
//! The wire format of the armbus joint bus, its end-to-end protection, the drive state machine and
//! parameter table, and a bus timing model, for CAN classic and CAN FD. `docs/protocol.md` is the
//! specification; this crate implements it and is the single source of the DBC file.
//!
//! * [`id`]: identifiers (function code + node id) and their priorities.
//! * [`wire`]: zero-copy views and `Repr`s of every frame; [`Message`] over all of them, with
//!   conversion to and from any [`embedded_can::Frame`] or [`FdFrame`].
//! * [`fixed`]: fixed-point encodings (power-of-two LSBs, saturating, NaN-refusing, exact decoding).
//! * [`e2e`]: CRC-8/AUTOSAR over identifier and payload, rolling counters.
//! * [`node`], [`params`]: drive state machine, fault codes, the typed parameter table.
//! * [`layout`]: what depends on the joint count and bus kind.
//! * [`timing`]: exact and worst-case frame lengths with real stuff bits, bus load, response-time
//!   analysis, and the [`timing::budget()`] report behind `armbus budget`.
//! * [`dbc`]: the DBC file generated from the same definitions.
//! * [`damiao`]: a second drive profile, Damiao motors in MIT mode (the OpenArm arm's), `docs/damiao.md`.
//! * [`canopen`]: CANopen frames and the CiA 402 drive profile's objects and state machine (the
//!   third profile's first part, `docs/cia402.md`).
//!
//! `no_std`, no allocator, no panics on any input.
#![no_std]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

pub mod bits;
pub mod canopen;
pub mod crc;
pub mod damiao;
pub mod dbc;
pub mod e2e;
mod error;
pub mod fixed;
pub mod frame;
pub mod id;
pub mod layout;
mod macros;
pub mod node;
pub mod params;
pub mod timing;
pub mod wire;

pub use error::Error;
pub use frame::{FdFrame, Message, RawFrame};
pub use id::{FrameId, NodeId, Target, MAX_NODES};
pub use layout::{BusKind, Layout};
