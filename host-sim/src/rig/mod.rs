//! The whole system put together: the firmware master, the simulated drives and the arm on a bus.
//!
//! * [`assemble`]: a scenario becomes a rig (the arm, the layout, the controller with its law and
//!   gains, the master's configuration, the drives' options, the in-process bus and its faults).
//! * [`inproc`]: [`Rig`], master, node and the in-process bus in one process, in lockstep: one
//!   control period a step, deterministic.
//! * [`twoproc`]: the same split over a transport into `armbus sim` and `armbus control`.
//! * [`summary`]: the parts of a run's `summary.json`.
//!
//! Uses [`crate::sim`], [`crate::bus`] and [`crate::formats`]; used by the runs, the conformance
//! suite and the command line.

pub mod assemble;
pub mod inproc;
pub mod summary;
pub mod twoproc;

pub use inproc::{MasterEvent, MasterPort, Rig, COMPUTE_US};
