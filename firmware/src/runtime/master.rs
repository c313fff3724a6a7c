//! The one master every profile runs in ([`BusMaster`]): the stages, the hold, the limits and the
//! law step before the profile encodes, the stop's sequence, the frame queue. In: frames and the
//! platform's clock; out: frames, through the profile ([`Profile`]) for all that is its bus's own.

use armbus_protocol::fixed::Real;
use armbus_protocol::RawFrame;
use nalgebra::{RealField, SVector};

use crate::bus::CanBus;
use crate::law::{Command, Controller, LawError, Measured, Reference};

use super::check::outside_limits;
use super::hold::{affected_hold, hold_command, AffectedDrive, HoldGains, HoldLimits, Latched};
use super::profile::Profile;
use super::shared::{Core, Sequence};
use super::vocabulary::{bit, Anomaly, BringUp, HoldLoss, Reply, Stage, StopCategory, StopClass, StopPolicy};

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

    /// How far the hold bears further anomalies ([`HoldLimits`]); for the holds that follow.
    pub fn set_hold_limits(&mut self, limits: HoldLimits) {
        self.core.hold_limits = limits;
    }

    /// The hold's limits in force.
    pub fn hold_limits(&self) -> HoldLimits {
        self.core.hold_limits
    }

    /// Why the last hold could not be kept and ended in SS1, if so.
    pub fn hold_loss(&self) -> Option<HoldLoss> {
        self.core.hold_loss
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
    /// about an affected joint (its drive's watchdogs, faults and readings) is no longer one; one
    /// about another joint whose class the policy holds makes that joint affected too
    /// ([`BusMaster::join_hold`]) while the hold can carry it ([`HoldLimits`]); any other (the law,
    /// the operator's stop, the emergency-stop input, a class the policy does not hold) runs SS1.
    /// Cold, and kept out of line: the cycle's hot path does not carry the stop's code.
    #[cold]
    #[inline(never)]
    fn stop_as(&mut self, why: P::Stop, class: StopClass, joint: Option<u8>) {
        let holds = self.core.stop_policy.category_for(class) == StopCategory::StopThenHold;
        match self.core.stage {
            Stage::Stopping { .. } | Stage::Stopped | Stage::Failed => return,
            Stage::Holding { .. } => {
                let affected = self.core.affected_joints();
                match joint {
                    Some(j) if affected & bit(usize::from(j)) != 0 => return,
                    Some(j) if holds => match self.join_hold(j) {
                        Ok(()) => return,
                        Err(loss) => {
                            self.core.hold_loss = Some(loss);
                            let why = self.profile.hold_lost(loss, why);
                            self.ss1(why);
                            return;
                        }
                    },
                    _ => {}
                }
            }
            Stage::BringUp | Stage::Operational => {}
        }
        self.stop = Some(why);
        if self.core.stage == Stage::Operational && holds {
            // The hold's first command may itself stop (SS1, with its own reason).
            if joint.is_some_and(|j| self.enter_hold(j)) {
                return;
            }
        }
        self.ss1(why);
    }

    /// SS1 for `why`: the profile's stop commands, or a failure if nothing is enabled yet.
    #[cold]
    #[inline(never)]
    fn ss1(&mut self, why: P::Stop) {
        self.stop = Some(why);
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
        let Ok(full) = HoldGains::for_arm(c.controller.model(), &mut c.data, &q_hold_rad) else {
            return false;
        };
        let Ok(gains) = full.without(bit(joint)) else {
            return false;
        };
        c.latched = Some(Latched {
            joint,
            affected: bit(joint),
            q_hold_rad,
            gains,
            mass_kg_m2: full.mass_kg_m2,
            drives: [AffectedDrive::Nothing; N],
            saturated: [0; N],
        });
        c.stage = Stage::Holding { joint: j };
        c.stop_category = Some(StopCategory::StopThenHold);
        c.hold_loss = None;
        self.command_hold();
        true
    }

    /// In the hold, joint `j` joins the affected joints: the hold's spring and damper are sized
    /// again over the healthy joints left (the affected ones free, [`HoldGains::without`]), and
    /// from the next command its drive gets what it can still do. An error when the hold cannot
    /// carry one more ([`HoldLimits::max_affected_joints`]).
    #[cold]
    #[inline(never)]
    fn join_hold(&mut self, j: u8) -> Result<(), HoldLoss> {
        let too_many = HoldLoss::TooManyAffected { joint: j };
        let limit = u32::from(self.core.hold_limits.max_affected_joints);
        let Some(l) = self.core.latched else { return Err(too_many) };
        let affected = l.affected | bit(usize::from(j));
        if usize::from(j) >= N || affected.count_ones() > limit {
            return Err(too_many);
        }
        let full = HoldGains { mass_kg_m2: l.mass_kg_m2, ..l.gains };
        match (full.without(affected), self.core.latched.as_mut()) {
            (Ok(gains), Some(x)) => {
                x.affected = affected;
                x.gains = gains;
                Ok(())
            }
            _ => Err(too_many),
        }
    }

    /// In the hold: the affected joint and what its drive was last commanded to do.
    pub fn holding(&self) -> Option<(u8, AffectedDrive)> {
        match (self.core.stage, self.core.latched) {
            (Stage::Holding { joint }, Some(l)) => Some((joint, l.drive(usize::from(joint)))),
            _ => None,
        }
    }

    /// In the hold: every affected joint (bit `j`; 0 outside the hold).
    pub fn affected_joints(&self) -> u32 {
        self.core.affected_joints()
    }

    /// In the hold: what affected joint `j`'s drive was last commanded to do (`None` for a
    /// healthy joint, or outside the hold).
    pub fn affected_drive(&self, j: usize) -> Option<AffectedDrive> {
        (self.core.affected_joints() & bit(j) != 0 && j < N).then(|| self.core.latched.map(|l| l.drive(j))).flatten()
    }

    /// The hold's command ([`hold_command`]) at the last valid states, the healthy joints' limits
    /// checked first (the affected joints' readings are not trusted: their limits neither);
    /// encoded by the profile as a law's command, then each affected joint's drive given what it
    /// can still do ([`Profile::hold_affected`]). The hold's damper is in the torque, coupled as
    /// the healthy joints' inertia is with the affected ones free (`2 ζ ω M q̇`: every mode
    /// damped alike, stable at the bus rate, where a diagonal damper sampled at the bus rate is
    /// not); where the profile has drive-local damping, the drives' local damping is zero in the
    /// hold. A healthy joint whose hold torque stays at its limit too long ends the hold
    /// ([`HoldLimits::saturation_cycles`]).
    fn command_hold(&mut self) {
        let Some(l) = self.core.latched else {
            return;
        };
        let m = self.core.measured();
        // A healthy joint outside its limits joins the affected ones (or ends the hold), and the
        // others are checked again; the affected joints' limits do not count.
        let mut l = l;
        while !self.within_limits(&m, l.affected) {
            match (self.core.stage, self.core.latched) {
                (Stage::Holding { .. }, Some(x)) if x.affected != l.affected => l = x,
                _ => return,
            }
        }
        let c = &mut self.core;
        let cmd = match hold_command(c.controller.model(), &mut c.data, &l, &m.q_rad, &m.qd_rad_s) {
            Ok(x) => x,
            Err(e) => {
                self.law_error(e);
                return;
            }
        };
        if let Some(loss) = self.count_saturation(&cmd.saturated) {
            self.core.hold_loss = Some(loss);
            let (HoldLoss::Saturated { joint } | HoldLoss::TooManyAffected { joint }) = loss;
            let why = self.profile.hold_lost(loss, self.profile.stop_for(Anomaly::Limit { joint }));
            self.ss1(why);
            return;
        }
        let none = SVector::zeros();
        let local = self.profile.damping_fraction().is_some().then_some(&none);
        if self.encode(&cmd, local, &m) {
            for j in 0..N {
                if l.affected & bit(j) == 0 {
                    continue;
                }
                let hold = affected_hold(&l, j, &cmd.torque_nm);
                let what = self.profile.hold_affected(&mut self.core, &hold);
                if let Some(d) = self.core.latched.as_mut().and_then(|x| x.drives.get_mut(j)) {
                    *d = what;
                }
            }
        }
    }

    /// Counts each healthy joint's deadlines in a row at its torque limit: the first past
    /// [`HoldLimits::saturation_cycles`], if any.
    fn count_saturation(&mut self, saturated: &[bool; N]) -> Option<HoldLoss> {
        let limit = self.core.hold_limits.saturation_cycles;
        let l = self.core.latched.as_mut()?;
        let mut lost = None;
        for (j, (n, s)) in l.saturated.iter_mut().zip(saturated.iter()).enumerate() {
            *n = if *s && l.affected & bit(j) == 0 { n.saturating_add(1) } else { 0 };
            if limit > 0 && *n > limit && lost.is_none() {
                lost = Some(HoldLoss::Saturated { joint: u8::try_from(j).unwrap_or(u8::MAX) });
            }
        }
        lost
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
            Stage::Holding { .. } => self.end_holding(now_us),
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
        if self.read_replies(now_us) {
            self.command();
        }
    }

    /// A deadline in the hold: the healthy joints' replies (a missing one held for at most
    /// [`HoldLimits::gap_cycles`] deadlines, then its joint affected; the affected joints' are
    /// read but not used, their last valid states stay), then the hold's command.
    fn end_holding(&mut self, now_us: u64) {
        if self.read_replies(now_us) {
            self.command_hold();
        }
    }

    /// Every joint's reply but the affected joints' taken as its last valid state (a missing one
    /// held), with the profile's checks before and after: `true` when the stage is still what it
    /// was (no stop, or only one the hold bears).
    fn read_replies(&mut self, now_us: u64) -> bool {
        let stage = self.core.stage;
        if let Err(why) = self.profile.check_replies_before(&mut self.core, now_us) {
            self.safe_stop(why);
            if self.core.stage != stage {
                return false;
            }
        }
        let hold = match stage {
            Stage::Holding { .. } => self.core.hold_limits.gap_cycles,
            _ => self.core.sequence.hold_cycles,
        };
        for j in 0..N {
            let reply = self.profile.joint_reply(&mut self.core, j);
            if self.core.affected_joints() & bit(j) != 0 {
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
                    if !self.hold(j, hold) && self.core.stage != stage {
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
    /// in a row, then the master stops (`false`; in the hold, the joint joins the affected ones).
    /// Out of line: the rare path.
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
