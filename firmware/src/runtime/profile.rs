//! The seam between the shared master ([`super::BusMaster`]) and a drive profile: what a profile
//! does on its bus, and nothing the profiles share. In: the shared [`Core`] (controller, stage,
//! joint states, counters, the frame queue) at each call; out: frames queued on it, joint states,
//! stop reasons and the profile's own phase and counters.
//!
//! The master calls, each period: [`Profile::begin_cycle`], then by stage
//! [`Profile::bringup_start`], [`Profile::send_commands`], [`Profile::send_stop`] or
//! [`Profile::send_stopped`]; [`Profile::handle_frame`] for each frame; at the deadline
//! ([`Profile::closes_cycle`]) [`Profile::bringup_end`], or in operation
//! [`Profile::check_replies_before`], [`Profile::joint_reply`] for each joint (the hold is the
//! master's), [`Profile::check_replies_after`], the limits with [`Profile::at_range_end`],
//! [`Profile::check_before_law`], the law with [`Profile::damping_fraction`], and
//! [`Profile::encode`]. A stop: [`Profile::enter_stop`], then [`Sequence::stop_cycles`] deadlines of
//! [`Profile::send_stop`], then [`Profile::send_final`]. The hold (SS2, `Stage::Holding`): the
//! joint a stop affects ([`Profile::joint_of`]), the healthy joints' hold through
//! [`Profile::encode`], then what the affected drive can still do ([`Profile::hold_affected`]).

use armbus_protocol::fixed::Real;
use armbus_protocol::RawFrame;
use nalgebra::{RealField, SVector};

use crate::law::{Command, Measured};

use super::hold::{AffectedDrive, AffectedHold};
#[cfg(doc)]
use super::shared::Sequence;
use super::shared::{Core, Outbox};
use super::vocabulary::{Anomaly, BringUp, HoldLoss, Reply, Stage};

/// A drive profile's part of a master for N joints.
pub trait Profile<S: RealField + Copy + Real, const N: usize>: Sized {
    /// The master's frame queue.
    type Queue: Outbox;
    /// Where the master is, as the profile names it.
    type Phase: Copy;
    /// Why the master stopped, as the profile names it.
    type Stop: Copy;
    /// The counters, as the profile shows them.
    type Diagnostics: Copy;

    /// The profile's phase at the shared `stage`.
    fn phase_of(&self, stage: Stage) -> Self::Phase;
    /// The profile's stop reason for an anomaly the shared runtime found.
    fn stop_for(&self, anomaly: Anomaly) -> Self::Stop;
    /// The joint a stop reason of the profile's affects (a lost, faulted or nonsense-reading
    /// drive's joint), if it names one: the hold's affected joint, and in the hold the reasons
    /// about that joint that no longer end it (its drive's own watchdogs, faults, readings).
    fn joint_of(&self, _why: &Self::Stop) -> Option<u8> {
        None
    }
    /// In the hold, after [`Profile::encode`] of the hold (each affected joint's torque its
    /// feedforward), for each affected joint (`hold.joint`, every deadline): commands what its
    /// drive can still do, and says what.
    /// By default: its drive-local damping where the profile has it, otherwise nothing.
    fn hold_affected(&mut self, _core: &mut Core<S, N, Self::Queue>, _hold: &AffectedHold<S>) -> AffectedDrive {
        if self.damping_fraction().is_some() {
            AffectedDrive::Damping
        } else {
            AffectedDrive::Nothing
        }
    }
    /// The stop reason of a hold that could not be kept ([`HoldLoss`]), `why` the reason of what
    /// ended it (the anomaly one joint too many, or the saturated joint's limit). By default `why`.
    fn hold_lost(&self, _loss: HoldLoss, why: Self::Stop) -> Self::Stop {
        why
    }
    /// The counters: the profile's own with the shared ones.
    fn diagnostics(&self, core: &Core<S, N, Self::Queue>) -> Self::Diagnostics;
    /// The drives' share of the law's velocity-gain diagonal (drive-local damping), if any.
    fn damping_fraction(&self) -> Option<S>;

    /// One received frame; a stop reason if it says stop.
    fn handle_frame(&mut self, core: &mut Core<S, N, Self::Queue>, now_us: u64, frame: &RawFrame)
        -> Option<Self::Stop>;
    /// The start of a period, before the stage's frames: `Ok(false)` sends none this period.
    ///
    /// # Errors
    /// A reason to stop (a bring-up timeout).
    fn begin_cycle(&mut self, core: &mut Core<S, N, Self::Queue>, now_us: u64) -> Result<bool, Self::Stop>;
    /// This period's bring-up frames.
    fn bringup_start(&mut self, core: &mut Core<S, N, Self::Queue>, now_us: u64);
    /// A bring-up deadline.
    fn bringup_end(&mut self, core: &mut Core<S, N, Self::Queue>, now_us: u64) -> BringUp<Self::Stop>;
    /// An operational period's commands (computed at the last deadline).
    fn send_commands(&mut self, core: &mut Core<S, N, Self::Queue>);
    /// A stopping period's frames.
    fn send_stop(&mut self, core: &mut Core<S, N, Self::Queue>);
    /// A period's frames once stopped.
    fn send_stopped(&mut self, _core: &mut Core<S, N, Self::Queue>) {}
    /// Whether this deadline closes a started cycle (replies to check).
    fn closes_cycle(&mut self) -> bool {
        true
    }

    /// Before the joints' replies at an operational deadline.
    ///
    /// # Errors
    /// A reason to stop (the bus's own watchdogs).
    fn check_replies_before(&mut self, _core: &mut Core<S, N, Self::Queue>, _now_us: u64) -> Result<(), Self::Stop> {
        Ok(())
    }
    /// Joint `j`'s reply at an operational deadline.
    fn joint_reply(&mut self, core: &mut Core<S, N, Self::Queue>, j: usize) -> Reply<S, Self::Stop>;
    /// After the joints' replies (and their holds).
    ///
    /// # Errors
    /// A reason to stop.
    fn check_replies_after(&mut self, _core: &mut Core<S, N, Self::Queue>) -> Result<(), Self::Stop> {
        Ok(())
    }
    /// Joints whose reply had a field at the end of its range (bit `j`): beyond any limit.
    fn at_range_end(&self) -> u32 {
        0
    }
    /// After the limits, before the law.
    ///
    /// # Errors
    /// A reason to stop.
    fn check_before_law(&mut self, _core: &mut Core<S, N, Self::Queue>) -> Result<(), Self::Stop> {
        Ok(())
    }
    /// The law's command (and the drives' damping share) as the next period's commands.
    ///
    /// # Errors
    /// A reason to stop (a command that cannot be encoded).
    fn encode(
        &mut self,
        core: &mut Core<S, N, Self::Queue>,
        command: &Command<S, N>,
        local: Option<&SVector<S, N>>,
        m: &Measured<S, N>,
    ) -> Result<(), Self::Stop>;

    /// A stop: the commands of the stop; `false` if nothing is enabled yet (the master fails).
    fn enter_stop(&mut self, core: &mut Core<S, N, Self::Queue>, why: &Self::Stop) -> bool;
    /// The frames that end the stop's sequence.
    fn send_final(&mut self, _core: &mut Core<S, N, Self::Queue>) {}
    /// The frame the board's emergency-stop input puts on the bus, if the profile has one.
    fn emergency_stop_frame(&mut self, _core: &mut Core<S, N, Self::Queue>) {}
}
