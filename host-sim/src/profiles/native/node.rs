//! The native profile's side of the simulator: [`SimNode`], N armbus drives ([`SimDrive`]) and
//! the arm, advanced in lockstep, whatever carries the frames (the in-process bus of the rig, or
//! SocketCAN in `armbus sim`). Both use this one type, so a run over `vcan0` and an in-process run
//! are the same computation. In: the master's frames and the scenario's wrench and faults; out: the
//! drives' frames and the arm's motion, through [`SimulatedNode`].
//!
//! One period at time t, from the simulator's side:
//!
//! 1. [`SimNode::poll`]: the drives' timers run (boot, heartbeat, watchdog, limits) with the joint
//!    state at t, and injected drive faults fire;
//! 2. [`SimNode::receive`] for each of the master's frames of the period (the drives answer:
//!    heartbeats, parameter responses and — with [`Latch::OnSync`](crate::sim::drive::Latch::OnSync) — state replies);
//! 3. [`SimNode::advance`]: a row is recorded, the arm moves from t to t + T under the drives'
//!    torques and the external wrench (RK4, at most 0.1 ms per step; until every drive is
//!    operational its brakes hold it still), and with [`Latch::EndOfPeriod`](crate::sim::drive::Latch::EndOfPeriod) the drives sample
//!    the arm at t + T and reply.
//!
//! Time 0 of the scenario (forces, faults, the recording) is the first period in which every drive
//! is operational.

use armbus_protocol::node::NodeState;
use armbus_protocol::params::{ParamId, ParamValue};
use armbus_protocol::{NodeId, RawFrame};
use nalgebra::{SVector, Vector6};

use super::drive::SimDrive;
use crate::sim::drive::{DriveOptions, JointSense};
use crate::sim::faults::{FaultInjector, SensorFault};
use crate::sim::node::{CycleMark, DriveFrames, Recorder, SimulatedNode, WrenchFn};
use crate::sim::plant::{Plant, PlantError};

/// N drives and the arm.
pub struct SimNode<const N: usize> {
    /// The drives, joint 1 first.
    pub drives: Vec<SimDrive>,
    /// The arm.
    pub plant: Plant<N>,
    /// Simulated time, µs.
    pub t_us: u64,
    /// Control period, µs.
    pub period_us: u64,
    /// The first period with every drive operational (scenario time 0), µs.
    pub t0_us: Option<u64>,
    /// The external wrench at the tool, by scenario time.
    pub wrench: WrenchFn,
    /// Sensor and drive faults (frame faults belong to the bus).
    pub faults: FaultInjector,
    /// The trajectory recorder, when recording.
    pub recorder: Option<Recorder<N>>,
    /// The drives' clock in real-time mode (µs of wall time); `None`: the simulated time.
    pub clock_us: Option<u64>,
    brakes: bool,
    /// One drive's answers to one event, reused (no allocation per frame).
    scratch: Vec<RawFrame>,
}

/// Moves drive `j`'s answers from `out` (left empty, its capacity kept) into `frames`, which gets
/// room for one answer per drive the first time (`N` replies follow a SYNC).
fn collect<const N: usize>(frames: &mut DriveFrames, j: usize, out: &mut Vec<RawFrame>) {
    if out.is_empty() {
        return;
    }
    if frames.capacity() == 0 {
        frames.reserve(N);
    }
    frames.extend(out.drain(..).map(|f| (j, f)));
}

impl<const N: usize> SimNode<N> {
    /// N drives with `options` (node ids 1..=N, 100 ms heartbeat), the arm at rest at `q0`, no
    /// external wrench, no faults.
    pub fn new(plant: Plant<N>, options: DriveOptions, period_us: u64) -> Self {
        let drives = (1..=N)
            .filter_map(|j| NodeId::new(j as u8))
            .map(|n| SimDrive::new(n, 0, options, &[(ParamId::HeartbeatPeriodMs, ParamValue::U32(100))]))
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
            clock_us: None,
            brakes: true,
            scratch: Vec::with_capacity(4),
        }
    }

    /// `true` while the brakes hold the arm (not every drive operational yet).
    pub fn braked(&self) -> bool {
        self.brakes
    }

    /// The drives' present: the wall clock in real-time mode, the simulated time otherwise, µs.
    pub fn now_us(&self) -> u64 {
        self.clock_us.unwrap_or(self.t_us)
    }

    fn sense(&self, j: usize) -> JointSense {
        match self.faults.sensor(self.t_us, j) {
            Some(SensorFault::Nan) => JointSense { q_rad: f64::NAN, qd_rad_s: f64::NAN },
            Some(SensorFault::Extreme) => JointSense { q_rad: 1e6, qd_rad_s: -1e6 },
            None => JointSense { q_rad: self.plant.q_rad[j], qd_rad_s: self.plant.qd_rad_s[j] },
        }
    }

    /// Step 1: the drives' timers at the current time; returns what they send.
    pub fn poll(&mut self) -> DriveFrames {
        let t = self.now_us();
        let mut frames = Vec::new();
        for j in 0..N {
            let sense = self.sense(j);
            let fault = self.faults.drive_fault(self.t_us, j);
            let mut out = std::mem::take(&mut self.scratch);
            if let Some(d) = self.drives.get_mut(j) {
                if let Some(code) = fault {
                    d.detect_fault(code, &mut out);
                }
                d.poll(t, sense, &mut out);
            }
            collect::<N>(&mut frames, j, &mut out);
            self.scratch = out;
        }
        frames
    }

    /// Step 2: a frame reaches every drive but its sender (`from`, a drive index) at `now_us`;
    /// returns their answers.
    pub fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        let mut frames = Vec::new();
        for (j, d) in self.drives.iter_mut().enumerate() {
            if from == Some(j) {
                continue;
            }
            d.receive(now_us, frame, &mut self.scratch);
            collect::<N>(&mut frames, j, &mut self.scratch);
        }
        frames
    }

    /// Step 3: records, moves the arm one period, and returns the deferred replies at t + T.
    ///
    /// # Errors
    /// When the arm's dynamics fail (a singular M, a diverged state).
    pub fn advance(&mut self) -> Result<DriveFrames, PlantError> {
        let t = self.t_us;
        if self.brakes && self.drives.iter().all(|d| d.state() == NodeState::Operational) {
            self.brakes = false;
            self.t0_us = Some(t);
            self.faults.t0_us = Some(t);
        }
        let period_s = self.period_us as f64 * 1e-6;
        if !self.brakes {
            let t0 = self.t0_us.unwrap_or(t);
            let rel = |us: u64| us.saturating_sub(t0) as f64 * 1e-6;
            let tau_cmd = SVector::<f64, N>::from_fn(|j, _| self.drives.get(j).map(|d| d.command_nm()).unwrap_or(0.0));
            if let Some(r) = self.recorder.as_mut() {
                let f = if r.rows == 0 { (self.wrench)(0.0) } else { self.plant.last_wrench };
                r.record(rel(t), &mut self.plant, &tau_cmd, &f);
            }
            self.plant.t_s = rel(t);
            let wrench = &self.wrench;
            let drives = &self.drives;
            // The drives' torques at each stage's joint speeds (a held command, plus what their own
            // fast loops do with the speed: safe damping, friction).
            let torque = |_: f64, _: &SVector<f64, N>, qd: &SVector<f64, N>| {
                Ok(SVector::<f64, N>::from_fn(|j, _| drives.get(j).map(|d| d.torque_at(qd[j])).unwrap_or(0.0)))
            };
            match self.local_ticks() {
                None => {
                    let n = self.plant.substeps(period_s);
                    for _ in 0..n {
                        self.plant.step_rk4(period_s / n as f64, torque, &|ts| wrench(ts))?;
                    }
                }
                Some(m) => {
                    let w = std::mem::replace(&mut self.wrench, Box::new(|_| Vector6::zeros()));
                    let r = self.advance_local(m, &|ts| w(ts));
                    self.wrench = w;
                    r?;
                }
            }
        }
        self.t_us = t + self.period_us;
        self.plant.t_s = self.t0_us.map(|t0| (self.t_us - t0) as f64 * 1e-6).unwrap_or(0.0);

        let now = self.now_us();
        let mut frames = Vec::new();
        for j in 0..N {
            let sense = self.sense(j);
            if let Some(d) = self.drives.get_mut(j) {
                d.reply_deferred(now, sense, &mut self.scratch);
            }
            collect::<N>(&mut frames, j, &mut self.scratch);
        }
        Ok(frames)
    }

    /// Local-loop ticks per control period when the drives run local damping loops (the first
    /// drive's rate; `None` when none does).
    pub fn local_ticks(&self) -> Option<u64> {
        let hz = self.drives.iter().find_map(|d| d.local_loop_hz())?;
        Some((self.period_us * u64::from(hz)).div_ceil(1_000_000).max(1))
    }

    /// One period in `m` local ticks: the drives' torques held over each tick (`Plant::step_held`),
    /// then every drive's loop ticks at the tick's end with its joint's state there.
    fn advance_local(&mut self, m: u64, wrench: &impl Fn(f64) -> Vector6<f64>) -> Result<(), PlantError> {
        let t = self.t_us;
        let dt = self.period_us as f64 * 1e-6 / m as f64;
        for i in 1..=m {
            let qd = self.plant.qd_rad_s;
            let tau = SVector::<f64, N>::from_fn(|j, _| self.drives.get(j).map(|d| d.torque_at(qd[j])).unwrap_or(0.0));
            self.plant.step_held(dt, &tau, wrench)?;
            let now = self.clock_us.unwrap_or(t) + self.period_us * i / m;
            for j in 0..N {
                let sense = self.sense(j);
                if let Some(d) = self.drives.get_mut(j) {
                    d.local_tick(now, sense, dt);
                }
            }
        }
        Ok(())
    }

    /// `true` once the recorder has its last row.
    pub fn recording_done(&self) -> bool {
        self.recorder.as_ref().is_some_and(|r| r.done())
    }
}

impl<const N: usize> SimulatedNode<N> for SimNode<N> {
    crate::sim::node::node_fields!();
    fn poll(&mut self) -> DriveFrames {
        SimNode::poll(self)
    }
    fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        SimNode::receive(self, now_us, frame, from)
    }
    fn advance(&mut self) -> Result<DriveFrames, PlantError> {
        SimNode::advance(self)
    }
    fn now_us(&self) -> u64 {
        SimNode::now_us(self)
    }
    fn set_clock_us(&mut self, clock_us: u64) {
        self.clock_us = Some(clock_us);
    }
    const PLAYS_BUS: bool = false;
    fn cycle_mark(&self, frame: &RawFrame) -> CycleMark {
        // A cycle starts with SYNC (0x080) or its first torque frame (0x081); its last frame is
        // SYNC alone, or the last of the torque frames (three joints each).
        let id = if frame.is_extended() { u32::MAX } else { frame.raw_id() };
        CycleMark { starts: id == 0x080 || id == 0x081, ends: id == 0x080 || id == 0x081 + (N as u32).div_ceil(3) - 1 }
    }
    fn relays(&self, frame: &RawFrame) -> bool {
        // Of what a drive sends, the others act only on an emergency stop (the rest is ignored by
        // §6.2's table).
        !frame.is_extended() && frame.raw_id() == 0x000
    }
}
