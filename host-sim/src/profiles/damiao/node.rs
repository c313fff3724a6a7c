//! The simulator's side of the bus with Damiao motors (`docs/damiao.md`): [`MotorNode`], a
//! simulated motor per joint ([`DamiaoMotor`]), optionally the gripper's on its own shaft
//! ([`Rotor`]), and the arm: a [`TickedNode`] of Damiao motors (each motor's MIT loop runs at
//! [`DamiaoOptions::loop_hz`]; no time-driven frames; released once every motor is enabled).

use armbus_protocol::damiao::feedback::MotorStatus;
use armbus_protocol::damiao::Motor;
use armbus_protocol::RawFrame;

use super::motor::{DamiaoMotor, DamiaoOptions};
use crate::sim::drive::train::Rotor;
use crate::sim::drive::JointSense;
use crate::sim::plant::Plant;
use crate::sim::ticked::{TickedDrive, TickedNode};

/// The gripper's shaft: its reflected inertia, kg·m², and viscous friction, N·m·s/rad (the
/// simulation's choice; the gripper only has to hold).
pub const GRIPPER_SHAFT: (f64, f64) = (2e-3, 0.05);

/// N joint motors, the gripper's if any, and the arm.
pub type MotorNode<const N: usize> = TickedNode<DamiaoMotor, N>;

impl TickedDrive for DamiaoMotor {
    fn receive(&mut self, now_us: u64, frame: &RawFrame, sense: JointSense, out: &mut Vec<RawFrame>) {
        DamiaoMotor::receive(self, now_us, frame, sense, out);
    }
    fn torque(&mut self, now_us: u64, sense: JointSense) -> f64 {
        DamiaoMotor::torque(self, now_us, sense)
    }
    fn held_torque_nm(&self) -> f64 {
        DamiaoMotor::held_torque_nm(self)
    }
    fn enabled(&self) -> bool {
        self.status() == MotorStatus::Enabled
    }
}

/// The motors `motors` (joint 1 first; one more than N: the last is the gripper's), powered on at
/// 0 with `options`, the arm at rest in `plant`.
pub fn motor_node<const N: usize>(
    plant: Plant<N>,
    motors: &[Motor],
    options: DamiaoOptions,
    period_us: u64,
) -> MotorNode<N> {
    let motors: Vec<DamiaoMotor> = motors.iter().take(N + 1).map(|m| DamiaoMotor::new(*m, options, 0)).collect();
    let gripper = (motors.len() > N).then(|| Rotor::new(GRIPPER_SHAFT.0, GRIPPER_SHAFT.1));
    TickedNode::from_drives(plant, motors, gripper, options.loop_hz, period_us)
}
