//! The runs that use everything else: the demo, the fault campaigns, bus errors and fuzz.
//!
//! * [`demo`]: `armbus demo`: a scenario's laws on the in-process rig, with CSV, log and figures.
//! * [`campaign`]: `armbus faults`: every fault class in a bus-rate run of a profile, the tables
//!   of `docs/faults*.md`: the one runner, generic over a profile's [`campaign::Campaign`] (each
//!   profile's cases are in its folder, `crate::profiles::<name>::campaign`).
//! * [`gravity`]: the same campaigns under gravity, with the master gone too: the tool's sag and
//!   the joints after the stop (the second table of `docs/faults*.md`); [`after_stop`]: what
//!   such a run measures.
//! * [`buserrors`]: `armbus faults --socketcan`: error frames and bus-off on a real interface.
//! * [`fuzz`]: `armbus fuzz`: random frames into every decoder and a running system (each
//!   profile's parts, `crate::profiles::FUZZ`).
//!
//! * [`targets`]: a scenario's `[motion]` and `[[target]]` in a run (the demo's): the targets
//!   sent to the master at their times, and `summary.json`'s `targets`, `tracking` and
//!   `reference_peaks`.
//!
//! `armbus soak`, a long run of armbus' own drives, is the native profile's
//! (`crate::profiles::native::soak`).

pub mod after_stop;
pub mod buserrors;
pub mod campaign;
pub mod demo;
pub mod fuzz;
pub mod gravity;
pub mod targets;

use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::assemble::{arm, check_scenario};
use crate::Error;

/// The arm of a scenario.
///
/// # Errors
/// The URDF, in the context "arm".
pub fn scenario_arm(s: &Scenario) -> Result<Chain, Error> {
    let chain = match (&s.arm.builtin, &s.arm.urdf) {
        (Some(name), None) => crate::rig::assemble::builtin_arm(name, s.arm.tip.as_deref(), &s.arm.fix),
        _ => arm(s.arm.urdf.as_deref(), s.arm.tip.as_deref(), &s.arm.fix),
    }
    .map_err(|e| Error::from(e).context("arm"))?;
    let n = chain.len();
    crate::with_joints!(n, check_scenario(s, &chain), Err(Error::Joints(n)))?;
    Ok(chain)
}
