//! The native profile (armbus' own joint-bus protocol, `docs/protocol.md`): what of it is its own
//! here. In: the registry's calls ([`super::Profile`]); out: its campaign and its decoder.
//!
//! * [`campaign`]: its fault campaign's cases and rig (`armbus faults`, `docs/faults.md`).
//! * [`conformance`]: its conformance rules (the drive and master checks) and broken doubles (`armbus conformance`).
//! * [`drive`]: a simulated armbus drive ([`drive::SimDrive`]).
//! * [`node`]: [`node::SimNode`], the drives and the arm on the simulator's side.
//! * [`master`]: the firmware's native `Master` as the host's loops drive it.
//! * [`rig`]: a scenario on this profile put together ([`rig::Rig`], the native period order).
//! * [`scenario`]: its rules in the scenario format and its built-in scenarios.
//! * [`soak`]: `armbus soak`, a long run of its drives under random disturbances.
//! * [`fuzz`]: its running system under `armbus fuzz`.

use armbus_protocol::Layout;

use crate::formats::candump;

pub mod campaign;
pub mod conformance;
pub mod drive;
pub mod fuzz;
pub mod master;
pub mod node;
pub mod rig;
pub mod scenario;
pub mod soak;

/// A candump log of the native bus of `layout`, as text or (`json`) JSON lines.
pub fn decode_log(layout: &Layout, text: &str, json: bool) -> (String, usize, usize) {
    if json {
        candump::decode_log_json(layout, text)
    } else {
        candump::decode_log(layout, text)
    }
}
