//! The whole system put together: the firmware master, the simulated drives and the arm on a bus.
//!
//! * [`assemble`]: a scenario becomes a rig (the arm, the layout, the controller with its law and
//!   gains, the master's configuration, the drives' options, the in-process bus and its faults).
//! * [`inproc`]: [`Rig`], master, node and the in-process bus in one process, in lockstep: one
//!   control period a step, deterministic.
//! * [`twoproc`]: the same split over a transport into `armbus sim` and `armbus control`.
//! * [`damiao`]: [`damiao::DamiaoRig`], the Damiao master, the OpenArm arm's simulated motors and
//!   the arm on the in-process bus (`[bus] profile = "damiao"`).
//! * [`cia402`]: [`cia402::Cia402Rig`], the CiA 402 master, simulated CiA 402 drives and the arm
//!   (`[bus] profile = "cia402"`).
//! * [`summary`]: the parts of a run's `summary.json`.
//!
//! Uses [`crate::sim`], [`crate::bus`] and [`crate::formats`]; used by the runs, the conformance
//! suite and the command line.

pub mod assemble;
pub mod cia402;
pub mod damiao;
pub mod inproc;
pub mod summary;
pub mod twoproc;

pub use inproc::{MasterEvent, MasterPort, Rig, COMPUTE_US};

use serde_json::Value;

use crate::bus::inproc::InProcessBus;
use crate::sim::node::Recorder;
use crate::sim::plant::PlantError;

/// What a scenario's run (`armbus demo`) needs of a rig, whichever drive profile it runs:
/// [`Rig`] (armbus drives), [`damiao::DamiaoRig`] (Damiao motors) or [`cia402::Cia402Rig`]
/// (CiA 402 drives).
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
        use armbus_firmware::runtime::Phase;
        matches!(self.master.phase(), Phase::SafeStop | Phase::Failed)
            .then(|| format!("{:?}: {:?}", self.master.phase(), self.master.stop_reason()))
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

impl<const N: usize> ScenarioRig<N> for damiao::DamiaoRig<N> {
    fn step(&mut self) -> Result<(), PlantError> {
        damiao::DamiaoRig::step(self)
    }
    fn braked(&self) -> bool {
        self.sim.braked()
    }
    fn bring_up_stopped(&self) -> Option<String> {
        use armbus_firmware::runtime::damiao::DamiaoPhase;
        matches!(self.master.phase(), DamiaoPhase::SafeStop { .. } | DamiaoPhase::Stopped | DamiaoPhase::Failed)
            .then(|| format!("{:?}: {:?}", self.master.phase(), self.master.stop_reason()))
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
        summary::motor_faults(&self.sim)
    }
    fn runtime_json(&self) -> Value {
        summary::damiao_runtime_json(&self.master)
    }
}

impl<const N: usize> ScenarioRig<N> for cia402::Cia402Rig<N> {
    fn step(&mut self) -> Result<(), PlantError> {
        cia402::Cia402Rig::step(self)
    }
    fn braked(&self) -> bool {
        self.sim.braked()
    }
    fn bring_up_stopped(&self) -> Option<String> {
        use armbus_firmware::runtime::cia402::Cia402Phase;
        matches!(self.master.phase(), Cia402Phase::SafeStop { .. } | Cia402Phase::Stopped | Cia402Phase::Failed)
            .then(|| format!("{:?}: {:?}", self.master.phase(), self.master.stop_reason()))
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
        summary::cia402_faults(&self.sim)
    }
    fn runtime_json(&self) -> Value {
        summary::cia402_runtime_json(&self.master)
    }
}
