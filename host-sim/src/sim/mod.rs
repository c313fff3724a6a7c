//! The simulated side of the bus: the arm and its joint drives.
//!
//! * [`plant`]: the arm's rigid-body dynamics, integrated by RK4 (torques in, joint state out).
//! * [`drive`]: what every simulated joint drive shares (options, the drive train's physics); each
//!   profile's drive is in its folder (`crate::profiles`).
//! * [`node`]: [`node::SimulatedNode`], the simulator's side of a bus whatever the profile (frames
//!   in, frames out, the arm moved a period at a time); the recorder.
//! * [`ticked`]: [`ticked::TickedNode`], the same for drives that act on a frame as it arrives and
//!   tick their own loop ([`ticked::TickedDrive`]: the ticked profiles implement it, in
//!   `crate::profiles`).
//! * [`faults`]: the scenario's faults injected into frames and sensors.
//! * [`rand`]: the seeded generator of noise, faults, fuzz and soak.

pub mod drive;
pub mod faults;
pub mod node;
pub mod plant;
pub mod rand;
pub mod ticked;
