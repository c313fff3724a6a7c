//! The Damiao profile's conformance (`armbus conformance --profile damiao`, `docs/damiao.md`), over
//! the framework of [`crate::conformance`]:
//!
//! - [`served`]: the simulated motors it serves ([`ServedMotors`], [`serve_damiao`],
//!   [`VirtualMotorBus`]).
//! - [`drive`]: the bench-safe checks of one motor ([`check_motor`]).
//! - [`master`]: the checks of a master, session by session on a virtual clock
//!   ([`check_damiao_master`]).
//! - [`doubles`]: the broken masters with which the suite is itself tested.

use armbus_protocol::RawFrame;

use crate::bus::lockstep_damiao::PlayedMaster;
use crate::conformance::SteppedMaster;

pub mod doubles;
pub mod drive;
pub mod master;
pub mod served;

pub use doubles::{DamiaoMasterQuirk, Quirked};
pub use drive::{check_motor, CHECK_KD_NM_S_RAD, CHECK_TIMEOUT_UNITS};
pub use master::{check_damiao_master, DamiaoMasterPort, CHECK_PERIODS_US, HELD_POSE};
pub use served::{serve_damiao, ServedMotors, VirtualMotorBus, SERVED_INERTIA_KG_M2, SERVED_VISCOUS_NM_S_RAD};

/// Every played master ([`PlayedMaster`]: the firmware's Damiao and CiA 402 masters, of
/// `crate::bus::lockstep_damiao`) is stepped by the checker's clock.
impl<M: PlayedMaster> SteppedMaster for M {
    fn start_cycle(&mut self, now_us: u64) -> Vec<RawFrame> {
        PlayedMaster::start_cycle(self, now_us);
        let mut ob = crate::bus::lockstep::Outbox::default();
        self.flush(&mut ob);
        ob.0
    }
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        PlayedMaster::handle_frame(self, now_us, f);
    }
    fn end_cycle(&mut self, now_us: u64) {
        PlayedMaster::end_cycle(self, now_us);
    }
    fn request_stop(&mut self) {
        PlayedMaster::request_stop(self);
    }
}
