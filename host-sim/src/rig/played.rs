//! A profile's rig put together ([`ProfileRig`]): the profile's firmware master, its simulated
//! drives ([`HostProfile::Node`]) and the arm, on the in-process bus, in lockstep: one control
//! period a step ([`HostProfile::step`]: the period of a profile whose bus the simulator plays, or
//! the profile's own order), deterministic.

use serde_json::Value;

use crate::bus::inproc::InProcessBus;
use crate::bus::master::HostMaster;
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::assemble::bus_for;
use crate::rig::inproc::MasterPort;
use crate::rig::profile::HostProfile;
use crate::rig::ScenarioRig;
use crate::sim::node::{Recorder, SimulatedNode};
use crate::sim::plant::PlantError;
use crate::Error;

/// Master, drives and arm of profile `P`.
pub struct ProfileRig<P: HostProfile<N>, const N: usize> {
    /// The bus master.
    pub master: P::Master,
    /// The drives and the arm.
    pub sim: P::Node,
    /// The in-process bus.
    pub bus: InProcessBus,
    /// The master's bus port.
    pub port: MasterPort,
}

impl<P: HostProfile<N>, const N: usize> ProfileRig<P, N> {
    /// Simulated time, µs.
    pub fn t_us(&self) -> u64 {
        self.sim.t_us()
    }

    /// `true` while the brakes hold the arm (not every drive enabled yet).
    pub fn braked(&self) -> bool {
        self.sim.braked()
    }

    /// One control period ([`HostProfile::step`]).
    ///
    /// # Errors
    /// When the arm's dynamics fail (a singular M, a diverged state).
    pub fn step(&mut self) -> Result<(), PlantError> {
        P::step(&mut self.master, &mut self.sim, &mut self.bus, &mut self.port)
    }
}

/// A rig ready to run one law of a scenario on profile `P` with its gains times `gain_scale`:
/// [`HostProfile::master_for`], [`HostProfile::node_for`], on the scenario's in-process bus.
///
/// # Errors
/// An arm, law or gains that do not fit N joints or the profile.
pub fn profile_rig_for<P: HostProfile<N>, const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<ProfileRig<P, N>, Error> {
    let master = P::master_for(scenario, chain, law_name, gain_scale, false)?;
    let sim = P::node_for(scenario, chain)?;
    let mut bus = bus_for(scenario, P::drives(&sim));
    bus.faults.state_id_base = P::STALE_ID_BASE;
    Ok(ProfileRig { master, sim, bus, port: MasterPort::default() })
}

impl<P: HostProfile<N>, const N: usize> ScenarioRig<N> for ProfileRig<P, N> {
    fn step(&mut self) -> Result<(), PlantError> {
        ProfileRig::step(self)
    }
    fn braked(&self) -> bool {
        self.sim.braked()
    }
    fn bring_up_stopped(&self) -> Option<String> {
        self.master.bring_up_stopped()
    }
    fn t_us(&self) -> u64 {
        self.sim.t_us()
    }
    fn t0_us(&self) -> Option<u64> {
        self.sim.t0_us()
    }
    fn recorder(&self) -> Option<&Recorder<N>> {
        self.sim.recorder()
    }
    fn take_recorder(&mut self) -> Option<Recorder<N>> {
        self.sim.take_recorder()
    }
    fn bus(&self) -> &InProcessBus {
        &self.bus
    }
    fn bus_mut(&mut self) -> &mut InProcessBus {
        &mut self.bus
    }
    fn faults_json(&self) -> Vec<Value> {
        P::faults_json(&self.sim)
    }
    fn runtime_json(&self) -> Value {
        P::runtime_json(&self.master)
    }
    fn targets(&mut self) -> &mut dyn crate::bus::master::TargetMaster<N> {
        &mut self.master
    }
    fn arm_pose(&self) -> (nalgebra::SVector<f64, N>, nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>) {
        let plant = crate::rig::profile::PlayedNode::plant(&self.sim);
        let (p, r) = armbus_firmware::kinematics::tool_pose(&plant.model, &plant.q_rad);
        (plant.q_rad, p, r)
    }
}
