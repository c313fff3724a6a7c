//! The simulator's side of a CANopen bus of CiA 402 drives (`docs/cia402.md`): a simulated drive
//! per joint ([`Cia402Drive`]) and the arm, advanced in lockstep as [`super::motors::MotorNode`] is
//! for Damiao motors.
//!
//! A drive acts on a frame the moment it arrives: [`Cia402Node::receive`] first moves the arm to
//! the frame's time, so a SYNC samples the joint and an RPDO takes effect exactly then. Between
//! frames the arm moves in the drives' ticks (their loop at [`Cia402Options::loop_hz`]), each drive
//! holding its torque from one tick to the next. [`Cia402Node::poll`] at the start of a period
//! gives the drives' time-driven frames (boot-up, heartbeats, EMCY) and a row of the recording.
//! Scenario time 0 is the first period in which every drive is in operation enabled; until then
//! brakes hold the arm.
//!
//! Sensor faults of a scenario apply (the drives report what the faulty sensor gives, and their
//! encoder monitoring faults on a reading no encoder gives); drive faults are armbus' own codes and
//! do not apply to these drives.
//!
//! **Holding brakes**, as the joints of an industrial arm have and CiA 402 drives work them: once
//! the arm is released, a joint whose drive leaves its torque states (operation enabled, quick
//! stop active, fault reaction active: after a quick stop, a disable or a fault) is held where it
//! is, at rest. The simulation keeps such a joint's position and zeroes its speed after each step
//! of the others (the coupling forces it puts on them are those of a joint at rest).

use armbus_protocol::canopen::cia402::State;
use armbus_protocol::RawFrame;
use nalgebra::{SVector, Vector6};

use crate::bus::inproc::BusNode;
use crate::sim::drive::cia402::{Cia402Drive, Cia402Options};
use crate::sim::drive::JointSense;
use crate::sim::faults::{FaultInjector, SensorFault};
use crate::sim::node::{DriveFrames, Recorder, WrenchFn};
use crate::sim::plant::{Plant, PlantError};

/// N CiA 402 drives (nodes 1..=N, joint j on node j + 1) and the arm.
pub struct Cia402Node<const N: usize> {
    /// The drives, joint 1 first.
    pub drives: Vec<Cia402Drive>,
    /// The arm.
    pub plant: Plant<N>,
    /// Simulated time at the start of the present period, µs.
    pub t_us: u64,
    /// Control period, µs.
    pub period_us: u64,
    /// The first period with every drive in operation enabled (scenario time 0), µs.
    pub t0_us: Option<u64>,
    /// The external wrench at the tool, by scenario time.
    pub wrench: WrenchFn,
    /// Sensor faults (frame faults belong to the bus).
    pub faults: FaultInjector,
    /// The trajectory recorder, when recording.
    pub recorder: Option<Recorder<N>>,
    tick_us: u64,
    plant_us: u64,
    brakes: bool,
    error: Option<PlantError>,
    scratch: Vec<RawFrame>,
}

impl<const N: usize> Cia402Node<N> {
    /// Drives on nodes 1..=N with rated torques `rated_mnm` (joint order), powered on at 0 with
    /// `options`, the arm at rest in `plant`.
    pub fn new(plant: Plant<N>, rated_mnm: &[u32; N], options: Cia402Options, period_us: u64) -> Self {
        let drives = rated_mnm
            .iter()
            .enumerate()
            .map(|(j, r)| Cia402Drive::new(j as u8 + 1, Cia402Options { rated_torque_mnm: *r, ..options }, 0))
            .collect();
        Self {
            drives,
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
            scratch: Vec::with_capacity(4),
        }
    }

    /// `true` while the brakes hold the arm (not every drive in operation enabled yet).
    pub fn braked(&self) -> bool {
        self.brakes
    }

    fn sense(&self, j: usize) -> JointSense {
        match self.faults.sensor(self.t_us, j) {
            Some(SensorFault::Nan) => JointSense { q_rad: f64::NAN, qd_rad_s: f64::NAN },
            Some(SensorFault::Extreme) => JointSense { q_rad: 1e6, qd_rad_s: -1e6 },
            None => JointSense { q_rad: self.plant.q_rad[j], qd_rad_s: self.plant.qd_rad_s[j] },
        }
    }

    fn scenario_s(&self, us: u64) -> f64 {
        self.t0_us.map(|t0| us.saturating_sub(t0) as f64 * 1e-6).unwrap_or(0.0)
    }

    /// Moves the arm to `until_us` in the drives' ticks.
    fn move_to(&mut self, until_us: u64) -> Result<(), PlantError> {
        let tick = self.tick_us;
        while self.plant_us < until_us {
            let now = self.plant_us;
            let end = ((now / tick + 1) * tick).min(until_us);
            let mut tau = SVector::<f64, N>::zeros();
            for j in 0..N.min(self.drives.len()) {
                let sense = self.sense(j);
                tau[j] = self.drives[j].torque(now, sense);
            }
            if !self.brakes {
                self.plant.t_s = self.scenario_s(now);
                let held = self.plant.q_rad;
                let w = &self.wrench;
                self.plant.step_held((end - now) as f64 * 1e-6, &tau, &|ts| w(ts))?;
                for (j, d) in self.drives.iter().enumerate().take(N) {
                    if !d.state().torque() {
                        self.plant.q_rad[j] = held[j];
                        self.plant.qd_rad_s[j] = 0.0;
                    }
                }
            }
            self.plant_us = end;
        }
        Ok(())
    }

    /// Step 1 of a period: the drives' time-driven frames, the brakes released once every drive is
    /// in operation enabled, a row of the recording at t.
    pub fn poll(&mut self) -> DriveFrames {
        let t = self.t_us;
        let mut frames = Vec::new();
        for j in 0..self.drives.len() {
            let sense = self.sense(j.min(N.saturating_sub(1)));
            let mut out = std::mem::take(&mut self.scratch);
            self.drives[j].poll(t, sense, &mut out);
            frames.extend(out.drain(..).map(|f| (j, f)));
            self.scratch = out;
        }
        if self.brakes && !self.drives.is_empty() && self.drives.iter().all(|d| d.state() == State::OperationEnabled) {
            self.brakes = false;
            self.t0_us = Some(t);
            self.faults.t0_us = Some(t);
        }
        if !self.brakes {
            let rel = self.scenario_s(t);
            let tau = SVector::<f64, N>::from_fn(|j, _| self.drives.get(j).map_or(0.0, Cia402Drive::torque_nm));
            if let Some(r) = self.recorder.as_mut() {
                let f = if r.rows == 0 { (self.wrench)(0.0) } else { self.plant.last_wrench };
                self.plant.t_s = rel;
                r.record(rel, &mut self.plant, &tau, &f);
            }
        }
        frames
    }

    /// Step 2: a frame reaches every drive but its sender at `now_us` (the arm moved there first);
    /// their answers.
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
            let sense = self.sense(j.min(N.saturating_sub(1)));
            let mut out = std::mem::take(&mut self.scratch);
            self.drives[j].receive(now_us, frame, sense, &mut out);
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
}

impl<const N: usize> BusNode for Cia402Node<N> {
    fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        Cia402Node::receive(self, now_us, frame, from)
    }
    fn period_us(&self) -> u64 {
        self.period_us
    }
}
