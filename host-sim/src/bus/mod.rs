//! Buses and transports: how frames move between the master and the drives.
//!
//! * [`inproc`]: the deterministic in-process bus (ideal or bit-timed), with the scenario's faults
//!   ([`crate::sim::faults`]).
//! * [`transport`]: the [`transport::Transport`] trait of two-program runs, its in-process pair
//!   and the SocketCAN adapter.
//! * [`master`]: [`master::HostMaster`], the firmware master as the loops and rigs drive it (one
//!   implementation per profile, in `crate::profiles`).
//! * [`lockstep`]: the two sides of a run over a transport in lockstep, with the marker frames
//!   ([`crate::formats::marker`]), one loop each over [`master::HostMaster`] and
//!   [`crate::sim::node::SimulatedNode`], whatever the profile (the simulator plays the bus, or
//!   its drives' frames go straight out: [`lockstep::LockstepBus`]); [`realtime`]: the same in
//!   real time; [`stats`]: the cycle statistics.

/// The master's deadline before the end of a period, µs (protocol §3.3, `compute`): on the timed
/// in-process bus and in real time.
pub const COMPUTE_US: u64 = 100;

pub mod inproc;
pub mod lockstep;
pub mod master;
pub mod realtime;
pub mod stats;
pub mod transport;
