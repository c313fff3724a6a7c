//! The simulator's side of a CANopen bus of CiA 402 drives (`docs/cia402.md`): [`Cia402Node`], a
//! simulated drive per joint ([`Cia402Drive`]) and the arm: a [`TickedNode`] of CiA 402 drives
//! (their loop at [`Cia402Options::loop_hz`]; boot-up, heartbeats and EMCY as time-driven frames;
//! released once every drive is in operation enabled).
//!
//! **Holding brakes**, as the joints of an industrial arm have and CiA 402 drives work them: once
//! the arm is released, a joint whose drive leaves its torque states (operation enabled, quick
//! stop active, fault reaction active: after a quick stop, a disable or a fault) is held where it
//! is, at rest ([`TickedDrive::holds_brake`]). Sensor faults apply (the drives report what the
//! faulty sensor gives, and their encoder monitoring faults on a reading no encoder gives).

use armbus_protocol::canopen::cia402::State;
use armbus_protocol::RawFrame;

use super::drive::{Cia402Drive, Cia402Options};
use crate::sim::drive::JointSense;
use crate::sim::plant::Plant;
use crate::sim::ticked::{TickedDrive, TickedNode};

/// N CiA 402 drives (nodes 1..=N, joint j on node j + 1) and the arm.
pub type Cia402Node<const N: usize> = TickedNode<Cia402Drive, N>;

impl TickedDrive for Cia402Drive {
    fn poll(&mut self, now_us: u64, sense: JointSense, out: &mut Vec<RawFrame>) {
        Cia402Drive::poll(self, now_us, sense, out);
    }
    fn receive(&mut self, now_us: u64, frame: &RawFrame, sense: JointSense, out: &mut Vec<RawFrame>) {
        Cia402Drive::receive(self, now_us, frame, sense, out);
    }
    fn torque(&mut self, now_us: u64, sense: JointSense) -> f64 {
        Cia402Drive::torque(self, now_us, sense)
    }
    fn held_torque_nm(&self) -> f64 {
        Cia402Drive::torque_nm(self)
    }
    fn enabled(&self) -> bool {
        self.state() == State::OperationEnabled
    }
    fn holds_brake(&self) -> bool {
        !self.state().torque()
    }
}

/// Drives on nodes 1..=N with rated torques `rated_mnm` (joint order), powered on at 0 with
/// `options`, the arm at rest in `plant`.
pub fn cia402_node<const N: usize>(
    plant: Plant<N>,
    rated_mnm: &[u32; N],
    options: Cia402Options,
    period_us: u64,
) -> Cia402Node<N> {
    let drives = rated_mnm
        .iter()
        .enumerate()
        .map(|(j, r)| Cia402Drive::new(j as u8 + 1, Cia402Options { rated_torque_mnm: *r, ..options }, 0))
        .collect();
    TickedNode::from_drives(plant, drives, None, options.loop_hz, period_us)
}
