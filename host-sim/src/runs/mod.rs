//! The runs that use everything else: the demo, the fault campaigns, fuzz and soak.
//!
//! * [`demo`]: `armbus demo`: a scenario's laws on the in-process rig, with CSV, log and figures.
//! * [`campaign`]: `armbus faults`: every fault class in a bus-rate run, the table of `docs/faults.md`.
//! * [`campaign_cia402`]: `armbus faults --profile cia402`: the same on the CiA 402 profile,
//!   `docs/faults-cia402.md`.
//! * [`campaign_damiao`]: `armbus faults --profile damiao`: the same on Damiao MIT motors (the
//!   OpenArm arm), `docs/faults-damiao.md`.
//! * [`played`]: the run of those two campaigns, over a rig whose drives the simulator plays.
//! * [`buserrors`]: `armbus faults --socketcan`: error frames and bus-off on a real interface.
//! * [`fuzz`]: `armbus fuzz`: random frames into every decoder and a running system.
//! * [`soak`]: `armbus soak`: a long run at bus rate under random disturbances.

pub mod buserrors;
pub mod campaign;
pub mod campaign_cia402;
pub mod campaign_damiao;
pub mod demo;
pub mod fuzz;
pub mod played;
pub mod soak;
