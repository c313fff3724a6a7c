//! Protocol conformance: `armbus conformance --bus IFACE --role drive|master`. Each rule reports
//! pass or fail with the section of `docs/protocol.md` it checks.
//!
//! - [`drive`]: the checker plays the master against one drive ([`check_drive`]).
//! - [`master`]: the checker plays every drive against a master ([`check_master`]), over sessions
//!   in which it starts and stops the master.
//! - [`damiao`]: the Damiao profile: [`serve_damiao`] puts simulated Damiao motors on a bus.
//! - [`cia402`]: the CiA 402 profile: [`serve_cia402`] puts simulated CiA 402 drives on a bus.
//! - [`doubles`]: [`QuirkDrive`], the simulated drive optionally broken (or slowed) by a
//!   [`Quirk`], which [`serve_drive`] puts on a bus in real time and [`VirtualDriveBus`] runs on
//!   a virtual clock; [`MasterQuirk`] breaks the firmware master, one rule at a time. The checkers do
//!   not depend on them.
//!
//! The suite is itself tested (`tests/conformance/`): every broken test double fails exactly its
//! matching check.

use armbus_protocol::RawFrame;
use serde::Serialize;

use crate::bus::master::HostMaster as PlayedMaster;

pub mod cia402;
pub mod cia402_master;
pub mod damiao;
pub mod damiao_master;
pub mod doubles;
pub mod drive;
pub mod master;
pub mod virtual_clock;

pub use cia402::{check_cia402_drive, serve_cia402, ServedDrives, VirtualCia402Bus};
pub use damiao::{check_motor, serve_damiao, VirtualMotorBus};
pub use doubles::{serve_drive, MasterQuirk, Quirk, QuirkDrive, VirtualDriveBus};
pub use drive::{check_drive, plan, CHECK_PERIOD_US, CHECK_TORQUE_LIMIT_NM, CHECK_TORQUE_NM, MAX_DEADLINE_US};
pub use master::{check_master, check_sessions, MasterCheckOptions, MasterUnderTest, SessionBus};
pub use virtual_clock::VirtualMaster;

/// A master stepped by a checker's virtual clock: every played master ([`PlayedMaster`]) is one.
pub trait SteppedMaster {
    /// The start of a period: the frames it sends.
    fn start_cycle(&mut self, now_us: u64) -> Vec<RawFrame>;
    /// A frame from the bus.
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame);
    /// Its deadline in the period.
    fn end_cycle(&mut self, now_us: u64);
    /// Stop (the operator's stop).
    fn request_stop(&mut self);
}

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

/// One rule's result.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    /// Short name.
    pub name: &'static str,
    /// The section of `docs/protocol.md`.
    pub section: &'static str,
    /// What it checks.
    pub rule: &'static str,
    /// Passed.
    pub pass: bool,
    /// What was seen.
    pub detail: String,
}

/// The report as text: one line per rule.
pub fn report(checks: &[Check]) -> String {
    let mut s = String::new();
    for c in checks {
        s.push_str(&format!(
            "{} {:<20} {:<12} {}\n      {}\n",
            if c.pass { "PASS" } else { "FAIL" },
            c.name,
            c.section,
            c.rule,
            c.detail
        ));
    }
    let failed = checks.iter().filter(|c| !c.pass).count();
    s.push_str(&format!("{} rules, {} passed, {failed} failed\n", checks.len(), checks.len() - failed));
    s
}
