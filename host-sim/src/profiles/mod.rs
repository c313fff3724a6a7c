//! The drive profiles, one folder each: what is the profile's own and nothing else.
//!
//! * [`native`]: armbus' own protocol (`docs/protocol.md`).
//! * [`damiao`]: Damiao motors in MIT mode, the OpenArm arm's (`docs/damiao.md`).
//! * [`cia402`]: CiA 402 servo drives on CANopen (`docs/cia402.md`).
//!
//! A profile's folder holds its simulated drive or motor, how the simulator's node plays it
//! ([`crate::sim::ticked::TickedDrive`]), its firmware master as the host drives it
//! ([`crate::bus::master::HostMaster`]) and its rig glue ([`crate::rig::profile::HostProfile`]).
//! In: the shared wings (`sim`, `bus`, `rig`, `formats`); out: rigs, nodes and masters for the
//! runs and the command line.

pub mod cia402;
pub mod damiao;
pub mod native;
