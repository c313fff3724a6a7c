//! The native profile put together: the firmware's [`Master`], armbus' own drives ([`SimNode`])
//! and the arm on the in-process bus, in lockstep: [`Rig`], a [`ProfileRig`] of [`Native`]. The
//! plant advances exactly one control period per cycle, so a run is deterministic and as fast as
//! the CPU allows.
//!
//! One period of [`Rig::step`] at time t (the simulator's steps are those of [`super::node`]; the
//! native period order, [`Native`]'s [`HostProfile::step`]):
//!
//! 1. the drives' timers run ([`SimNode::poll`]); on the ideal bus their frames (and a babbler's)
//!    reach the master now;
//! 2. the master starts the cycle ([`Master::start_cycle`]): its frames (cycle frames, bring-up
//!    requests) go on the bus; on the ideal bus they and the drives' answers are delivered at
//!    once, and the master reads them, on the timed bus the period's traffic is arbitrated and
//!    timed;
//! 3. the arm moves from t to t + T ([`SimNode::advance`]); with [`Latch::EndOfPeriod`] (the
//!    ideal bus's default in `armbus demo`: the collapsed delay of `docs/protocol.md` §3.3) the
//!    drives then sample the arm and reply;
//! 4. at its deadline (t + T on the ideal bus, t + T − 100 µs on the timed one) the master reads
//!    the replies that have arrived and runs the law ([`Master::end_cycle`]); its torques go out
//!    with the next cycle frame.
//!
//! The same sequence runs across two processes over SocketCAN in [`crate::bus::lockstep`].

use armbus_firmware::law::{Controller, Reference};
use armbus_firmware::runtime::{Master, RuntimeConfig};
use armbus_protocol::{Layout, RawFrame};
use nalgebra::SVector;
use serde_json::{json, Value};

use super::node::SimNode;
use crate::bus::inproc::{BusMode, InProcessBus};
use crate::bus::COMPUTE_US;
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::assemble::{drive_options, layout_of, runtime_config, ScaledLaw};
use crate::rig::inproc::{MasterEvent, MasterPort};
use crate::rig::played::{profile_rig_for, ProfileRig};
use crate::rig::profile::{HostProfile, PlayedNode};
use crate::sim::drive::{DriveOptions, Latch};
use crate::sim::plant::{Plant, PlantError};
use crate::Error;

/// The native profile, as the host assembles it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Native;

/// Controller, N armbus drives and the arm.
pub type Rig<const N: usize> = ProfileRig<Native, N>;

impl<const N: usize> Rig<N> {
    /// A rig with ideal drives for `layout` on the ideal bus, the arm at rest at `q0`, the master
    /// configured with `config`.
    ///
    /// # Errors
    /// When the layout does not have N joints.
    pub fn new(
        layout: Layout,
        controller: Controller<f64, N>,
        reference: Reference<f64, N>,
        config: RuntimeConfig,
        q0: SVector<f64, N>,
        latch: Latch,
    ) -> Result<Self, armbus_protocol::Error> {
        Self::with_drives(layout, controller, reference, config, q0, DriveOptions { latch, ..Default::default() })
    }

    /// A rig whose drives have `options`.
    ///
    /// # Errors
    /// When the layout does not have N joints.
    pub fn with_drives(
        layout: Layout,
        controller: Controller<f64, N>,
        reference: Reference<f64, N>,
        config: RuntimeConfig,
        q0: SVector<f64, N>,
        options: DriveOptions,
    ) -> Result<Self, armbus_protocol::Error> {
        let plant = Plant::new(*controller.model(), q0);
        let master = Master::new(layout, controller, reference, config)?;
        Ok(Self {
            master,
            sim: SimNode::new(plant, options, config.period().clock_us()),
            bus: InProcessBus::new(BusMode::Ideal, N),
            port: MasterPort::default(),
        })
    }
}

/// A rig ready to run one law of a scenario on armbus' own drives: master, drives with the
/// scenario's options, arm with its wall, forces, faults and recorder, on the scenario's
/// in-process bus ([`profile_rig_for`] of [`Native`], the gains as written).
///
/// # Errors
/// Setup failures, as text.
pub fn rig_for<const N: usize>(scenario: &Scenario, chain: &Chain, law_name: &str) -> Result<Rig<N>, Error> {
    profile_rig_for::<Native, N>(scenario, chain, law_name, 1.0)
}

/// The drives that ended in a fault (`summary.json` → `faults`): `{"node", "fault"}` each.
pub fn drive_faults<const N: usize>(sim: &SimNode<N>) -> Vec<Value> {
    sim.drives
        .iter()
        .filter(|d| d.fault() != armbus_protocol::node::FaultCode::None)
        .map(|d| json!({"node": d.node().get(), "fault": d.fault().name()}))
        .collect()
}

impl<const N: usize> PlayedNode<N> for SimNode<N> {
    crate::rig::profile::played_node_fields!();
}

impl<const N: usize> HostProfile<N> for Native {
    type Master = Master<f64, N>;
    type Node = SimNode<N>;
    // A stale fault repeats drive j's state reply, 0x101 + j (`docs/protocol.md`).
    const STALE_ID_BASE: u32 = 0x100;

    fn master_over(scenario: &Scenario, law: ScaledLaw<N>, _hold_enabled_pose: bool) -> Result<Self::Master, Error> {
        let (controller, reference) = law;
        let layout = layout_of::<N>(scenario, None)?;
        Ok(Master::new(layout, controller, reference, runtime_config(scenario))?)
    }
    fn node_around(scenario: &Scenario, plant: Plant<N>) -> Result<Self::Node, Error> {
        Ok(SimNode::new(plant, drive_options(scenario), scenario.period().clock_us()))
    }
    fn node_in_real_time(scenario: &Scenario, chain: &Chain) -> Result<Self::Node, Error> {
        // In real time the drives latch their replies at SYNC, on any bus.
        let model = chain.model::<N>(scenario.gravity_m_s2())?;
        let q0 = scenario.start::<N>()?;
        crate::rig::assemble::check_against_arm(scenario, &model, &q0)?;
        let options = DriveOptions { latch: Latch::OnSync, ..drive_options(scenario) };
        let mut node = SimNode::new(Plant::new(model, q0), options, scenario.period().clock_us());
        node.surround(scenario, q0);
        Ok(node)
    }
    fn stop_cycles() -> u64 {
        // None: the master stops its drives with a command, their watchdogs do the rest.
        0
    }
    fn faults_json(node: &Self::Node) -> Vec<Value> {
        drive_faults(node)
    }
    fn runtime_json(master: &Self::Master) -> Value {
        crate::rig::summary::runtime_json(master)
    }
    fn gain_check_source(_: &Scenario) -> &'static str {
        "armbus gains: the exact discrete-time model at the bus rate, the drives' loops as [drive] says"
    }

    fn step(
        master: &mut Master<f64, N>,
        sim: &mut SimNode<N>,
        bus: &mut InProcessBus,
        port: &mut MasterPort,
    ) -> Result<(), PlantError> {
        let t = sim.t_us;
        let period = sim.period_us;
        bus.faults.t0_us = sim.t0_us;
        for (j, f) in sim.poll() {
            bus.send(t, Some(j), f);
        }
        if !bus.timed() {
            if let Some(id) = bus.faults.babble_id(t) {
                if let Some(f) = RawFrame::new_standard(id, &[0xFF; 8], false, false) {
                    for _ in 0..crate::sim::faults::IDEAL_BABBLE_FRAMES {
                        bus.send(t, Some(crate::bus::inproc::ROGUE), f);
                    }
                    bus.faults.stats.babbled += crate::sim::faults::IDEAL_BABBLE_FRAMES as u64;
                }
            }
            bus.run(t, sim, &mut port.inbox);
        }
        // The master's side: reads what has arrived, starts the cycle, puts its frames on the bus.
        port.now_us = t;
        master.receive_all(t, port);
        port.event(MasterEvent::Start(t));
        master.start_cycle(t);
        master.flush(port);
        for f in std::mem::take(&mut port.sent) {
            bus.send(t, None, f);
        }
        let deadline = if bus.timed() {
            bus.run(t + period, sim, &mut port.inbox);
            t + period - COMPUTE_US.min(period / 2)
        } else {
            bus.run(t, sim, &mut port.inbox);
            port.now_us = t;
            master.receive_all(t, port);
            t + period
        };
        let replies = sim.advance()?;
        let t1 = sim.t_us;
        for (j, f) in replies {
            bus.send(t1, Some(j), f);
        }
        if !bus.timed() {
            bus.run(t1, sim, &mut port.inbox);
        }
        bus.faults.t0_us = sim.t0_us;
        port.now_us = deadline;
        master.receive_all(deadline, port);
        port.event(MasterEvent::End(t1));
        master.end_cycle(t1);
        Ok(())
    }
}
