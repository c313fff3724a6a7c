//! The Damiao profile put together (`docs/damiao.md`): the firmware's [`DamiaoMaster`], the
//! simulated motors of the OpenArm arm ([`MotorNode`]) and the arm, on the in-process bus, in
//! lockstep: [`DamiaoRig`], a [`ProfileRig`] of [`Damiao`] (its period in [`crate::rig::played`]).
//! On the ideal bus all of a period's traffic happens at t; a command acts one period after the
//! replies it was computed from, on either bus.

use armbus_firmware::runtime::damiao::{DamiaoConfig, DamiaoMaster};
use armbus_protocol::damiao::{Motor, OPENARM_V10};
use serde_json::{json, Value};

use super::motor::DamiaoOptions;
use super::node::{motor_node, MotorNode};
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::assemble::ScaledLaw;
use crate::rig::played::{profile_rig_for, ProfileRig};
use crate::rig::profile::HostProfile;
use crate::sim::plant::Plant;
use crate::Error;

/// The gripper's hold (`kp` N·m/rad, `kd` N·m·s/rad): openarm_ros2's defaults for it.
pub const GRIPPER_HOLD: (f64, f64) = (5.0, 0.1);

/// The Damiao profile, as the host assembles it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Damiao;

/// Master, motors and arm.
pub type DamiaoRig<const N: usize> = ProfileRig<Damiao, N>;

/// The motors of N joints on the Damiao profile: the OpenArm v1.0 table's first N, then with a
/// gripper its eighth.
///
/// # Errors
/// More joints than the table has.
pub fn motors_for(n: usize, gripper: bool) -> Result<Vec<Motor>, Error> {
    let joints = OPENARM_V10.len() - 1;
    if n > joints {
        return Err(Error::invalid(
            "bus.profile",
            format!(
                "the Damiao profile has the OpenArm v1.0 motor table: {joints} joint motors, the arm has {n} joints"
            ),
        ));
    }
    let mut m: Vec<Motor> = OPENARM_V10.iter().take(n).copied().collect();
    if gripper {
        m.extend(OPENARM_V10.last().copied());
    }
    Ok(m)
}

/// The Damiao master of one law of a scenario with its gains times `gain_scale` (and the
/// gripper's hold if the scenario has one); with `hold_enabled_pose` it holds the pose the arm is
/// in at enable, not the scenario's start pose ([`HostProfile::master_for`]).
///
/// # Errors
/// An arm, law or gains that do not fit N joints or the motor table.
pub fn damiao_master_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
    hold_enabled_pose: bool,
) -> Result<DamiaoMaster<f64, N>, Error> {
    <Damiao as HostProfile<N>>::master_for(scenario, chain, law_name, gain_scale, hold_enabled_pose)
}

/// The simulated motors of a scenario on the Damiao profile and the arm at its start pose, with
/// its wall, forces, sensor faults and recorder ([`HostProfile::node_for`]).
///
/// # Errors
/// An arm or start pose that does not fit N joints or the motor table.
pub fn motor_node_for<const N: usize>(scenario: &Scenario, chain: &Chain) -> Result<MotorNode<N>, Error> {
    <Damiao as HostProfile<N>>::node_for(scenario, chain)
}

/// A rig ready to run one law of a scenario on the Damiao profile with its gains times
/// `gain_scale`: [`damiao_master_for`], [`motor_node_for`], on the scenario's in-process bus.
///
/// # Errors
/// An arm, law or gains that do not fit N joints or the motor table.
pub fn damiao_rig_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<DamiaoRig<N>, Error> {
    profile_rig_for::<Damiao, N>(scenario, chain, law_name, gain_scale)
}

/// The Damiao motors that ended in a fault status: `{"node"` (the motor's send id)`, "fault"}`.
pub fn motor_faults<const N: usize>(sim: &MotorNode<N>) -> Vec<Value> {
    sim.drives
        .iter()
        .filter(|m| m.status().is_fault())
        .map(|m| json!({"node": m.motor().ids.send, "fault": format!("{:?}", m.status())}))
        .collect()
}

/// The Damiao master's counters as JSON (`summary.json` → `runtime`; the keys the native master
/// shares with it keep their names).
pub fn damiao_runtime_json<const N: usize>(m: &DamiaoMaster<f64, N>) -> Value {
    let d = m.diagnostics();
    json!({
        "profile": "damiao",
        "phase": format!("{:?}", m.phase()),
        "stop_reason": m.stop_reason().map(|s| format!("{s:?}")),
        "stop_category": m.stop_category().map(crate::formats::scenario::stop_category_name),
        "holding": crate::bus::master::holding_json(m.holding()),
        "cycles": d.cycles,
        "commanded_cycles": d.commanded_cycles,
        "missed_cycles": d.missing_replies,
        "duplicate_replies": d.duplicate_replies,
        "unexpected_frames": d.unexpected_frames,
        "saturated_kd": d.saturated_kd,
        "saturated_torques": d.saturated_torques,
        "tx_dropped": d.tx_dropped,
    })
}

impl<const N: usize> HostProfile<N> for Damiao {
    type Master = DamiaoMaster<f64, N>;
    type Node = MotorNode<N>;
    // A stale fault repeats motor j's state reply, 0x11 + j (`docs/damiao.md`).
    const STALE_ID_BASE: u32 = 0x10;

    fn fits(scenario: &Scenario) -> Result<(), Error> {
        motors_for(N, scenario.bus.gripper).map(drop)
    }
    fn master_over(scenario: &Scenario, law: ScaledLaw<N>, hold_enabled_pose: bool) -> Result<Self::Master, Error> {
        let motors = motors_for(N, scenario.bus.gripper)?;
        let (controller, reference) = law;
        let config = DamiaoConfig {
            period_us: scenario.control.period_us,
            damping_fraction_permille: (scenario.drive.damping_fraction * 1000.0).round() as u16,
            fd_brs: scenario.bus.kind == "fd",
            hold_enabled_pose,
            ..Default::default()
        };
        let joint_motors: [Motor; N] = core::array::from_fn(|k| motors.get(k).copied().unwrap_or(OPENARM_V10[0]));
        let mut master = DamiaoMaster::new(controller, reference, config, joint_motors);
        if let Some(g) = motors.get(N) {
            master = master.with_gripper(*g, GRIPPER_HOLD.0, GRIPPER_HOLD.1);
        }
        Ok(master)
    }
    fn node_around(scenario: &Scenario, plant: Plant<N>) -> Result<Self::Node, Error> {
        let motors = motors_for(N, scenario.bus.gripper)?;
        let fd = scenario.bus.kind == "fd";
        let options = DamiaoOptions { loop_hz: f64::from(scenario.motor_loop_hz()), fd_brs: fd, ..Default::default() };
        Ok(motor_node(plant, &motors, options, scenario.period().clock_us()))
    }
    fn stop_cycles() -> u64 {
        u64::from(DamiaoConfig::default().stop_cycles)
    }
    fn faults_json(node: &Self::Node) -> Vec<Value> {
        motor_faults(node)
    }
    fn runtime_json(master: &Self::Master) -> Value {
        damiao_runtime_json(master)
    }
    fn gain_check_source(_: &Scenario) -> &'static str {
        "armbus gains: the exact discrete-time model at the bus rate, the motors' kd at their loop rate (clamped at KD_MAX), the rest of the velocity gain over the bus with one period of delay"
    }
}
