//! What the rig assembly needs of a drive profile whose bus the simulator plays
//! ([`HostProfile`]): its firmware master and simulated node for a scenario, and their parts of
//! `summary.json`. One implementation per profile, in its folder (`crate::profiles`); the rig
//! ([`crate::rig::played`]) and the two-program runs are written once over it, and so is how a
//! master and a node are built from a scenario (the provided items, over [`PlayedNode`]).

use nalgebra::SVector;
use serde_json::Value;

use armbus_firmware::bus::CanBus;

use crate::bus::inproc::{deadline_us, InProcessBus};
use crate::bus::master::HostMaster;
use crate::formats::scenario::{Catalog, Scenario};
use crate::formats::urdf::Chain;
use crate::rig::assemble::{check_against_arm, scaled_controller, ScaledLaw};
use crate::rig::inproc::MasterPort;
use crate::sim::node::SimulatedNode;
use crate::sim::plant::{Plant, PlantError};
use crate::sim::ticked::{TickedDrive, TickedNode};
use crate::Error;

/// A drive profile as the host assembles it, for N joints: what is the profile's own (its master
/// over a scenario's law, its drives around the arm, its parts of `summary.json`); how a master and
/// a node are built from a scenario is written once here, in the provided items.
pub trait HostProfile<const N: usize> {
    /// The firmware master (with its reference generator's entry point).
    type Master: HostMaster + crate::bus::master::TargetMaster<N>;
    /// The simulator's node: the drives and the arm.
    type Node: SimulatedNode<N> + PlayedNode<N>;
    /// The first identifier of the drives' state replies, less one (the bus's stale-frame fault
    /// repeats the reply of drive j on `STALE_ID_BASE + j + 1`).
    const STALE_ID_BASE: u32;
    /// The simulated joints have holding brakes: the default stop policy is SS1 then the brakes,
    /// otherwise SS2 for a lost, faulted or nonsense-reading drive ([`crate::formats::scenario::StopSpec::policy_for_arm`]).
    const BRAKES: bool = false;

    /// What the profile refuses of a scenario before anything is built (an arm it has no drives
    /// for); nothing by default.
    ///
    /// # Errors
    /// A scenario the profile cannot drive.
    fn fits(scenario: &Scenario) -> Result<(), Error> {
        let _ = scenario;
        Ok(())
    }
    /// The master of a scenario over `law`, one of its laws with its controller and reference
    /// ([`scaled_controller`]); with `hold_enabled_pose` it holds the pose the arm is in at
    /// enable, not the start pose.
    ///
    /// # Errors
    /// A scenario whose drives do not fit N joints or the profile.
    fn master_over(scenario: &Scenario, law: ScaledLaw<N>, hold_enabled_pose: bool) -> Result<Self::Master, Error>;
    /// The simulated drives of a scenario around the arm `plant`, at its start pose (the
    /// scenario's wall, forces, sensor faults and recorder are set after, by [`Self::node_for`]).
    ///
    /// # Errors
    /// A scenario whose drives do not fit N joints or the profile.
    fn node_around(scenario: &Scenario, plant: Plant<N>) -> Result<Self::Node, Error>;
    /// The periods the master's stop takes (its configuration's default `stop_cycles`).
    fn stop_cycles() -> u64;
    /// The drives that ended in a fault (`summary.json` → `faults`).
    fn faults_json(node: &Self::Node) -> Vec<Value>;
    /// The master's counters (`summary.json` → `runtime`).
    fn runtime_json(master: &Self::Master) -> Value;
    /// How the gain check at the bus rate models the profile's loop (`summary.json` →
    /// `gain_check` → `source`).
    fn gain_check_source(scenario: &Scenario) -> &'static str;

    /// The master of one law of a scenario with its gains times `gain_scale`; with
    /// `hold_enabled_pose` it holds the pose the arm is in at enable, not the start pose:
    /// [`Self::fits`], [`scaled_controller`], [`Self::master_over`].
    ///
    /// # Errors
    /// An arm, law or gains that do not fit N joints or the profile.
    fn master_for(
        scenario: &Scenario,
        chain: &Chain,
        law_name: &str,
        gain_scale: f64,
        hold_enabled_pose: bool,
    ) -> Result<Self::Master, Error> {
        Self::fits(scenario)?;
        let law = scaled_controller::<N>(scenario, chain, law_name, gain_scale)?;
        let mut master = Self::master_over(scenario, law, hold_enabled_pose)?;
        master.set_stop_policy(scenario.stop.policy_for_arm(Self::BRAKES));
        Ok(master)
    }
    /// The simulated drives of a scenario and the arm at its start pose, with its wall, forces,
    /// sensor faults and recorder: [`Self::fits`], the arm checked against the scenario,
    /// [`Self::node_around`], [`PlayedNode::surround`].
    ///
    /// # Errors
    /// An arm or start pose that does not fit N joints or the profile.
    fn node_for(scenario: &Scenario, chain: &Chain) -> Result<Self::Node, Error> {
        Self::fits(scenario)?;
        let model = chain.model::<N>(scenario.gravity_m_s2())?;
        let q0 = scenario.start::<N>()?;
        check_against_arm(scenario, &model, &q0)?;
        let mut node = Self::node_around(scenario, Plant::new(model, q0))?;
        node.surround(scenario, q0);
        Ok(node)
    }
    /// The node's drive count (the bus's nodes).
    fn drives(node: &Self::Node) -> usize {
        node.drive_count()
    }
    /// The simulated drives of a scenario as `armbus sim` runs them in real time; by default as
    /// in lockstep ([`Self::node_for`]).
    ///
    /// # Errors
    /// As [`Self::node_for`].
    fn node_in_real_time(scenario: &Scenario, chain: &Chain) -> Result<Self::Node, Error> {
        Self::node_for(scenario, chain)
    }

    /// One control period of the profile's in-process rig ([`crate::rig::played::ProfileRig`]) at
    /// the node's time t. By default the period of a profile whose bus the simulator plays:
    ///
    /// 1. the node's period begins ([`SimulatedNode::poll`]: the drives' time-driven frames, the
    ///    brakes, a row of the recording);
    /// 2. the master reads what is left, starts the cycle (its commands, or a bring-up request)
    ///    and puts its frames on the bus; on the timed bus they and the drives' immediate answers
    ///    are arbitrated and timed, and each drive sees a frame at its end (the arm moved there
    ///    first); on the ideal bus all of it happens at t;
    /// 3. the arm moves to t + T ([`SimulatedNode::advance`]);
    /// 4. at its deadline (t + T − 100 µs timed, t + T ideal) the master reads the replies that
    ///    have arrived and runs the law ([`HostMaster::end_cycle`]); its commands go out at t + T.
    ///
    /// A command thus acts one period after the replies it was computed from, on either bus. (The
    /// native profile has its own order: `crate::profiles::native::rig`.)
    ///
    /// # Errors
    /// When the arm's dynamics fail (a singular M, a diverged state).
    fn step(
        master: &mut Self::Master,
        sim: &mut Self::Node,
        bus: &mut InProcessBus,
        port: &mut MasterPort,
    ) -> Result<(), PlantError> {
        let read = |master: &mut Self::Master, port: &mut MasterPort, t: u64| {
            port.now_us = t;
            while let Ok(f) = port.receive() {
                master.handle_frame(t, &f);
            }
        };
        let t = sim.t_us();
        let period = sim.period_us();
        bus.faults.t0_us = sim.t0_us();
        for (j, f) in sim.poll() {
            bus.send(t, Some(j), f);
        }
        read(master, port, t);
        master.start_cycle(t);
        master.flush(port);
        for f in std::mem::take(&mut port.sent) {
            bus.send(t, None, f);
        }
        let until = if bus.timed() { t + period } else { t };
        bus.run(until, sim, &mut port.inbox);
        let deadline = deadline_us(bus, t, period);
        sim.advance()?;
        read(master, port, deadline);
        master.end_cycle(deadline);
        Ok(())
    }
}

/// What the host needs of a played profile's node beside its steps ([`SimulatedNode`]): its
/// drive count, its arm, and a scenario's surroundings.
pub trait PlayedNode<const N: usize> {
    /// Its drives (the joints', then a gripper's if any).
    fn drive_count(&self) -> usize;
    /// The arm.
    fn plant(&self) -> &Plant<N>;
    /// Takes a scenario's surroundings: the arm's wall, the forces at the tool, the sensor faults
    /// and the recorder of a run from `q0`.
    fn surround(&mut self, scenario: &Scenario, q0: SVector<f64, N>);
}

/// Implements [`PlayedNode`] for a node whose fields are `drives`, `plant`, `wrench`, `faults` and
/// `recorder` (the shared [`TickedNode`], the native profile's node).
macro_rules! played_node_fields {
    () => {
        fn drive_count(&self) -> usize {
            self.drives.len()
        }
        fn plant(&self) -> &$crate::sim::plant::Plant<N> {
            &self.plant
        }
        fn surround(&mut self, scenario: &$crate::formats::scenario::Scenario, q0: nalgebra::SVector<f64, N>) {
            self.plant.wall = $crate::rig::assemble::wall_of(scenario);
            $crate::rig::assemble::set_end_stops(&mut self.plant, scenario, &q0);
            self.wrench = $crate::rig::assemble::wrench_fn(scenario);
            self.faults = $crate::sim::faults::FaultInjector::new(&scenario.faults, N);
            self.recorder = Some($crate::rig::assemble::recorder_for(scenario, q0));
        }
    };
}

pub(crate) use played_node_fields;

impl<D: TickedDrive, const N: usize> PlayedNode<N> for TickedNode<D, N> {
    played_node_fields!();
}

/// A run written once in a lower wing that takes a different path on each drive profile: the
/// registry (`crate::profiles::Profile::on`) picks the path, so that the run names no profile.
pub trait OnProfile<const N: usize> {
    /// What the run gives back.
    type Out;
    /// The run on armbus' own drives, whose profile `P` is (the native path: no gain check at
    /// the bus rate, the drives on the bus themselves, the firmware `Master`'s own options).
    fn native<P: HostProfile<N>>(self) -> Self::Out;
    /// The run on a profile whose bus the simulator plays.
    fn played<P: HostProfile<N>>(self) -> Self::Out;
}

/// The drive profiles as the lower wings see them: the registry (`crate::profiles::Registry`)
/// implements it and the command line hands it down, so that a run here picks its path by the
/// scenario's `[bus] profile` without naming a profile (and without importing the registry).
pub trait Profiles {
    /// What the scenario format is told of the profiles (their rules, the built-in scenarios).
    fn catalog(&self) -> &'static Catalog;

    /// `run` on the profile named `profile` (`[bus] profile`; a name the registry does not know
    /// takes armbus' own drives).
    fn on<const N: usize, R: OnProfile<N>>(&self, profile: &str, run: R) -> R::Out;

    /// The gain check of one law of a scenario at its bus rate on profile `P` (`armbus gains`):
    /// the scale its gains run with and the check's figures for `gain_check`. The registry hands
    /// down the runs' check (`crate::runs::demo::gain_verdict`), which the rig may not import.
    ///
    /// # Errors
    /// The law is unstable at this rate and the scenario does not let the check fit its gains.
    fn gain_verdict<P: HostProfile<N>, const N: usize>(
        &self,
        scenario: &Scenario,
        chain: &Chain,
        law_name: &str,
    ) -> Result<(f64, Value), Error>;
}
