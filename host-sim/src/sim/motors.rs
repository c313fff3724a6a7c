//! The simulator's side of the bus with Damiao motors (`docs/damiao.md`): a simulated motor per
//! joint ([`DamiaoMotor`]), optionally the gripper's on its own shaft ([`Rotor`]), and the arm,
//! advanced in lockstep as [`super::node::SimNode`] is for armbus' drives.
//!
//! A motor acts on a frame the moment it arrives: [`MotorNode::receive`] first moves the arm to
//! the frame's time, so the motor samples its joint and takes its new command exactly then, as a
//! real one does. Between frames the arm moves in the motors' ticks (every motor's MIT loop runs at
//! [`DamiaoOptions::loop_hz`], on one grid from power-on): each motor holds its torque from one
//! tick to the next ([`Plant::step_held`]).
//!
//! One period at t: [`MotorNode::poll`] (the brakes, a row of the recording at t), the master's
//! frames through [`MotorNode::receive`] (the bus of [`crate::bus::inproc`] delivers them at their
//! times), [`MotorNode::advance`] to t + T. Scenario time 0 is the first period in which every
//! motor is enabled; until then brakes hold the arm.
//!
//! Sensor faults of a scenario apply (the motors report what the faulty sensor gives); drive
//! faults are armbus' own codes and do not apply to these motors.

use armbus_protocol::damiao::feedback::MotorStatus;
use armbus_protocol::damiao::Motor;
use armbus_protocol::RawFrame;
use nalgebra::{SVector, Vector6};

use crate::bus::inproc::BusNode;
use crate::sim::drive::damiao::{DamiaoMotor, DamiaoOptions, Rotor};
use crate::sim::drive::JointSense;
use crate::sim::faults::{FaultInjector, SensorFault};
use crate::sim::node::{DriveFrames, Recorder, WrenchFn};
use crate::sim::plant::{Plant, PlantError};

/// The gripper's shaft: its reflected inertia, kg·m², and viscous friction, N·m·s/rad (the
/// simulation's choice; the gripper only has to hold).
pub const GRIPPER_SHAFT: (f64, f64) = (2e-3, 0.05);

/// N joint motors, the gripper's if any, and the arm.
pub struct MotorNode<const N: usize> {
    /// The motors: joint 1 first, then the gripper's.
    pub motors: Vec<DamiaoMotor>,
    /// The gripper's shaft (with a gripper motor).
    pub gripper: Option<Rotor>,
    /// The arm.
    pub plant: Plant<N>,
    /// Simulated time at the start of the present period, µs.
    pub t_us: u64,
    /// Control period, µs.
    pub period_us: u64,
    /// The first period with every motor enabled (scenario time 0), µs.
    pub t0_us: Option<u64>,
    /// The external wrench at the tool, by scenario time.
    pub wrench: WrenchFn,
    /// Sensor faults (frame faults belong to the bus).
    pub faults: FaultInjector,
    /// The trajectory recorder, when recording.
    pub recorder: Option<Recorder<N>>,
    tick_us: u64,
    /// Where the arm is in time, µs (between `t_us` and `t_us + period_us`).
    plant_us: u64,
    brakes: bool,
    error: Option<PlantError>,
    scratch: Vec<RawFrame>,
}

impl<const N: usize> MotorNode<N> {
    /// The motors `motors` (joint 1 first; one more than N: the last is the gripper's), powered on
    /// at 0 with `options`, the arm at rest in `plant`.
    pub fn new(plant: Plant<N>, motors: &[Motor], options: DamiaoOptions, period_us: u64) -> Self {
        let motors: Vec<DamiaoMotor> = motors.iter().take(N + 1).map(|m| DamiaoMotor::new(*m, options, 0)).collect();
        let gripper = (motors.len() > N).then(|| Rotor::new(GRIPPER_SHAFT.0, GRIPPER_SHAFT.1));
        Self {
            motors,
            gripper,
            plant,
            t_us: 0,
            period_us,
            t0_us: None,
            wrench: Box::new(|_| Vector6::zeros()),
            faults: FaultInjector::new(&[], N),
            recorder: None,
            tick_us: (1e6 / options.loop_hz.max(1.0)).round().max(1.0) as u64,
            plant_us: 0,
            brakes: true,
            error: None,
            scratch: Vec::with_capacity(2),
        }
    }

    /// `true` while the brakes hold the arm (not every motor enabled yet).
    pub fn braked(&self) -> bool {
        self.brakes
    }

    /// What motor `j` senses of its shaft now (a joint, or the gripper's).
    fn sense(&self, j: usize) -> JointSense {
        if j >= N {
            return self.gripper.map(|r| r.sense).unwrap_or_default();
        }
        match self.faults.sensor(self.t_us, j) {
            Some(SensorFault::Nan) => JointSense { q_rad: f64::NAN, qd_rad_s: f64::NAN },
            Some(SensorFault::Extreme) => JointSense { q_rad: 1e6, qd_rad_s: -1e6 },
            None => JointSense { q_rad: self.plant.q_rad[j], qd_rad_s: self.plant.qd_rad_s[j] },
        }
    }

    fn scenario_s(&self, us: u64) -> f64 {
        self.t0_us.map(|t0| us.saturating_sub(t0) as f64 * 1e-6).unwrap_or(0.0)
    }

    /// Moves the arm (and the gripper's shaft) to `until_us` in the motors' ticks.
    fn move_to(&mut self, until_us: u64) -> Result<(), PlantError> {
        let tick = self.tick_us;
        while self.plant_us < until_us {
            let now = self.plant_us;
            let end = ((now / tick + 1) * tick).min(until_us);
            let mut tau = SVector::<f64, N>::zeros();
            for j in 0..self.motors.len() {
                let sense = self.sense(j);
                if let Some(m) = self.motors.get_mut(j) {
                    let t = m.torque(now, sense);
                    if let Some(x) = tau.get_mut(j) {
                        *x = t;
                    }
                }
            }
            let dt = (end - now) as f64 * 1e-6;
            if !self.brakes {
                self.plant.t_s = self.scenario_s(now);
                let w = &self.wrench;
                self.plant.step_held(dt, &tau, &|ts| w(ts))?;
                let grip = self.motors.get(N).map_or(0.0, DamiaoMotor::held_torque_nm);
                if let Some(r) = self.gripper.as_mut() {
                    r.step(grip, dt);
                }
            }
            self.plant_us = end;
        }
        Ok(())
    }

    /// Step 1 of a period: releases the brakes once every motor is enabled, records a row at t.
    pub fn poll(&mut self) -> DriveFrames {
        let t = self.t_us;
        if self.brakes && !self.motors.is_empty() && self.motors.iter().all(|m| m.status() == MotorStatus::Enabled) {
            self.brakes = false;
            self.t0_us = Some(t);
            self.faults.t0_us = Some(t);
        }
        if !self.brakes {
            let rel = self.scenario_s(t);
            let tau = SVector::<f64, N>::from_fn(|j, _| self.motors.get(j).map_or(0.0, DamiaoMotor::held_torque_nm));
            if let Some(r) = self.recorder.as_mut() {
                let f = if r.rows == 0 { (self.wrench)(0.0) } else { self.plant.last_wrench };
                self.plant.t_s = rel;
                r.record(rel, &mut self.plant, &tau, &f);
            }
        }
        Vec::new()
    }

    /// Step 2: a frame reaches every motor but its sender at `now_us` (the arm moved there
    /// first); their answers.
    pub fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        if self.error.is_none() {
            if let Err(e) = self.move_to(now_us) {
                self.error = Some(e);
            }
        }
        let mut frames = Vec::new();
        for j in 0..self.motors.len() {
            if from == Some(j) {
                continue;
            }
            let sense = self.sense(j);
            let mut out = std::mem::take(&mut self.scratch);
            if let Some(m) = self.motors.get_mut(j) {
                m.receive(now_us, frame, sense, &mut out);
            }
            frames.extend(out.drain(..).map(|f| (j, f)));
            self.scratch = out;
        }
        frames
    }

    /// Step 3: moves the arm to the end of the period.
    ///
    /// # Errors
    /// When the arm's dynamics failed in this period (a singular M, a diverged state).
    pub fn advance(&mut self) -> Result<(), PlantError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let end = self.t_us + self.period_us;
        self.move_to(end)?;
        self.t_us = end;
        self.plant.t_s = self.scenario_s(end);
        Ok(())
    }

    /// `true` once the recorder has its last row.
    pub fn recording_done(&self) -> bool {
        self.recorder.as_ref().is_some_and(|r| r.done())
    }
}

impl<const N: usize> BusNode for MotorNode<N> {
    fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        MotorNode::receive(self, now_us, frame, from)
    }
    fn period_us(&self) -> u64 {
        self.period_us
    }
}
