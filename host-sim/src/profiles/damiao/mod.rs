//! The Damiao MIT profile (`docs/damiao.md`): the OpenArm arm's motors.
//!
//! * [`motor`]: a simulated Damiao motor in MIT mode (frames in, state replies and a torque out).
//! * [`node`]: [`node::MotorNode`], the motors and the arm on the simulator's side.
//! * [`master`]: the firmware's `DamiaoMaster` as the host's loops drive it.
//! * [`rig`]: a scenario on this profile put together ([`rig::DamiaoRig`]).

pub mod master;
pub mod motor;
pub mod node;
pub mod rig;
