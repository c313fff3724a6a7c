//! The whole system put together: the firmware master, the simulated drives and the arm on a bus.
//!
//! * [`assemble`]: a scenario becomes a rig (the arm, the layout, the controller with its law and
//!   gains, the master's configuration, the drives' options, the in-process bus and its faults).
//! * [`profile`]: [`profile::HostProfile`], what the assembly needs of a drive profile (its
//!   master, its node, their parts of `summary.json`, its period order), implemented in each
//!   profile's folder (`crate::profiles`, the native one too); [`profile::OnProfile`] and
//!   [`profile::Profiles`], how a run here takes a profile's path without naming it.
//! * [`played`]: [`played::ProfileRig`], a profile's master, simulated drives and the arm on the
//!   in-process bus in one process, in lockstep: one control period a step, deterministic.
//! * [`inproc`]: [`MasterPort`], the master's side of the in-process bus, and its trace.
//! * [`twoproc`]: the same split over a transport into `armbus sim` and `armbus control`.
//! * [`summary`]: the parts of a run's `summary.json`.
//!
//! In: a scenario, an arm and a profile's [`profile::HostProfile`] (from the registry, which this
//! wing does not import). Out: rigs and their JSON. Uses [`crate::sim`], [`crate::bus`] and
//! [`crate::formats`]; used by the runs, the profiles, the conformance suite and the command line.

pub mod assemble;
pub mod inproc;
pub mod played;
pub mod profile;
pub mod summary;
pub mod twoproc;

pub use inproc::{MasterEvent, MasterPort, COMPUTE_US};

use serde_json::Value;

use crate::bus::inproc::InProcessBus;
use crate::sim::node::Recorder;
use crate::sim::plant::PlantError;

/// What a scenario's run (`armbus demo`) needs of a rig, whichever drive profile it runs (every
/// profile's is a [`played::ProfileRig`]).
pub trait ScenarioRig<const N: usize> {
    /// One control period.
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn step(&mut self) -> Result<(), PlantError>;
    /// `true` while the brakes hold the arm.
    fn braked(&self) -> bool;
    /// Why the master can no longer bring the drives up (it failed or stopped), if so.
    fn bring_up_stopped(&self) -> Option<String>;
    /// Simulated time, µs.
    fn t_us(&self) -> u64;
    /// Scenario time 0, µs, once the arm is released.
    fn t0_us(&self) -> Option<u64>;
    /// The trajectory recorder.
    fn recorder(&self) -> Option<&Recorder<N>>;
    /// Takes the recorder out (at the run's end).
    fn take_recorder(&mut self) -> Option<Recorder<N>>;
    /// The bus.
    fn bus(&self) -> &InProcessBus;
    /// The bus, to take its log.
    fn bus_mut(&mut self) -> &mut InProcessBus;
    /// The drives that ended in a fault (`summary.json` → `faults`).
    fn faults_json(&self) -> Vec<Value>;
    /// The master's counters (`summary.json` → `runtime`).
    fn runtime_json(&self) -> Value;
    /// The master's reference generator and the one entry point of targets.
    fn targets(&mut self) -> &mut dyn crate::bus::master::TargetMaster<N>;
    /// The simulated arm now: its joint positions (rad), the tool's position (m) and rotation.
    fn arm_pose(&self) -> (nalgebra::SVector<f64, N>, nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>);
}
