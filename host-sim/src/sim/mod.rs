//! The simulated side of the bus: the arm and its joint drives.
//!
//! * [`plant`]: the arm's rigid-body dynamics, integrated by RK4 (torques in, joint state out).
//! * [`drive`]: a simulated joint drive (frames in, frames and a joint torque out).
//! * [`node`]: the simulator node: every drive and the arm behind one bus port, and the recorder.
//! * [`motors`]: the same for Damiao motors (the OpenArm arm's, in MIT mode).
//! * [`drives402`]: the same for CiA 402 drives on CANopen.
//! * [`faults`]: the scenario's faults injected into frames and sensors.
//! * [`rand`]: the seeded generator of noise, faults, fuzz and soak.

pub mod drive;
pub mod drives402;
pub mod faults;
pub mod motors;
pub mod node;
pub mod plant;
pub mod rand;
