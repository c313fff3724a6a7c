//! Protocol conformance, written once for every drive profile: `armbus conformance --bus IFACE
//! --role drive|master [--profile P]`. Each rule reports pass or fail with the section of the
//! profile's document it checks.
//!
//! What is here does not know a profile; a profile's own parts (its rules, the drives it serves, the
//! scripts the checker plays, its broken doubles) are in `crate::profiles::<name>::conformance`.
//!
//! - [`Check`] and [`report`]: one rule's result, the report as text; [`Rules`] collects them.
//! - [`served`]: a simulated drive that a bus is served with ([`ServedDrive`]), the real-time serve
//!   loop ([`serve`]) and the same drive on a virtual clock ([`VirtualBus`]).
//! - [`played`]: the checker playing a profile's drives against a master stepped by its clock
//!   ([`SteppedMaster`]), one scripted session at a time ([`Script`], [`play`]).
//! - [`session`]: a master under test started and stopped per session on a real bus
//!   ([`MasterUnderTest`], [`SessionBus`], [`WallClock`]).
//! - [`probe`]: what every drive checker does on its bus: a frame out, the answers within a window.
//! - [`doubles`]: what every broken test double says of itself ([`Double`]): the rule it must fail.
//!
//! In: frames from a [`crate::bus::transport::Transport`] or a stepped master; out: [`Check`]s.
//! The suite is itself tested (`tests/conformance/`, `host-sim/tests/*_master.rs`): every broken
//! test double fails exactly its matching check.

use crate::bus::master::HostMaster;
use armbus_protocol::RawFrame;
use serde::Serialize;

pub mod doubles;
pub mod played;
pub mod probe;
pub mod served;
pub mod session;

pub use doubles::{parse_quirk, Double};
pub use played::{play, Record, Script};
pub use served::{serve, ServedDrive, Shafts, Step, VirtualBus};
pub use session::{CommandMaster, MasterUnderTest, PromptedMaster, SessionBus, WallClock};

/// The longest reply deadline a drive checker accepts, µs: two of the native checker's 10 ms
/// periods, so that a frame every deadline still feeds a drive's watchdog with a period to spare.
pub const MAX_DEADLINE_US: u64 = 20_000;

/// A master stepped by a checker's virtual clock: the start of each period, the frames of the bus,
/// its deadline in the period, and the operator's stop.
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

impl Check {
    /// A rule's result.
    pub fn new(name: &'static str, section: &'static str, rule: &'static str, pass: bool, detail: String) -> Self {
        Self { name, section, rule, pass, detail }
    }
}

/// The rules' results in the order they are checked.
#[derive(Debug, Default)]
pub struct Rules(pub Vec<Check>);

impl Rules {
    /// Adds one rule's result.
    pub fn push(&mut self, name: &'static str, section: &'static str, rule: &'static str, pass: bool, detail: String) {
        self.0.push(Check::new(name, section, rule, pass, detail));
    }
}

/// The names of the rules that failed.
pub fn failed(checks: &[Check]) -> Vec<&'static str> {
    checks.iter().filter(|c| !c.pass).map(|c| c.name).collect()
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

/// Every master the host's loops drive ([`HostMaster`]: the firmware's masters of every
/// profile) is stepped by the checker's clock.
impl<M: HostMaster> SteppedMaster for M {
    fn start_cycle(&mut self, now_us: u64) -> Vec<RawFrame> {
        HostMaster::start_cycle(self, now_us);
        let mut ob = crate::bus::lockstep::Outbox::default();
        self.flush(&mut ob);
        ob.0
    }
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        HostMaster::handle_frame(self, now_us, f);
    }
    fn end_cycle(&mut self, now_us: u64) {
        HostMaster::end_cycle(self, now_us);
    }
    fn request_stop(&mut self) {
        HostMaster::request_stop(self);
    }
}
