//! The Damiao MIT profile (the OpenArm arm's motors, `docs/damiao.md`): what of it is its own here.
//! In: the registry's calls ([`super::Profile`]); out: its campaign, its decoder, its budget's
//! limits and its DBC.
//!
//! * [`campaign`]: its fault campaign's cases and rig (`armbus faults --profile damiao`).
//! * [`conformance`]: its conformance rules, served motors and broken doubles (`armbus conformance`).
//! * [`formats`]: candump logs of a Damiao bus (`armbus decode --profile damiao`).
//! * [`fuzz`]: its decoder and simulated motors under `armbus fuzz`.
//! * [`motor`]: a simulated Damiao motor in MIT mode (frames in, state replies and a torque out).
//! * [`node`]: [`node::MotorNode`], the motors and the arm on the simulator's side.
//! * [`master`]: the firmware's `DamiaoMaster` as the host's loops drive it.
//! * [`rig`]: a scenario on this profile put together ([`rig::DamiaoRig`]).
//! * [`scenario`]: its rules in the scenario format and its built-in scenarios.

use crate::Error;

pub mod campaign;
pub mod conformance;
pub mod formats;
pub mod fuzz;
pub mod master;
pub mod motor;
pub mod node;
pub mod rig;
pub mod scenario;

/// A candump log of the OpenArm arm's Damiao bus.
pub fn decode_log(text: &str) -> (String, usize, usize) {
    formats::decode_log(&armbus_protocol::damiao::OPENARM_V10, text)
}

/// A Damiao bus holds 1..=15 motors, and the MIT command carries its kd itself.
///
/// # Errors
/// Naming the flag.
pub fn check_budget(joints: usize, local_damping: bool) -> Result<(), Error> {
    if !(1..=armbus_protocol::timing::budget::MAX_DAMIAO_MOTORS).contains(&joints) {
        return Err(Error::invalid("--joints", format!("{joints}: a Damiao bus holds 1..=15 motors")));
    }
    if local_damping {
        return Err(Error::invalid("--local-damping", "the Damiao MIT command carries its kd itself"));
    }
    Ok(())
}

/// The OpenArm arm's Damiao bus as a DBC (`docs/damiao.dbc`).
///
/// # Errors
/// The DBC cannot be written.
pub fn dbc() -> Result<String, Error> {
    let mut out = String::new();
    armbus_protocol::damiao::dbc::write(&mut out, &armbus_protocol::damiao::OPENARM_V10)
        .map_err(|_| Error::run("the Damiao DBC could not be written"))?;
    Ok(out)
}
