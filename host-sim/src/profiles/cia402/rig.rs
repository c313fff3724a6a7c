//! The CiA 402 profile put together (`docs/cia402.md`): the firmware's [`Cia402Master`], simulated
//! CiA 402 drives on nodes 1..=N ([`Cia402Node`]) and the arm, on the in-process bus, in lockstep:
//! [`Cia402Rig`], a [`ProfileRig`] of [`Cia402`] (its period in [`crate::rig::played`]).
//!
//! One period at time t: the drives' time-driven frames (heartbeats) and a row of the recording;
//! the master reads what is left, starts the cycle (SYNC, one RPDO1 per drive, its heartbeat; or a
//! bring-up SDO per drive) and puts its frames on the bus, where they and the drives' answers (the
//! TPDOs after the SYNC) are arbitrated and timed; the arm moves to t + T; at its deadline
//! (t + T − 100 µs) the master reads the TPDOs that have arrived and runs the law; its RPDOs go out
//! after the next SYNC.

use armbus_firmware::runtime::cia402::{Cia402Config, Cia402Drive, Cia402Master};
use serde_json::{json, Value};

use super::drive::dictionary::PEAK_PERMILLE;
use super::drive::Cia402Options;
use super::node::{cia402_node, Cia402Node};
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::assemble::ScaledLaw;
use crate::rig::played::{profile_rig_for, ProfileRig};
use crate::rig::profile::HostProfile;
use crate::sim::plant::Plant;
use crate::Error;

/// A drive's rated torque where the scenario gives none, N·m.
pub const DEFAULT_RATED_NM: f64 = 10.0;

/// The CiA 402 profile, as the host assembles it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cia402;

/// Master, drives and arm.
pub type Cia402Rig<const N: usize> = ProfileRig<Cia402, N>;

/// The rated torque of each joint's drive, mN·m (`[drive] rated_torque_nm`, default 10 N·m).
///
/// # Errors
/// A list of another length than the arm's joints.
pub fn rated_mnm<const N: usize>(scenario: &Scenario) -> Result<[u32; N], Error> {
    let r = &scenario.drive.rated_torque_nm;
    if !r.is_empty() && r.len() != N {
        return Err(Error::invalid("drive.rated_torque_nm", format!("{} values for {N} joints", r.len())));
    }
    Ok(core::array::from_fn(|j| (r.get(j).copied().unwrap_or(DEFAULT_RATED_NM) * 1000.0).round() as u32))
}

/// The CiA 402 master of one law of a scenario with its gains times `gain_scale`.
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn cia402_master_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<Cia402Master<f64, N>, Error> {
    cia402_master_holding::<N>(scenario, chain, law_name, gain_scale, false)
}

/// [`cia402_master_for`], with `hold_enabled_pose`: it holds the pose the arm is in at enable, not
/// the scenario's start pose (a real arm) ([`HostProfile::master_for`]).
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn cia402_master_holding<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
    hold_enabled_pose: bool,
) -> Result<Cia402Master<f64, N>, Error> {
    <Cia402 as HostProfile<N>>::master_for(scenario, chain, law_name, gain_scale, hold_enabled_pose)
}

/// The simulated drives of a scenario on the CiA 402 profile and the arm at its start pose, with
/// its wall, forces, sensor faults and recorder ([`HostProfile::node_for`]).
///
/// # Errors
/// An arm or start pose that does not fit N joints.
pub fn cia402_node_for<const N: usize>(scenario: &Scenario, chain: &Chain) -> Result<Cia402Node<N>, Error> {
    <Cia402 as HostProfile<N>>::node_for(scenario, chain)
}

/// A rig ready to run one law of a scenario on the CiA 402 profile with its gains times
/// `gain_scale`.
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn cia402_rig_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<Cia402Rig<N>, Error> {
    profile_rig_for::<Cia402, N>(scenario, chain, law_name, gain_scale)
}

/// The CiA 402 drives that ended in a fault (`summary.json` → `faults`): node and error code.
pub fn cia402_faults<const N: usize>(sim: &Cia402Node<N>) -> Vec<Value> {
    use armbus_protocol::canopen::cia402::{objects, State};
    sim.drives
        .iter()
        .filter(|d| matches!(d.state(), State::Fault | State::FaultReactionActive))
        .map(|d| json!({"node": d.node(), "fault": format!("{:#06x}", d.dictionary().value(&objects::ERROR_CODE))}))
        .collect()
}

/// The CiA 402 master's counters as JSON (`summary.json` → `runtime`; the keys the native master
/// shares with it keep their names).
pub fn cia402_runtime_json<const N: usize>(m: &Cia402Master<f64, N>) -> Value {
    let d = m.diagnostics();
    json!({
        "profile": "cia402",
        "phase": format!("{:?}", m.phase()),
        "stop_reason": m.stop_reason().map(|s| format!("{s:?}")),
        "stop_category": m.stop_category().map(crate::formats::scenario::stop_category_name),
        "holding": crate::bus::master::holding_json(m.holding()),
        "cycles": d.cycles,
        "commanded_cycles": d.commanded_cycles,
        "missed_cycles": d.missing_tpdos,
        "duplicate_tpdos": d.duplicate_tpdos,
        "emcy_frames": d.emcy_frames,
        "unexpected_frames": d.unexpected_frames,
        "saturated_torques": d.saturated_torques,
        "tx_dropped": d.tx_dropped,
        "damping_path": m.config().damping_path,
        "velocity_gains_nm_s_rad": m.velocity_gains_unm_s().iter().map(|g| f64::from(*g) * 1e-6).collect::<Vec<_>>(),
    })
}

impl<const N: usize> HostProfile<N> for Cia402 {
    type Master = Cia402Master<f64, N>;
    type Node = Cia402Node<N>;
    // A stale fault repeats a drive's TPDO2 (position and velocity: CANopen has no counter on it).
    const STALE_ID_BASE: u32 = 0x280;
    // The simulated joints hold their brakes out of a torque state (`node.rs`).
    const BRAKES: bool = true;

    fn master_over(scenario: &Scenario, law: ScaledLaw<N>, hold_enabled_pose: bool) -> Result<Self::Master, Error> {
        let (controller, reference) = law;
        let config = Cia402Config {
            period_us: scenario.control.period_us,
            hold_enabled_pose,
            damping_path: scenario.drive.local_damping,
            damping_fraction_permille: (scenario.drive.damping_fraction.clamp(0.0, 1.0) * 1000.0).round() as u16,
            // Under gravity the SS1 keeps the load (docs/cia402.md §18); without it there is none to
            // keep, and the stop is the quick stop of every drive the master checker's rules describe.
            stop_holds_load: scenario.gravity_m_s2().norm() > 0.0,
            ..Default::default()
        };
        let rated = rated_mnm::<N>(scenario)?;
        let drives: [Cia402Drive; N] = core::array::from_fn(|j| Cia402Drive {
            node: j as u8 + 1,
            rated_torque_mnm: rated[j],
            peak_permille: PEAK_PERMILLE,
        });
        Ok(Cia402Master::new(controller, reference, config, drives))
    }
    fn node_around(scenario: &Scenario, plant: Plant<N>) -> Result<Self::Node, Error> {
        let options = Cia402Options { loop_hz: f64::from(scenario.motor_loop_hz()), ..Default::default() };
        Ok(cia402_node(plant, &rated_mnm::<N>(scenario)?, options, scenario.period().clock_us()))
    }
    fn stop_cycles() -> u64 {
        u64::from(Cia402Config::default().stop_cycles)
    }
    fn faults_json(node: &Self::Node) -> Vec<Value> {
        cia402_faults(node)
    }
    fn runtime_json(master: &Self::Master) -> Value {
        cia402_runtime_json(master)
    }
    fn gain_check_source(scenario: &Scenario) -> &'static str {
        if scenario.drive.local_damping {
            "armbus gains: the exact discrete-time model at the bus rate, the drives' velocity loops (CSV, the velocity gain 0x2000 fixed at bring-up from the law's diagonal at the start pose) at their loop rate, the law's torque in the torque offset over the bus with one period of delay"
        } else {
            "armbus gains: the exact discrete-time model at the bus rate, the whole law over the bus with one period of delay (cyclic synchronous torque: no drive-local damping)"
        }
    }
}
