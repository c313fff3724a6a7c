//! The one master every profile runs in ([`BusMaster`]): the stages, the hold, the limits and the
//! law step before the profile encodes, the stop's sequence, the frame queue. In: frames and the
//! platform's clock; out: frames, through the profile ([`Profile`]) for all that is its bus's own.

use armbus_protocol::fixed::Real;
use armbus_protocol::RawFrame;
use nalgebra::{RealField, SVector};

use crate::bus::CanBus;
use crate::law::{Command, Controller, LawError, Measured, Reference};

use super::check::outside_limits;
use super::hold::{hold_command, AffectedDrive, HoldGains, Latched};
use super::profile::Profile;
use super::shared::{Core, Sequence};
use super::vocabulary::{bit, Anomaly, BringUp, Reply, Stage, StopCategory, StopClass, StopPolicy};

/// A bus master for N joints on the profile `P`.
#[derive(Debug)]
pub struct BusMaster<P: Profile<S, N>, S: RealField + Copy + Real, const N: usize> {
    pub(crate) core: Core<S, N, P::Queue>,
    pub(crate) profile: P,
    pub(crate) stop: Option<P::Stop>,
    /// The reference generator, when configured (`motion.rs`).
    #[cfg(feature = "motion")]
    pub(crate) motion: Option<super::motion::Motion<S, N>>,
}

impl<P: Profile<S, N>, S: RealField + Copy + Real, const N: usize> BusMaster<P, S, N> {
    /// A master in bring-up.
    pub(crate) fn with_profile(
        controller: Controller<S, N>,
        reference: Reference<S, N>,
        profile: P,
        outbox: P::Queue,
        sequence: Sequence,
    ) -> Self {
        Self {
            core: Core::new(controller, reference, outbox, sequence),
            profile,
            stop: None,
            #[cfg(feature = "motion")]
            motion: None,
        }
    }

    /// Where it is.
    pub fn phase(&self) -> P::Phase {
        self.profile.phase_of(self.core.stage)
    }

    /// Where it is, as every profile shares it.
    pub fn stage(&self) -> Stage {
        self.core.stage
    }

    /// Why it stopped, if it did.
    pub fn stop_reason(&self) -> Option<P::Stop> {
        self.stop
    }

    /// Its counters.
    pub fn diagnostics(&self) -> P::Diagnostics {
        self.profile.diagnostics(&self.core)
    }

    /// Which stop category each class of stop runs ([`StopPolicy`]); for the stops that follow.
    /// The default is today's: SS1 for every class. [`StopCategory::StopThenHold`] runs where the
    /// anomaly names its joint in operation, otherwise SS1; [`StopCategory::TorqueOff`] runs SS1
    /// for now ([`BusMaster::stop_category`] reports what runs).
    pub fn set_stop_policy(&mut self, policy: StopPolicy) {
        self.core.stop_policy = policy;
    }

    /// The stop policy in force.
    pub fn stop_policy(&self) -> StopPolicy {
        self.core.stop_policy
    }

    /// The category of the current stop, as it runs (`None` before any stop, and after a
    /// bring-up failure: nothing was enabled).
    pub fn stop_category(&self) -> Option<StopCategory> {
        self.core.stop_category
    }

    /// Stops as after an anomaly; in [`Stage::Holding`], the operator's end of the hold: the SS1
    /// sequence (the arm is lowered by the drives' stop).
    pub fn request_stop(&mut self) {
        self.stop_on(Anomaly::Requested);
    }

    /// The board's emergency-stop input was pressed (`SafetyIo`): the profile's emergency-stop
    /// frame, if it has one, goes on the bus and the master stops as on any anomaly (in bring-up,
    /// before any torque, it fails instead).
    pub fn emergency_stop_input(&mut self) {
        if matches!(self.core.stage, Stage::Stopping { .. } | Stage::Stopped | Stage::Failed) {
            return;
        }
        self.profile.emergency_stop_frame(&mut self.core);
        self.stop_on(Anomaly::EmergencyStopInput);
    }

    /// The stop for an anomaly the shared runtime found: the profile's reason for it, of the
    /// anomaly's class ([`StopClass::of`]).
    #[cold]
    #[inline(never)]
    fn stop_on(&mut self, anomaly: Anomaly) {
        let why = self.profile.stop_for(anomaly);
        let joint = match anomaly {
            Anomaly::MissingReply { joint } | Anomaly::Limit { joint } => Some(joint),
            _ => None,
        };
        self.stop_as(why, StopClass::of(&anomaly), joint);
    }

    /// The stop for a reason the profile found itself ([`StopClass::DriveFault`]), of the joint
    /// the profile says it affects ([`Profile::joint_of`]).
    #[cold]
    #[inline(never)]
    pub(crate) fn safe_stop(&mut self, why: P::Stop) {
        let joint = self.profile.joint_of(&why);
        self.stop_as(why, StopClass::DriveFault, joint);
    }

    /// The stop: its category from the policy for `class`. SS2 ([`Stage::Holding`]) when the
    /// policy says so, the master is operational and the stop names its `joint`; otherwise the
    /// profile's stop commands (SS1), or a failure if nothing is enabled yet. In the hold, a stop
    /// about the affected joint itself (its drive's watchdogs, faults and readings) is no longer
    /// one: the hold goes on; any other (a second drive, the law, the operator's stop, the
    /// emergency-stop input) runs SS1. Cold, and kept out of line: the cycle's hot path does not
    /// carry the stop's code.
    #[cold]
    #[inline(never)]
    fn stop_as(&mut self, why: P::Stop, class: StopClass, joint: Option<u8>) {
        match self.core.stage {
            Stage::Stopping { .. } | Stage::Stopped | Stage::Failed => return,
            Stage::Holding { joint: held } if joint == Some(held) => return,
            _ => {}
        }
        self.stop = Some(why);
        if self.core.stage == Stage::Operational
            && self.core.stop_policy.category_for(class) == StopCategory::StopThenHold
        {
            // The hold's first command may itself stop (SS1, with its own reason).
            if joint.is_some_and(|j| self.enter_hold(j)) {
                return;
            }
        }
        self.core.latched = None;
        if self.profile.enter_stop(&mut self.core, &why) {
            self.core.stage = Stage::Stopping { cycles: 0 };
            self.core.stop_category = Some(StopCategory::StopThenTorqueOff);
        } else {
            self.core.stage = Stage::Failed;
            self.core.stop_category = None;
        }
    }

    /// SS2 for joint `j`: latches every joint's last valid position as the pose to hold and the
    /// gains sized there, and commands the hold at once. `false` (SS1 instead) when a joint has no
    /// valid state yet or the gains cannot be sized.
    fn enter_hold(&mut self, j: u8) -> bool {
        let joint = usize::from(j);
        if joint >= N || self.core.last_valid.iter().any(Option::is_none) {
            return false;
        }
        let q_hold_rad = self.core.measured().q_rad;
        let c = &mut self.core;
        let Ok(gains) = HoldGains::for_arm(c.controller.model(), &mut c.data, &q_hold_rad) else {
            return false;
        };
        c.latched = Some(Latched { joint, q_hold_rad, gains, affected: AffectedDrive::Nothing });
        c.stage = Stage::Holding { joint: j };
        c.stop_category = Some(StopCategory::StopThenHold);
        self.command_hold();
        true
    }

    /// In the hold: the affected joint and what its drive was last commanded to do.
    pub fn holding(&self) -> Option<(u8, AffectedDrive)> {
        match (self.core.stage, self.core.latched) {
            (Stage::Holding { joint }, Some(l)) => Some((joint, l.affected)),
            _ => None,
        }
    }

    /// The hold's command ([`hold_command`]) at the last valid states, the healthy joints' limits
    /// checked first (the affected joint's reading is not trusted: its limits neither); encoded
    /// by the profile as a law's command, then the affected joint's drive given what it can still
    /// do ([`Profile::hold_affected`]). The hold's damper is in the torque, coupled as the arm's
    /// inertia is (`2 ζ ω M q̇`: every mode damped alike, stable at the bus rate, where a diagonal
    /// damper sampled at the bus rate is not); where the profile has drive-local damping, the
    /// drives' local damping is zero in the hold.
    fn command_hold(&mut self) {
        let Some(l) = self.core.latched else {
            return;
        };
        let m = self.core.measured();
        // A healthy joint outside its limits ends the hold (SS1); the affected joint's do not.
        if !self.within_limits(&m, bit(l.joint)) {
            return;
        }
        let c = &mut self.core;
        let (cmd, affected) = match hold_command(c.controller.model(), &mut c.data, &l, &m.q_rad, &m.qd_rad_s) {
            Ok(x) => x,
            Err(e) => {
                self.law_error(e);
                return;
            }
        };
        let none = SVector::zeros();
        let local = self.profile.damping_fraction().is_some().then_some(&none);
        if self.encode(&cmd, local, &m) {
            let what = self.profile.hold_affected(&mut self.core, &affected);
            if let Some(x) = self.core.latched.as_mut() {
                x.affected = what;
            }
        }
    }

    /// Bring-up failed: nothing more is sent.
    fn fail(&mut self, why: P::Stop) {
        self.stop = Some(why);
        self.core.stage = Stage::Failed;
        self.core.stop_category = None;
    }

    /// Handles one received frame.
    pub fn handle_frame(&mut self, now_us: u64, frame: &RawFrame) {
        if let Some(why) = self.profile.handle_frame(&mut self.core, now_us, frame) {
            self.safe_stop(why);
        }
    }

    /// Reads every frame waiting in the controller.
    pub fn receive_all(&mut self, now_us: u64, bus: &mut impl CanBus) {
        for _ in 0..256 {
            match bus.receive() {
                Ok(f) => self.handle_frame(now_us, &f),
                Err(_) => return,
            }
        }
    }

    /// The start of a control period at `now_us`: queues this period's frames.
    pub fn start_cycle(&mut self, now_us: u64) {
        match self.profile.begin_cycle(&mut self.core, now_us) {
            Ok(true) => {}
            Ok(false) => return,
            Err(why) => {
                self.safe_stop(why);
                return;
            }
        }
        match self.core.stage {
            Stage::BringUp => self.profile.bringup_start(&mut self.core, now_us),
            Stage::Operational | Stage::Holding { .. } => self.profile.send_commands(&mut self.core),
            Stage::Stopping { .. } => self.profile.send_stop(&mut self.core),
            Stage::Stopped => self.profile.send_stopped(&mut self.core),
            Stage::Failed => {}
        }
    }

    /// The deadline of the period at `now_us`: bring-up's checks, or the replies checked, the law
    /// run and the next commands encoded; in a stop, its sequence.
    pub fn end_cycle(&mut self, now_us: u64) {
        if !self.profile.closes_cycle() {
            return;
        }
        match self.core.stage {
            Stage::BringUp => match self.profile.bringup_end(&mut self.core, now_us) {
                BringUp::Stay => {}
                BringUp::Fail(why) => self.fail(why),
                BringUp::Stop(why) => self.safe_stop(why),
                BringUp::Operational { hold_pose, check_replies } => {
                    self.core.stage = Stage::Operational;
                    if hold_pose {
                        self.core.hold_pose();
                    }
                    if check_replies {
                        self.end_operational(now_us);
                    } else {
                        self.command();
                    }
                }
            },
            Stage::Operational => self.end_operational(now_us),
            Stage::Holding { joint } => self.end_holding(now_us, usize::from(joint)),
            Stage::Stopping { cycles } => {
                if let Some(n) = self.core.sequence.stop_cycles {
                    if cycles + 1 >= n {
                        self.profile.send_final(&mut self.core);
                        self.core.stage = Stage::Stopped;
                    } else {
                        self.core.stage = Stage::Stopping { cycles: cycles + 1 };
                    }
                }
            }
            Stage::Stopped | Stage::Failed => {}
        }
    }

    /// An operational deadline: every joint's reply (held for at most `hold_cycles` deadlines when
    /// missing), then the law.
    fn end_operational(&mut self, now_us: u64) {
        if self.read_replies(now_us, None) {
            self.command();
        }
    }

    /// A deadline in the hold: the healthy joints' replies (held as in operation; the affected
    /// joint's is read but not used, its last valid state stays), then the hold's command.
    fn end_holding(&mut self, now_us: u64, affected: usize) {
        if self.read_replies(now_us, Some(affected)) {
            self.command_hold();
        }
    }

    /// Every joint's reply but `skip`'s taken as its last valid state (a missing one held), with
    /// the profile's checks before and after: `true` when the stage is still what it was (no stop,
    /// or only one the hold ignores).
    fn read_replies(&mut self, now_us: u64, skip: Option<usize>) -> bool {
        let stage = self.core.stage;
        if let Err(why) = self.profile.check_replies_before(&mut self.core, now_us) {
            self.safe_stop(why);
            if self.core.stage != stage {
                return false;
            }
        }
        let hold = self.core.sequence.hold_cycles;
        for j in 0..N {
            let reply = self.profile.joint_reply(&mut self.core, j);
            if skip == Some(j) {
                continue;
            }
            match reply {
                Reply::State(q, qd) => {
                    if let (Some(v), Some(h)) = (self.core.last_valid.get_mut(j), self.core.held.get_mut(j)) {
                        *v = Some((q, qd));
                        *h = 0;
                    }
                }
                Reply::Missing => {
                    if !self.hold(j, hold) {
                        return false;
                    }
                }
                Reply::Stop(why) => {
                    self.safe_stop(why);
                    if self.core.stage != stage {
                        return false;
                    }
                }
            }
        }
        if let Err(why) = self.profile.check_replies_after(&mut self.core) {
            self.safe_stop(why);
        }
        self.core.stage == stage
    }

    /// Joint `j`'s reply is missing: its last valid state stands in for at most `hold` deadlines
    /// in a row, then the master stops (`false`). Out of line: the rare path.
    #[cold]
    #[inline(never)]
    fn hold(&mut self, j: usize, hold: u8) -> bool {
        self.core.counts.missing_replies += 1;
        let have = self.core.last_valid.get(j).is_some_and(Option::is_some);
        match self.core.held.get_mut(j) {
            Some(h) if have && *h < hold => {
                *h += 1;
                self.core.counts.held_states += 1;
                true
            }
            _ => {
                self.stop_on(Anomaly::MissingReply { joint: j as u8 });
                false
            }
        }
    }

    /// The limits, the law at the last valid states, and the profile's encoding of its command.
    fn command(&mut self) {
        let m = self.core.measured();
        if !self.within_limits(&m, 0) {
            return;
        }
        if let Err(why) = self.profile.check_before_law(&mut self.core) {
            self.safe_stop(why);
            return;
        }
        let fraction = self.profile.damping_fraction();
        #[cfg(feature = "motion")]
        if let Some(motion) = self.motion.as_mut() {
            motion.step(&mut self.core.reference);
        }
        let c = &mut self.core;
        let (cmd, local) = match c.controller.step_damped_in(&mut c.data, &mut c.terms, &m, &c.reference, fraction) {
            Ok(x) => x,
            Err(e) => {
                self.law_error(e);
                return;
            }
        };
        if self.encode(&cmd, local.as_ref(), &m) {
            self.core.counts.commanded_cycles += 1;
        }
    }

    /// The joints' limits at `m` (not those of the joints in `skip`, bits): `false` after the
    /// stop of the first joint outside.
    fn within_limits(&mut self, m: &Measured<S, N>, skip: u32) -> bool {
        match outside_limits(self.core.controller.model(), m, self.profile.at_range_end(), skip) {
            Some(joint) => {
                self.core.counts.limit_violations += 1;
                self.stop_on(Anomaly::Limit { joint });
                false
            }
            None => true,
        }
    }

    /// A law error's stop.
    fn law_error(&mut self, e: LawError) {
        self.core.counts.law_errors += 1;
        self.stop_on(Anomaly::Law(e));
    }

    /// The profile's encoding of `cmd` (and the drives' damping `local`): `false` after the stop
    /// of a command that cannot be encoded.
    fn encode(&mut self, cmd: &Command<S, N>, local: Option<&SVector<S, N>>, m: &Measured<S, N>) -> bool {
        match self.profile.encode(&mut self.core, cmd, local, m) {
            Ok(()) => true,
            Err(why) => {
                self.safe_stop(why);
                false
            }
        }
    }

    /// Moves queued frames to the controller, honouring a displaced frame (it goes back to the
    /// front of the queue, so a frame of lower priority never holds up one of higher priority).
    pub fn flush(&mut self, bus: &mut impl CanBus) {
        self.core.flush(bus);
    }
}
