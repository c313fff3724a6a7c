//! The Damiao profile's conformance (`armbus conformance --profile damiao`, `docs/damiao.md`), over
//! the framework of [`crate::conformance`]:
//!
//! - [`served`]: the simulated motors it serves ([`ServedMotors`], [`serve_damiao`],
//!   [`VirtualMotorBus`]).
//! - [`drive`]: the bench-safe checks of one motor ([`check_motor`]).
//! - [`master`]: the checks of a master, session by session on a virtual clock
//!   ([`check_damiao_master`]).
//! - [`doubles`]: the broken masters with which the suite is itself tested.

pub mod doubles;
pub mod drive;
pub mod master;
pub mod served;

pub use doubles::{DamiaoMasterQuirk, Quirked};
pub use drive::{check_motor, CHECK_KD_NM_S_RAD, CHECK_TIMEOUT_UNITS};
pub use master::{check_damiao_master, DamiaoMasterPort, CHECK_PERIODS_US, HELD_POSE};
pub use served::{serve_damiao, ServedMotors, VirtualMotorBus, SERVED_INERTIA_KG_M2, SERVED_VISCOUS_NM_S_RAD};
