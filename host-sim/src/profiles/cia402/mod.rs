//! The CiA 402 profile (`docs/cia402.md`): servo drives on CANopen.
//!
//! * [`drive`]: a simulated CiA 402 drive and its object dictionary.
//! * [`node`]: [`node::Cia402Node`], the drives and the arm on the simulator's side.
//! * [`master`]: the firmware's `Cia402Master` as the host's loops drive it.
//! * [`rig`]: a scenario on this profile put together ([`rig::Cia402Rig`]).

pub mod drive;
pub mod master;
pub mod node;
pub mod rig;
