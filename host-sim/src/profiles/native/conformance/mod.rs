//! The native profile's conformance (`armbus conformance --role drive|master`, `docs/protocol.md`),
//! over the framework of [`crate::conformance`]:
//!
//! - [`drive`]: the checker plays the master against one drive ([`check_drive`]).
//! - [`master`]: the checker plays every drive against a master ([`check_master`]), over sessions
//!   in which it starts and stops the master ([`check_sessions`] on any session bus).
//! - [`virtual_master`]: the firmware master on a virtual clock ([`VirtualMaster`]).
//! - [`doubles`]: [`QuirkDrive`], the simulated drive optionally broken (or slowed) by a
//!   [`Quirk`], which [`serve_drive`] puts on a bus in real time and [`VirtualDriveBus`] runs on
//!   a virtual clock; [`MasterQuirk`] breaks the firmware master, one rule at a time. The checkers do
//!   not depend on them.

pub mod doubles;
pub mod drive;
pub mod master;
pub mod virtual_master;

pub use doubles::{serve_drive, MasterQuirk, Quirk, QuirkDrive, VirtualDriveBus};
pub use drive::{check_drive, plan, CHECK_PERIOD_US, CHECK_TORQUE_LIMIT_NM, CHECK_TORQUE_NM};
pub use master::{check_master, check_sessions, MasterCheckOptions};
pub use virtual_master::VirtualMaster;
