//! The CiA 402 profile's conformance (`armbus conformance --profile cia402`, `docs/cia402.md`),
//! over the framework of [`crate::conformance`]:
//!
//! - [`served`]: the simulated drives it serves ([`ServedDrives`], [`serve_cia402`],
//!   [`VirtualCia402Bus`]).
//! - [`drive`]: the bench-safe checks of one drive ([`check_cia402_drive`]).
//! - [`master`]: the checks of a master, session by session on a virtual clock
//!   ([`check_cia402_master`]).
//! - [`doubles`]: the broken masters with which the suite is itself tested.

pub mod doubles;
pub mod drive;
pub mod master;
pub mod served;

pub use doubles::{Cia402MasterQuirk, Quirked};
pub use drive::{check_cia402_drive, CHECKER_NODE, CHECK_MAX_TORQUE_PERMILLE, CHECK_SYNC_MS};
pub use master::{check_cia402_master, Bench, CHECK_DRIVES, FAULT_CODE};
pub use served::{
    serve_cia402, ServedDrives, VirtualCia402Bus, SERVED_BOOT_US, SERVED_INERTIA_KG_M2, SERVED_VISCOUS_NM_S_RAD,
};
