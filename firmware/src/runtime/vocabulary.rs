//! The words every profile's master and the shared runtime use with each other: the stage a master
//! is in, the anomalies the shared checks find, what a bring-up step and a reply decide, sets of
//! drives as bits. The lowest layer of `runtime/`: it imports nothing of it.

use crate::law::LawError;

/// Where a master is, as every profile shares it (each profile names it its own way: its phase).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Stage {
    /// The profile's bring-up: nothing commanded by the law yet.
    BringUp,
    /// The law commands the drives.
    Operational,
    /// The profile's stop is commanded, this many cycles in.
    Stopping {
        /// Cycles since the stop.
        cycles: u16,
    },
    /// The stop's sequence ran out (`Profile::stop_cycles`) and the final frames went out.
    Stopped,
    /// Bring-up failed before any torque.
    Failed,
}

/// What the shared runtime found: the profile names it as one of its stop reasons
/// (`Profile::stop_for`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Anomaly {
    /// Joint `joint`'s reply was missing beyond the hold.
    MissingReply {
        /// Joint index (0-based).
        joint: u8,
    },
    /// A joint left its position or velocity limits (or its field's range).
    Limit {
        /// Joint index (0-based).
        joint: u8,
    },
    /// The law produced no torque.
    Law(LawError),
    /// The gain check refused to enable at the measured pose.
    GainCheck,
    /// The host asked for a stop.
    Requested,
    /// The board's emergency-stop input (or a safety pin's error).
    EmergencyStopInput,
}

/// What one bring-up step decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BringUp<Stop> {
    /// Still bringing up.
    Stay,
    /// Failed before anything was enabled: nothing more is sent.
    Fail(Stop),
    /// Something may be enabled already: the profile's stop.
    Stop(Stop),
    /// Every drive is up: the law takes over in this same deadline.
    Operational {
        /// The reference becomes the measured pose first.
        hold_pose: bool,
        /// This cycle's replies are checked (and held) first; otherwise the law runs at the
        /// states the bring-up took.
        check_replies: bool,
    },
}

/// One joint's reply at an operational deadline, as the profile decoded it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reply<S, Stop> {
    /// A valid position (rad) and velocity (rad/s).
    State(S, S),
    /// No valid reply this cycle: the last valid state may stand in (the hold).
    Missing,
    /// The reply says stop.
    Stop(Stop),
}

/// Bit `j` of a 32-bit set of drives (`j` taken mod 32: no shift overflow on any index).
pub(crate) fn bit(j: usize) -> u32 {
    1u32 << (j & 31)
}
