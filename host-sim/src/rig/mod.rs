//! The whole system put together: the firmware master, the simulated drives and the arm on a bus.
//!
//! * [`assemble`]: a scenario becomes a rig (the arm, the layout, the controller with its law and
//!   gains, the master's configuration, the drives' options, the in-process bus and its faults).
//! * [`inproc`]: [`Rig`], master, node and the in-process bus in one process, in lockstep: one
//!   control period a step, deterministic.
//! * [`twoproc`]: the same split over a transport into `armbus sim` and `armbus control`.
//! * [`profile`]: [`profile::HostProfile`], what the assembly needs of a profile whose bus the
//!   simulator plays (implemented in each profile's folder, `crate::profiles`).
//! * [`played`]: [`played::ProfileRig`], such a profile's master, simulated drives and the arm on
//!   the in-process bus, in lockstep.
//! * [`summary`]: the parts of a run's `summary.json`.
//!
//! Uses [`crate::sim`], [`crate::bus`] and [`crate::formats`]; used by the runs, the conformance
//! suite and the command line.

pub mod assemble;
pub mod inproc;
pub mod played;
pub mod profile;
pub mod summary;
pub mod twoproc;

pub use inproc::{MasterEvent, MasterPort, Rig, COMPUTE_US};

use serde_json::Value;

use crate::bus::inproc::InProcessBus;
use crate::sim::node::Recorder;
use crate::sim::plant::PlantError;

/// What a scenario's run (`armbus demo`) needs of a rig, whichever drive profile it runs: [`Rig`]
/// (armbus drives) or [`played::ProfileRig`] (a profile whose bus the simulator plays).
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
}

impl<const N: usize> ScenarioRig<N> for Rig<N> {
    fn step(&mut self) -> Result<(), PlantError> {
        Rig::step(self)
    }
    fn braked(&self) -> bool {
        Rig::braked(self)
    }
    fn bring_up_stopped(&self) -> Option<String> {
        crate::bus::master::HostMaster::bring_up_stopped(&self.master)
    }
    fn t_us(&self) -> u64 {
        self.sim.t_us
    }
    fn t0_us(&self) -> Option<u64> {
        self.sim.t0_us
    }
    fn recorder(&self) -> Option<&Recorder<N>> {
        self.sim.recorder.as_ref()
    }
    fn take_recorder(&mut self) -> Option<Recorder<N>> {
        self.sim.recorder.take()
    }
    fn bus(&self) -> &InProcessBus {
        &self.bus
    }
    fn bus_mut(&mut self) -> &mut InProcessBus {
        &mut self.bus
    }
    fn faults_json(&self) -> Vec<Value> {
        summary::drive_faults(&self.sim)
    }
    fn runtime_json(&self) -> Value {
        summary::runtime_json(&self.master)
    }
}
