//! The simulated side of the bus: the arm and its joint drives.
//!
//! * [`plant`]: the arm's rigid-body dynamics, integrated by RK4 (torques in, joint state out).
//! * [`drive`]: a simulated joint drive (frames in, frames and a joint torque out).
//! * [`node`]: the simulator node: every drive and the arm behind one bus port, and the recorder.
//! * [`rig`]: the firmware master, the node and the in-process bus in lockstep, one period a step.
//! * [`assemble`]: a scenario becomes a rig (the arm, the layout, the controller, the drives).
//! * [`summary`]: the parts of `summary.json`: the master's counters, the simulator's record.
//! * [`rand`]: the seeded generator of noise, faults, fuzz and soak.

pub mod assemble;
pub mod drive;
pub mod node;
pub mod plant;
pub mod rand;
pub mod rig;
pub mod summary;
