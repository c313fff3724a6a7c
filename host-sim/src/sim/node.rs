//! The simulator's side of the bus, whatever the drive profile: [`SimulatedNode`] (N drives or
//! motors and the arm, advanced a period at a time: frames in, frames out), which the in-process
//! bus, the two-program loops and the rigs drive; and the [`Recorder`] of `trajectory.csv`. The
//! profiles' nodes implement it (`crate::profiles`; drives that act on a frame as it arrives
//! through [`crate::sim::ticked::TickedNode`]).

use std::fmt::Write as _;

use armbus_protocol::RawFrame;
use nalgebra::{Matrix3, SVector, Vector3, Vector6};

use crate::formats::fixedfmt::push_fixed;
use crate::sim::plant::{Plant, PlantError};

/// Frames sent by drives: (drive index, 0-based; frame).
pub type DriveFrames = Vec<(usize, RawFrame)>;

/// A wrench at the tool as a function of scenario time (s since the first operational cycle).
pub type WrenchFn = Box<dyn Fn(f64) -> Vector6<f64> + Send>;

/// Where a frame of the master's stands in its cycle, for a node that does not play the bus
/// ([`SimulatedNode::cycle_mark`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CycleMark {
    /// It starts a cycle (the drives latch and reply).
    pub starts: bool,
    /// It is the cycle's last frame (its commands are in: the arm moves one period).
    pub ends: bool,
}

/// The simulator's side of a bus, whatever the drive profile: N simulated drives (or motors) and
/// the arm, advanced one control period at a time. The in-process bus ([`crate::bus::inproc`]), the
/// two-program loops ([`crate::bus::lockstep`], [`crate::bus::realtime`]) and the rigs drive it
/// through this trait; the native profile's `SimNode` (armbus' drives, `crate::profiles::native`) and [`crate::sim::ticked::TickedNode`] (drives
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
    /// The drives' present, µs: the time their answers to a master's frame are stamped with
    /// (the simulated time at the period's start; a node that follows a wall clock in real time
    /// overrides it).
    fn now_us(&self) -> u64 {
        self.t_us()
    }
    /// In real time: the wall clock now, µs, which a node whose drives' timers follow it takes
    /// (the native node); others ignore it.
    fn set_clock_us(&mut self, clock_us: u64) {
        let _ = clock_us;
    }
    /// `true` (the default): its drives act on a frame the moment it arrives, so the simulator
    /// plays the bus for them on its model of the scenario's bus (in lockstep
    /// [`crate::bus::lockstep::Played`]), and in real time the arm follows the wall clock. `false`
    /// (the native node): its drives' frames go straight out (in lockstep
    /// [`crate::bus::lockstep::Direct`]), and in real time the master's cycle frames move the arm
    /// ([`SimulatedNode::cycle_mark`]).
    const PLAYS_BUS: bool = true;
    /// On a node that does not play the bus, in real time: where the master's frame `frame`
    /// stands in its cycle; nowhere by default.
    fn cycle_mark(&self, frame: &RawFrame) -> CycleMark {
        let _ = frame;
        CycleMark::default()
    }
    /// `true` for a frame a drive sent that its fellows act on, which the simulator delivers among
    /// them itself when no bus model plays the frames ([`crate::bus::lockstep::Direct`], real time;
    /// the native profile's emergency stop); none by default.
    fn relays(&self, frame: &RawFrame) -> bool {
        let _ = frame;
        false
    }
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

/// The [`SimulatedNode`] items every node answers from its own fields of these names: `period_us`,
/// `t_us`, `t0_us`, `brakes` (`true` while they hold the arm), `recorder` (an
/// `Option<Recorder<N>>`) and `plant`. Invoked inside a node's `impl SimulatedNode<N>`, whose
/// const parameter is `N`.
macro_rules! node_fields {
    () => {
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
            self.recorder.as_ref().is_some_and(|r| r.done())
        }
        fn recorder(&self) -> Option<&$crate::sim::node::Recorder<N>> {
            self.recorder.as_ref()
        }
        fn take_recorder(&mut self) -> Option<$crate::sim::node::Recorder<N>> {
            self.recorder.take()
        }
        fn plant_mut(&mut self) -> &mut $crate::sim::plant::Plant<N> {
            &mut self.plant
        }
    };
}

pub(crate) use node_fields;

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
