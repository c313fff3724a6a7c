//! The CiA 402 profile (servo drives on CANopen, `docs/cia402.md`): what of it is its own here.
//! In: the registry's calls ([`super::Profile`]); out: its campaign, its decoder, its budget's
//! limits and the simulated drive's EDS.
//!
//! * [`campaign`]: its fault campaign's cases and rig (`armbus faults --profile cia402`).
//! * [`conformance`]: its conformance rules, served drives and broken doubles (`armbus conformance`).
//! * [`formats`]: candump logs of a CANopen bus (`armbus decode --profile cia402`).
//! * [`fuzz`]: the CANopen decoders under `armbus fuzz`.
//! * [`eds`]: `armbus eds`, the simulated CiA 402 drive's EDS.
//! * [`drive`]: a simulated CiA 402 drive and its object dictionary.
//! * [`node`]: [`node::Cia402Node`], the drives and the arm on the simulator's side.
//! * [`master`]: the firmware's `Cia402Master` as the host's loops drive it.
//! * [`rig`]: a scenario on this profile put together ([`rig::Cia402Rig`]).
//! * [`scenario`]: its rules in the scenario format and its built-in scenarios.

use crate::Error;

pub mod campaign;
pub mod conformance;
pub mod drive;
pub mod eds;
pub mod formats;
pub mod fuzz;
pub mod master;
pub mod node;
pub mod rig;
pub mod scenario;

/// The CiA 402 budget holds 1..=15 drives, on classic CAN.
///
/// # Errors
/// Naming the flag.
pub fn check_budget(joints: usize, classic: bool) -> Result<(), Error> {
    if !(1..=armbus_protocol::timing::budget::MAX_CIA402_DRIVES).contains(&joints) {
        return Err(Error::invalid("--joints", format!("{joints}: the CiA 402 budget holds 1..=15 drives")));
    }
    if !classic {
        return Err(Error::invalid("--bus", "CANopen (CiA 301) runs on classic CAN: --bus classic"));
    }
    Ok(())
}
