//! Buses and transports: how frames move between the master and the drives.
//!
//! * [`inproc`]: the deterministic in-process bus (ideal or bit-timed) with [`faults`] injection.
//! * [`transport`]: the [`transport::Transport`] trait of two-program runs, its in-process pair
//!   and the SocketCAN adapter.
//! * [`lockstep`]: the two sides of a run over a transport, in lockstep or in real time; the
//!   marker frames ([`marker`]) and the cycle statistics ([`stats`]).
//! * [`twoproc`]: `armbus sim` and `armbus control` as library functions.

pub mod faults;
pub mod inproc;
pub mod lockstep;
pub mod marker;
pub mod realtime;
pub mod stats;
pub mod transport;
pub mod twoproc;
