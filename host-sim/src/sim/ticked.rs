//! The simulator's side of a bus whose drives act on a frame the moment it arrives and run their
//! own loop between frames (the ticked profiles, `crate::profiles`): [`TickedNode`], a simulated drive per
//! joint ([`TickedDrive`], one implementation per profile in `crate::profiles`), optionally a
//! gripper's drive on its own shaft ([`Rotor`]), and the arm.
//!
//! A drive acts on a frame the moment it arrives: [`TickedNode::receive`] first moves the arm to
//! the frame's time, so the drive samples its joint and takes its new command exactly then, as a
//! real one does. Between frames the arm moves in the drives' ticks (every drive's loop runs at one
//! rate, on one grid from power-on): each drive holds its torque from one tick to the next
//! ([`Plant::step_held`]).
//!
//! One period at t: [`TickedNode::poll`] (the drives' time-driven frames, the brakes, a row of the
//! recording at t), the master's frames through [`TickedNode::receive`] (the bus of
//! [`crate::bus::inproc`] delivers them at their times), [`TickedNode::advance`] to t + T.
//! Scenario time 0 is the first period in which every drive is enabled; until then brakes hold the
//! arm. Once released, a joint whose drive holds its brake ([`TickedDrive::holds_brake`]) is kept
//! where it is, at rest: a constraint on the arm, the others moving with its dynamics restricted to them ([`Plant::step_held_locked`]).
//!
//! Sensor faults of a scenario apply (the drives report what the faulty sensor gives); drive
//! faults are armbus' own codes and do not apply to these drives.

use armbus_protocol::RawFrame;
use nalgebra::{SVector, Vector6};

use crate::sim::drive::train::Rotor;
use crate::sim::drive::JointSense;
use crate::sim::faults::{FaultInjector, SensorFault};
use crate::sim::node::{DriveFrames, Recorder, SimulatedNode, WrenchFn};
use crate::sim::plant::{Plant, PlantError};

/// One simulated drive of a [`TickedNode`]: what the node needs of it.
pub trait TickedDrive {
    /// Its time-driven frames at `now_us` (boot-up, heartbeats, emergencies); none by default.
    fn poll(&mut self, now_us: u64, sense: JointSense, out: &mut Vec<RawFrame>) {
        let _ = (now_us, sense, out);
    }
    /// A frame arrives at `now_us` with its shaft at `sense`; its answers into `out`.
    fn receive(&mut self, now_us: u64, frame: &RawFrame, sense: JointSense, out: &mut Vec<RawFrame>);
    /// Its loop at `now_us` with its shaft at `sense`: the torque it holds until its next tick, N·m.
    fn torque(&mut self, now_us: u64, sense: JointSense) -> f64;
    /// The torque it holds now, N·m (the recording's `tau`).
    fn held_torque_nm(&self) -> f64;
    /// `true` once it is enabled (every drive enabled releases the arm).
    fn enabled(&self) -> bool;
    /// `true` while it holds its joint's brake (the joint is kept at rest); never by default.
    fn holds_brake(&self) -> bool {
        false
    }
}

/// N joint drives, a gripper's if any, and the arm.
pub struct TickedNode<D, const N: usize> {
    /// The drives: joint 1 first, then the gripper's.
    pub drives: Vec<D>,
    /// The gripper's shaft (with a gripper drive).
    pub gripper: Option<Rotor>,
    /// The arm.
    pub plant: Plant<N>,
    /// Simulated time at the start of the present period, µs.
    pub t_us: u64,
    /// Control period, µs.
    pub period_us: u64,
    /// The first period with every drive enabled (scenario time 0), µs.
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

impl<D: TickedDrive, const N: usize> TickedNode<D, N> {
    /// The drives `drives` (joint 1 first; one more than N: the gripper's, on `gripper`), their
    /// loops at `loop_hz`, the arm at rest in `plant`.
    pub fn from_drives(plant: Plant<N>, drives: Vec<D>, gripper: Option<Rotor>, loop_hz: f64, period_us: u64) -> Self {
        Self {
            drives,
            gripper,
            plant,
            t_us: 0,
            period_us,
            t0_us: None,
            wrench: Box::new(|_| Vector6::zeros()),
            faults: FaultInjector::new(&[], N),
            recorder: None,
            tick_us: (1e6 / loop_hz.max(1.0)).round().max(1.0) as u64,
            plant_us: 0,
            brakes: true,
            error: None,
            scratch: Vec::with_capacity(4),
        }
    }

    /// `true` while the brakes hold the arm (not every drive enabled yet).
    pub fn braked(&self) -> bool {
        self.brakes
    }

    /// What drive `j` senses of its shaft now (a joint, or the gripper's).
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

    /// Moves the arm (and the gripper's shaft) to `until_us` in the drives' ticks.
    fn move_to(&mut self, until_us: u64) -> Result<(), PlantError> {
        let tick = self.tick_us;
        while self.plant_us < until_us {
            let now = self.plant_us;
            let end = ((now / tick + 1) * tick).min(until_us);
            let mut tau = SVector::<f64, N>::zeros();
            for j in 0..self.drives.len() {
                let sense = self.sense(j);
                if let Some(d) = self.drives.get_mut(j) {
                    let t = d.torque(now, sense);
                    if let Some(x) = tau.get_mut(j) {
                        *x = t;
                    }
                }
            }
            let dt = (end - now) as f64 * 1e-6;
            if !self.brakes {
                self.plant.t_s = self.scenario_s(now);
                // A joint whose drive holds its brake is held still: a constraint on the arm.
                let locked: [bool; N] = core::array::from_fn(|j| self.drives.get(j).is_some_and(D::holds_brake));
                let w = &self.wrench;
                self.plant.step_held_locked(dt, &tau, &|ts| w(ts), &locked)?;
                let grip = self.drives.get(N).map_or(0.0, D::held_torque_nm);
                if let Some(r) = self.gripper.as_mut() {
                    r.step(grip, dt);
                }
            }
            self.plant_us = end;
        }
        Ok(())
    }

    /// Step 1 of a period: the drives' time-driven frames, the brakes released once every drive is
    /// enabled, a row of the recording at t.
    pub fn poll(&mut self) -> DriveFrames {
        let t = self.t_us;
        let mut frames = Vec::new();
        for j in 0..self.drives.len() {
            let sense = self.sense(j);
            let mut out = std::mem::take(&mut self.scratch);
            if let Some(d) = self.drives.get_mut(j) {
                d.poll(t, sense, &mut out);
            }
            frames.extend(out.drain(..).map(|f| (j, f)));
            self.scratch = out;
        }
        if self.brakes && !self.drives.is_empty() && self.drives.iter().all(D::enabled) {
            self.brakes = false;
            self.t0_us = Some(t);
            self.faults.t0_us = Some(t);
        }
        if !self.brakes {
            let rel = self.scenario_s(t);
            let tau = SVector::<f64, N>::from_fn(|j, _| self.drives.get(j).map_or(0.0, D::held_torque_nm));
            if let Some(r) = self.recorder.as_mut() {
                let f = if r.rows == 0 { (self.wrench)(0.0) } else { self.plant.last_wrench };
                self.plant.t_s = rel;
                r.record(rel, &mut self.plant, &tau, &f);
            }
        }
        frames
    }

    /// Step 2: a frame reaches every drive but its sender at `now_us` (the arm moved there
    /// first); their answers.
    pub fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        if self.error.is_none() {
            if let Err(e) = self.move_to(now_us) {
                self.error = Some(e);
            }
        }
        let mut frames = Vec::new();
        for j in 0..self.drives.len() {
            if from == Some(j) {
                continue;
            }
            let sense = self.sense(j);
            let mut out = std::mem::take(&mut self.scratch);
            if let Some(d) = self.drives.get_mut(j) {
                d.receive(now_us, frame, sense, &mut out);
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

impl<D: TickedDrive, const N: usize> SimulatedNode<N> for TickedNode<D, N> {
    crate::sim::node::node_fields!();
    fn poll(&mut self) -> DriveFrames {
        TickedNode::poll(self)
    }
    fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        TickedNode::receive(self, now_us, frame, from)
    }
    fn advance(&mut self) -> Result<DriveFrames, PlantError> {
        TickedNode::advance(self).map(|()| Vec::new())
    }
}
