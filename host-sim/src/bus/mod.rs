//! Buses and transports: how frames move between the master and the drives.
//!
//! * [`inproc`]: the deterministic in-process bus (ideal or bit-timed), with the scenario's faults
//!   ([`crate::sim::faults`]).
//! * [`transport`]: the [`transport::Transport`] trait of two-program runs, its in-process pair
//!   and the SocketCAN adapter.
//! * [`lockstep`]: the two sides of a run over a transport, in lockstep or in real time; the
//!   marker frames ([`crate::formats::marker`]), [`realtime`] and the cycle statistics ([`stats`]).
//! * [`lockstep_damiao`]: lockstep for the profiles whose bus the simulator plays (Damiao, CiA
//!   402); [`realtime_damiao`]: real time on the Damiao profile.

/// The master's deadline before the end of a period, µs (protocol §3.3, `compute`): on the timed
/// in-process bus and in real time.
pub const COMPUTE_US: u64 = 100;

pub mod inproc;
pub mod lockstep;
pub mod lockstep_damiao;
pub mod realtime;
pub mod realtime_damiao;
pub mod stats;
pub mod transport;
