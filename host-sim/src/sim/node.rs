//! The simulator's side of the bus: N drives and the arm, advanced in lockstep, whatever carries
//! the frames (the in-process bus of [`crate::rig`], or SocketCAN in `armbus sim`). Both use this
//! one type, so a run over `vcan0` and an in-process run are the same computation.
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

use std::fmt::Write as _;

use armbus_protocol::node::NodeState;
use armbus_protocol::params::{ParamId, ParamValue};
use armbus_protocol::{NodeId, RawFrame};
use nalgebra::{Matrix3, SVector, Vector3, Vector6};

use crate::formats::fixedfmt::push_fixed;
use crate::sim::drive::{DriveOptions, JointSense, SimDrive};
use crate::sim::faults::{FaultInjector, SensorFault};
use crate::sim::plant::{Plant, PlantError};

/// Frames sent by drives: (drive index, 0-based; frame).
pub type DriveFrames = Vec<(usize, RawFrame)>;

/// A wrench at the tool as a function of scenario time (s since the first operational cycle).
pub type WrenchFn = Box<dyn Fn(f64) -> Vector6<f64> + Send>;

/// The simulator's side of a bus, whatever the drive profile: N simulated drives (or motors) and
/// the arm, advanced one control period at a time. The in-process bus ([`crate::bus::inproc`]), the
/// two-program loops ([`crate::bus::lockstep`], [`crate::bus::realtime`]) and the rigs drive it
/// through this trait; [`SimNode`] (armbus' drives) and [`crate::sim::ticked::TickedNode`] (drives
/// that act on a frame as it arrives) implement it.
pub trait SimulatedNode<const N: usize> {
    /// Step 1, the start of a period: the drives' timers and time-driven frames, the brakes (a row
    /// of the recording on ticked nodes).
    fn poll(&mut self) -> DriveFrames;
    /// Step 2: a frame reaches every drive but its sender (`from`, a drive index) at `now_us`;
    /// their answers, by drive index.
    fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames;
    /// Step 3: moves the arm to the period's end; the replies deferred to it (none on ticked
    /// nodes).
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn advance(&mut self) -> Result<DriveFrames, PlantError>;
    /// The control period, µs.
    fn period_us(&self) -> u64;
    /// Simulated time at the present period's start, µs.
    fn t_us(&self) -> u64;
    /// Scenario time 0, µs, once the arm is released.
    fn t0_us(&self) -> Option<u64>;
    /// `true` while the brakes hold the arm.
    fn braked(&self) -> bool;
    /// `true` once the recorder has its last row.
    fn recording_done(&self) -> bool;
    /// The trajectory recorder.
    fn recorder(&self) -> Option<&Recorder<N>>;
    /// Takes the recorder out (at the run's end).
    fn take_recorder(&mut self) -> Option<Recorder<N>>;
    /// The arm.
    fn plant_mut(&mut self) -> &mut Plant<N>;
}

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
    fn poll(&mut self) -> DriveFrames {
        SimNode::poll(self)
    }
    fn receive(&mut self, now_us: u64, frame: &RawFrame, from: Option<usize>) -> DriveFrames {
        SimNode::receive(self, now_us, frame, from)
    }
    fn advance(&mut self) -> Result<DriveFrames, PlantError> {
        SimNode::advance(self)
    }
    fn period_us(&self) -> u64 {
        self.period_us
    }
    fn t_us(&self) -> u64 {
        self.t_us
    }
    fn t0_us(&self) -> Option<u64> {
        self.t0_us
    }
    fn braked(&self) -> bool {
        self.brakes
    }
    fn recording_done(&self) -> bool {
        SimNode::recording_done(self)
    }
    fn recorder(&self) -> Option<&Recorder<N>> {
        self.recorder.as_ref()
    }
    fn take_recorder(&mut self) -> Option<Recorder<N>> {
        self.recorder.take()
    }
    fn plant_mut(&mut self) -> &mut Plant<N> {
        &mut self.plant
    }
}

/// The state at the last recorded row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinalState<const N: usize> {
    /// Tip position, m.
    pub tip_m: Vector3<f64>,
    /// Tip rotation.
    pub tip_rotation: Matrix3<f64>,
    /// Joint positions, rad.
    pub q_rad: SVector<f64, N>,
    /// Joint speeds, rad/s.
    pub qd_rad_s: SVector<f64, N>,
    /// Kinetic + potential energy minus its value at the first row, J.
    pub energy_change_j: f64,
    /// The plant's energy books.
    pub energy: crate::sim::plant::Energy,
}

/// Records `trajectory.csv` (the stable columns of `armbus demo`) and the run's peaks, one row per
/// control period or per millisecond, whichever is coarser, for `cycles` periods.
#[derive(Debug, Clone)]
pub struct Recorder<const N: usize> {
    /// The CSV text so far.
    pub csv: String,
    every: u64,
    cycles: u64,
    /// Periods recorded so far.
    pub rows: u64,
    q0: SVector<f64, N>,
    p0: Option<Vector3<f64>>,
    e0: f64,
    /// Largest tip displacement from the first row, m.
    pub peak_displacement_m: f64,
    /// Largest |commanded torque| per joint, N·m.
    pub peak_torque_nm: [f64; N],
    /// Largest |q − q0| per joint, rad.
    pub peak_joint_rad: [f64; N],
    /// The state at the last row.
    pub last: Option<FinalState<N>>,
}

impl<const N: usize> Recorder<N> {
    /// A recorder for `cycles` periods of `period_us` from the start pose `q0`.
    pub fn new(period_us: u64, cycles: u64, q0: SVector<f64, N>) -> Self {
        let mut csv = String::from("t,x,y,z,rx,ry,rz");
        for prefix in ["q", "qd", "tau"] {
            for j in 1..=N {
                let _ = write!(csv, ",{prefix}{j}");
            }
        }
        csv.push_str(",fx,fy,fz\n");
        Self {
            csv,
            every: (1000 / period_us.max(1)).max(1),
            cycles,
            rows: 0,
            q0,
            p0: None,
            e0: 0.0,
            peak_displacement_m: 0.0,
            peak_torque_nm: [0.0; N],
            peak_joint_rad: [0.0; N],
            last: None,
        }
    }

    /// Periods to record after the first (the scenario's duration).
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// `true` once the last period is recorded.
    pub fn done(&self) -> bool {
        self.rows > self.cycles
    }

    /// Records one period at scenario time `t_s` (before the arm moves), with the commanded
    /// torques on the bus and the wrench the tool felt.
    pub fn record(&mut self, t_s: f64, plant: &mut Plant<N>, tau: &SVector<f64, N>, f: &Vector6<f64>) {
        if self.done() {
            return;
        }
        let k = self.rows;
        let (p, r) = plant.tip();
        if self.p0.is_none() {
            self.p0 = Some(p);
            let (kin, pot) = plant.kinetic_potential_j();
            self.e0 = kin + pot;
        }
        self.peak_displacement_m = self.peak_displacement_m.max((p - self.p0.unwrap_or(p)).norm());
        for j in 0..N {
            self.peak_torque_nm[j] = self.peak_torque_nm[j].max(tau[j].abs());
            self.peak_joint_rad[j] = self.peak_joint_rad[j].max((plant.q_rad[j] - self.q0[j]).abs());
        }
        if k.is_multiple_of(self.every) {
            let w = armbus_firmware::pose::rotation_log(&r);
            // As `{:.6}` / `{:.9}` would write them, byte for byte (`fixedfmt`), faster.
            push_fixed(&mut self.csv, t_s, 6);
            for v in [p.x, p.y, p.z, w.x, w.y, w.z].iter().chain(plant.q_rad.iter()).chain(plant.qd_rad_s.iter()) {
                self.csv.push(',');
                push_fixed(&mut self.csv, *v, 9);
            }
            for v in tau.iter() {
                self.csv.push(',');
                push_fixed(&mut self.csv, *v, 9);
            }
            for v in [f[0], f[1], f[2]] {
                self.csv.push(',');
                push_fixed(&mut self.csv, v, 6);
            }
            self.csv.push('\n');
        }
        if k == self.cycles {
            let (kin, pot) = plant.kinetic_potential_j();
            self.last = Some(FinalState {
                tip_m: p,
                tip_rotation: r,
                q_rad: plant.q_rad,
                qd_rad_s: plant.qd_rad_s,
                energy_change_j: kin + pot - self.e0,
                energy: plant.energy,
            });
        }
        self.rows += 1;
    }
}
