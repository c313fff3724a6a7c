//! A profile whose bus the simulator plays put together ([`ProfileRig`]): the profile's firmware
//! master, its simulated drives ([`HostProfile::Node`]) and the arm, on the in-process bus, in
//! lockstep, as [`super::Rig`] is for armbus' own drives.
//!
//! One period of [`ProfileRig::step`] at time t:
//!
//! 1. the node's period begins ([`SimulatedNode::poll`]: the drives' time-driven frames, the
//!    brakes, a row of the recording);
//! 2. the master reads what is left, starts the cycle (its commands, or a bring-up request) and
//!    puts its frames on the bus; on the timed bus they and the drives' immediate answers are
//!    arbitrated and timed, and each drive sees a frame at its end (the arm moved there first); on
//!    the ideal bus all of it happens at t;
//! 3. the arm moves to t + T ([`SimulatedNode::advance`]);
//! 4. at its deadline (t + T − 100 µs timed, t + T ideal) the master reads the replies that have
//!    arrived and runs the law ([`HostMaster::end_cycle`]); its commands go out at t + T.
//!
//! A command thus acts one period after the replies it was computed from, on either bus.

use armbus_firmware::bus::CanBus;
use serde_json::Value;

use crate::bus::inproc::{deadline_us, InProcessBus};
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

    fn read(&mut self, t: u64) {
        self.port.now_us = t;
        while let Ok(f) = self.port.receive() {
            self.master.handle_frame(t, &f);
        }
    }

    /// One control period (see the module docs).
    ///
    /// # Errors
    /// When the arm's dynamics fail (a singular M, a diverged state).
    pub fn step(&mut self) -> Result<(), PlantError> {
        let t = self.sim.t_us();
        let period = self.sim.period_us();
        self.bus.faults.t0_us = self.sim.t0_us();
        for (j, f) in self.sim.poll() {
            self.bus.send(t, Some(j), f);
        }
        self.read(t);
        self.master.start_cycle(t);
        self.master.flush(&mut self.port);
        for f in std::mem::take(&mut self.port.sent) {
            self.bus.send(t, None, f);
        }
        let until = if self.bus.timed() { t + period } else { t };
        self.bus.run(until, &mut self.sim, &mut self.port.inbox);
        let deadline = deadline_us(&self.bus, t, period);
        self.sim.advance()?;
        self.read(deadline);
        self.master.end_cycle(deadline);
        Ok(())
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
}
