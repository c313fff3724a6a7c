//! The bus master: bring-up, the operational cycle, anomaly handling and the safe stop, on each
//! drive profile (`docs/runtime.md`).
//!
//! One master, [`BusMaster`], over a [`Profile`]. What belongs to a profile (its folder in
//! `profiles/<name>/`, and its items of [`Profile`]): its bring-up steps, how one cycle's commands
//! are encoded (torques; drive-local damping, Damiao's `kd`, CSV's velocity and torque offset), how
//! replies decode into joint states and anomalies, how a stop is commanded, and its phases, stop
//! reasons and counters as the host reads them. What does not, written once here: the stages and
//! the stop's sequence, the hold of a missing reply, the joint limits and the law step, the gain
//! check at bring-up (`master.rs`, `check.rs`), the counters and the frame queue (`shared.rs`),
//! the safety pins (`safety.rs`), the stop policy (`vocabulary.rs`) and the hold's torque (`hold.rs`). Layers, lowest first: `vocabulary.rs`, `check.rs`, `shared.rs`,
//! `profile.rs`, `master.rs`, `profiles/`, `safety.rs`.
//!
//! * [`Master`]: the native profile, armbus drives (`docs/protocol.md` §3, §6.4).
//! * [`damiao::DamiaoMaster`]: Damiao motors in MIT mode (`docs/damiao.md` §14).
//! * [`cia402::Cia402Master`]: CiA 402 servo drives over CANopen (`docs/cia402.md` §11).
//!
//! With feature `motion`: the reference generator's slot in [`BusMaster`] (`motion.rs`, below
//! `master.rs`) and the one entry point of targets, `BusMaster::set_target` (`targets.rs`, above).
//!
//! In: received frames and the platform's clock; out: frames to the CAN controller. Sans I/O: the
//! platform calls `start_cycle`, `handle_frame`, `end_cycle` and `flush`.

mod check;
mod hold;
mod master;
#[cfg(feature = "motion")]
mod motion;
mod profile;
mod profiles;
mod safety;
mod shared;
#[cfg(feature = "motion")]
mod targets;
#[cfg(test)]
mod tests;
mod vocabulary;

pub use hold::{
    hold_torque, AffectedDrive, AffectedHold, HoldGains, HoldLimits, HOLD_DAMPING_RATIO, HOLD_NATURAL_FREQUENCY_RAD_S,
};
pub use master::BusMaster;
#[cfg(feature = "motion")]
pub use motion::{Motion, TargetError};
pub use profile::Profile;
pub use profiles::native::{Diagnostics, Master, Native, Phase, RuntimeConfig, StopReason};
pub use profiles::{cia402, damiao};
pub use safety::{ActiveLevel, SafetyIo, SafetyState};
pub use shared::{Core, Counts, FrameQueue, Outbox, Sequence, TxCount};
pub use vocabulary::{Anomaly, BringUp, HoldLoss, Reply, Stage, StopCategory, StopClass, StopPolicy};
