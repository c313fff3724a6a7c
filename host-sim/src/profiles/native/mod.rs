//! armbus' own drive profile (`docs/protocol.md`).
//!
//! * [`master`]: the firmware's native `Master` as the host's loops drive it.
//!
//! Its simulated drive and node are still `crate::sim::drive::native` and `crate::sim::node`, its
//! rig `crate::rig::Rig`.

pub mod master;
