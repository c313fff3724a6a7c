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
    /// A stop of category 2 (SS2, [`StopCategory::StopThenHold`]): the healthy joints hold the
    /// pose latched at the stop, gravity compensated; `joint`'s drive (the first affected one)
    /// and each drive lost, faulted or reading nonsense since (`BusMaster::affected_joints`) get
    /// their feedforward from the hold and what they can still do from their profile
    /// (`Profile::hold_affected`); a healthy drive's short gap is ridden through (`HoldLimits`).
    /// Until an operator's stop (`BusMaster::request_stop`: the arm is lowered), an emergency
    /// stop, a law error, or a hold that cannot be kept (`HoldLoss`), which run SS1.
    Holding {
        /// The affected joint (0-based).
        joint: u8,
    },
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

/// Why a hold (SS2, [`Stage::Holding`]) could not be kept and ended in SS1 (`HoldLimits`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum HoldLoss {
    /// Joint `joint`'s drive was lost, faulted or read nonsense with the most affected joints the
    /// hold carries already affected.
    TooManyAffected {
        /// The joint one too many (0-based).
        joint: u8,
    },
    /// Joint `joint`'s hold torque stayed at its torque limit too long: the hold does not carry
    /// the arm.
    Saturated {
        /// The joint (0-based).
        joint: u8,
    },
}

/// How a master stops, after IEC 60204-1's stop categories and IEC 61800-5-2's safety functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StopCategory {
    /// Category 0, STO: torque off at once (a brakeless arm falls under gravity). Not run yet: a
    /// policy that selects it runs [`StopCategory::StopThenTorqueOff`].
    TorqueOff,
    /// Category 1, SS1: the profile's stop (drive-local damping) for the sequence's cycles, then
    /// torque off. Every stop today.
    StopThenTorqueOff,
    /// Category 2, SS2: stop, then hold the arm where it stopped with torque on (gravity
    /// compensated) until an operator resets: for a brakeless arm ([`Stage::Holding`]). Run when
    /// the stop names its joint (a missing reply, a limit, a drive's fault or watchdog as its
    /// profile maps it, `Profile::joint_of`) in operation; otherwise SS1.
    StopThenHold,
}

/// The classes of what makes a master stop, as a [`StopPolicy`] tells them apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StopClass {
    /// A joint's reply missing beyond the hold (a silent or lost drive).
    MissingReply,
    /// A joint outside its position or velocity limits (or its field's range: nonsense read).
    Limit,
    /// The law produced no torque (or its gain check refused at bring-up).
    Law,
    /// A stop the profile found itself: a drive's fault, its bus's watchdogs, a command that could
    /// not be encoded, a bus-off.
    DriveFault,
    /// The host asked for a stop.
    Requested,
    /// The board's emergency-stop input.
    EmergencyStopInput,
}

impl StopClass {
    /// The class of an anomaly the shared runtime found.
    pub const fn of(anomaly: &Anomaly) -> Self {
        match anomaly {
            Anomaly::MissingReply { .. } => Self::MissingReply,
            Anomaly::Limit { .. } => Self::Limit,
            Anomaly::Law(_) | Anomaly::GainCheck => Self::Law,
            Anomaly::Requested => Self::Requested,
            Anomaly::EmergencyStopInput => Self::EmergencyStopInput,
        }
    }
}

/// Which [`StopCategory`] a master runs for each [`StopClass`]. The default is today's
/// behaviour: [`StopCategory::StopThenTorqueOff`] (SS1) for every class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StopPolicy {
    /// For [`StopClass::MissingReply`].
    pub missing_reply: StopCategory,
    /// For [`StopClass::Limit`].
    pub limit: StopCategory,
    /// For [`StopClass::Law`].
    pub law: StopCategory,
    /// For [`StopClass::DriveFault`].
    pub drive_fault: StopCategory,
    /// For [`StopClass::Requested`].
    pub requested: StopCategory,
    /// For [`StopClass::EmergencyStopInput`]: an emergency stop is category 0 or 1 (IEC 60204-1
    /// 9.2.5.4.2), so [`StopCategory::StopThenHold`] here is looked up as
    /// [`StopCategory::StopThenTorqueOff`].
    pub emergency_stop_input: StopCategory,
}

impl StopPolicy {
    /// The same category for every class (the emergency-stop input's rule still applies).
    pub const fn uniform(category: StopCategory) -> Self {
        Self {
            missing_reply: category,
            limit: category,
            law: category,
            drive_fault: category,
            requested: category,
            emergency_stop_input: category,
        }
    }

    /// For a brakeless arm: SS2 where one drive is lost, silent, faulted or reads nonsense
    /// (missing reply, limit, drive fault); SS1 for a law error, a requested stop (the operator
    /// lowers the arm) and the emergency-stop input.
    pub const fn brakeless_arm() -> Self {
        Self {
            missing_reply: StopCategory::StopThenHold,
            limit: StopCategory::StopThenHold,
            law: StopCategory::StopThenTorqueOff,
            drive_fault: StopCategory::StopThenHold,
            requested: StopCategory::StopThenTorqueOff,
            emergency_stop_input: StopCategory::StopThenTorqueOff,
        }
    }

    /// The category for `class`.
    pub const fn category_for(&self, class: StopClass) -> StopCategory {
        match class {
            StopClass::MissingReply => self.missing_reply,
            StopClass::Limit => self.limit,
            StopClass::Law => self.law,
            StopClass::DriveFault => self.drive_fault,
            StopClass::Requested => self.requested,
            StopClass::EmergencyStopInput => match self.emergency_stop_input {
                StopCategory::StopThenHold => StopCategory::StopThenTorqueOff,
                c => c,
            },
        }
    }
}

impl Default for StopPolicy {
    /// Today's behaviour: SS1 for every class.
    fn default() -> Self {
        Self::uniform(StopCategory::StopThenTorqueOff)
    }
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
