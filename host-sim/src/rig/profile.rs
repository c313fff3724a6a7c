//! What the rig assembly needs of a drive profile whose bus the simulator plays
//! ([`HostProfile`]): its firmware master and simulated node for a scenario, and their parts of
//! `summary.json`. One implementation per profile, in its folder (`crate::profiles`); the rig
//! ([`crate::rig::played`]) and the two-program runs are written once over it.

use serde_json::Value;

use crate::bus::master::HostMaster;
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::sim::node::SimulatedNode;
use crate::Error;

/// A drive profile as the host assembles it, for N joints.
pub trait HostProfile<const N: usize> {
    /// The firmware master.
    type Master: HostMaster;
    /// The simulator's node: the drives and the arm.
    type Node: SimulatedNode<N>;
    /// The first identifier of the drives' state replies, less one (the bus's stale-frame fault
    /// repeats the reply of drive j on `STALE_ID_BASE + j + 1`).
    const STALE_ID_BASE: u32;

    /// The master of one law of a scenario with its gains times `gain_scale`; with
    /// `hold_enabled_pose` it holds the pose the arm is in at enable, not the start pose.
    ///
    /// # Errors
    /// An arm, law or gains that do not fit N joints or the profile.
    fn master_for(
        scenario: &Scenario,
        chain: &Chain,
        law_name: &str,
        gain_scale: f64,
        hold_enabled_pose: bool,
    ) -> Result<Self::Master, Error>;
    /// The simulated drives of a scenario and the arm at its start pose, with its wall, forces,
    /// sensor faults and recorder.
    ///
    /// # Errors
    /// An arm or start pose that does not fit N joints or the profile.
    fn node_for(scenario: &Scenario, chain: &Chain) -> Result<Self::Node, Error>;
    /// The periods the master's stop takes (its configuration's default `stop_cycles`).
    fn stop_cycles() -> u64;
    /// The node's drive count (the bus's nodes).
    fn drives(node: &Self::Node) -> usize;
    /// The drives that ended in a fault (`summary.json` → `faults`).
    fn faults_json(node: &Self::Node) -> Vec<Value>;
    /// The master's counters (`summary.json` → `runtime`).
    fn runtime_json(master: &Self::Master) -> Value;
    /// How the gain check at the bus rate models the profile's loop (`summary.json` →
    /// `gain_check` → `source`).
    fn gain_check_source(scenario: &Scenario) -> &'static str;
}

/// A run written once in a lower wing that takes a different path on each drive profile: the
/// registry (`crate::profiles::Profile::on`) picks the path, so that the run names no profile.
pub trait OnProfile<const N: usize> {
    /// What the run gives back.
    type Out;
    /// The run on armbus' own drives.
    fn native(self) -> Self::Out;
    /// The run on a profile whose bus the simulator plays.
    fn played<P: HostProfile<N>>(self) -> Self::Out;
}

/// The drive profiles as the lower wings see them: the registry (`crate::profiles::Registry`)
/// implements it and the command line hands it down, so that a run here picks its path by the
/// scenario's `[bus] profile` without naming a profile (and without importing the registry).
pub trait Profiles {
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
