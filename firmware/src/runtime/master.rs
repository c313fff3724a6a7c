//! The one master every profile runs in ([`BusMaster`]): the stages, the hold, the limits and the
//! law step before the profile encodes, the stop's sequence, the frame queue. In: frames and the
//! platform's clock; out: frames, through the profile ([`Profile`]) for all that is its bus's own.

use armbus_protocol::fixed::Real;
use armbus_protocol::RawFrame;
use nalgebra::RealField;

use crate::bus::CanBus;
use crate::law::{Command, Controller, Reference};

use super::check::outside_limits;
use super::hold::{hold_torque, HoldGains, Latched};
use super::profile::Profile;
use super::shared::{Core, Sequence};
use super::vocabulary::{bit, Anomaly, BringUp, Reply, Stage, StopCategory, StopClass, StopPolicy};

/// A bus master for N joints on the profile `P`.
#[derive(Debug)]
pub struct BusMaster<P: Profile<S, N>, S: RealField + Copy + Real, const N: usize> {
    pub(crate) core: Core<S, N, P::Queue>,
    pub(crate) profile: P,
    pub(crate) stop: Option<P::Stop>,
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
        Self { core: Core::new(controller, reference, outbox, sequence), profile, stop: None }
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

    /// The stop for a reason the profile found itself ([`StopClass::DriveFault`]).
    #[cold]
    #[inline(never)]
    pub(crate) fn safe_stop(&mut self, why: P::Stop) {
        self.stop_as(why, StopClass::DriveFault, None);
    }

    /// The stop: its category from the policy for `class`. SS2 ([`Stage::Holding`]) when the
    /// policy says so, the master is operational and the anomaly names `joint`; otherwise (and
    /// always from the hold) the profile's stop commands (SS1), or a failure if nothing is enabled
    /// yet. Cold, and kept out of line: the cycle's hot path does not carry the stop's code.
    #[cold]
    #[inline(never)]
    fn stop_as(&mut self, why: P::Stop, class: StopClass, joint: Option<u8>) {
        if matches!(self.core.stage, Stage::Stopping { .. } | Stage::Stopped | Stage::Failed) {
            return;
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
        c.latched = Some(Latched { joint, q_hold_rad, gains });
        c.stage = Stage::Holding { joint: j };
        c.stop_category = Some(StopCategory::StopThenHold);
        self.command_hold();
        true
    }

    /// A deadline in the hold: the healthy joints' replies (held as in operation; the affected
    /// joint's is read but not used, its last valid state stays), then the hold's command. Any
    /// anomaly runs SS1.
    fn end_holding(&mut self, now_us: u64, affected: usize) {
        if let Err(why) = self.profile.check_replies_before(&mut self.core, now_us) {
            self.safe_stop(why);
            return;
        }
        let hold = self.core.sequence.hold_cycles;
        for j in 0..N {
            let reply = self.profile.joint_reply(&mut self.core, j);
            if j == affected {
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
                        return;
                    }
                }
                Reply::Stop(why) => {
                    self.safe_stop(why);
                    return;
                }
            }
        }
        if let Err(why) = self.profile.check_replies_after(&mut self.core) {
            self.safe_stop(why);
            return;
        }
        self.command_hold();
    }

    /// The hold's command ([`hold_torque`]) at the last valid states, the affected joint taken at
    /// its latched position and at rest (its reading is not trusted) and given zero torque; the
    /// healthy joints' limits checked first. Encoded by the profile as a law's command:
    /// `torque_nm` = `u_nm` = the hold's torque, the rest zero. Where the profile has drive-local
    /// damping, the hold's damper runs in the drives' own loops (as the law's does: a damper
    /// sampled at the bus rate is unstable on the arm's fast modes) and the bus carries gravity and
    /// the spring; otherwise the damper is in the torque.
    fn command_hold(&mut self) {
        let Some(l) = self.core.latched else {
            return;
        };
        let mut m = self.core.measured();
        let model = self.core.controller.model();
        if let Some(joint) = outside_limits(model, &m, self.profile.at_range_end(), bit(l.joint)) {
            self.core.counts.limit_violations += 1;
            self.stop_on(Anomaly::Limit { joint });
            return;
        }
        if let (Some(q), Some(qd), Some(qh)) =
            (m.q_rad.get_mut(l.joint), m.qd_rad_s.get_mut(l.joint), l.q_hold_rad.get(l.joint))
        {
            *q = *qh;
            *qd = S::zero();
        }
        let c = &mut self.core;
        let in_drives = self.profile.damping_fraction().is_some();
        let mut gains = l.gains;
        if in_drives {
            gains.damping_nm_s_rad = nalgebra::SVector::zeros();
        }
        let mut tau = match hold_torque(c.controller.model(), &mut c.data, &l.q_hold_rad, &m.q_rad, &m.qd_rad_s, &gains)
        {
            Ok(t) => t,
            Err(e) => {
                self.core.counts.law_errors += 1;
                self.stop_on(Anomaly::Law(e));
                return;
            }
        };
        if let Some(t) = tau.get_mut(l.joint) {
            *t = S::zero();
        }
        let mut saturated = [false; N];
        for ((s, t), joint) in saturated.iter_mut().zip(tau.iter()).zip(c.controller.model().joints.iter()) {
            *s = t.abs() >= joint.torque_limit_nm;
        }
        let cmd = Command {
            torque_nm: tau,
            saturated,
            u_nm: tau,
            eta_nm: nalgebra::SVector::zeros(),
            pose_error: nalgebra::Vector6::zeros(),
            damping: S::zero(),
            mass_damping: S::zero(),
        };
        let local = in_drives.then_some(&l.gains.damping_nm_s_rad);
        if let Err(why) = self.profile.encode(&mut self.core, &cmd, local, &m) {
            self.safe_stop(why);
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
        if let Err(why) = self.profile.check_replies_before(&mut self.core, now_us) {
            self.safe_stop(why);
            return;
        }
        let hold = self.core.sequence.hold_cycles;
        for j in 0..N {
            match self.profile.joint_reply(&mut self.core, j) {
                Reply::State(q, qd) => {
                    if let (Some(v), Some(h)) = (self.core.last_valid.get_mut(j), self.core.held.get_mut(j)) {
                        *v = Some((q, qd));
                        *h = 0;
                    }
                }
                Reply::Missing => {
                    if !self.hold(j, hold) {
                        return;
                    }
                }
                Reply::Stop(why) => {
                    self.safe_stop(why);
                    return;
                }
            }
        }
        if let Err(why) = self.profile.check_replies_after(&mut self.core) {
            self.safe_stop(why);
            return;
        }
        self.command();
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
        if let Some(joint) = outside_limits(self.core.controller.model(), &m, self.profile.at_range_end(), 0) {
            self.core.counts.limit_violations += 1;
            self.stop_on(Anomaly::Limit { joint });
            return;
        }
        if let Err(why) = self.profile.check_before_law(&mut self.core) {
            self.safe_stop(why);
            return;
        }
        let fraction = self.profile.damping_fraction();
        let c = &mut self.core;
        let (cmd, local) = match c.controller.step_damped_in(&mut c.data, &mut c.terms, &m, &c.reference, fraction) {
            Ok(x) => x,
            Err(e) => {
                self.core.counts.law_errors += 1;
                self.stop_on(Anomaly::Law(e));
                return;
            }
        };
        if let Err(why) = self.profile.encode(&mut self.core, &cmd, local.as_ref(), &m) {
            self.safe_stop(why);
            return;
        }
        self.core.counts.commanded_cycles += 1;
    }

    /// Moves queued frames to the controller, honouring a displaced frame (it goes back to the
    /// front of the queue, so a frame of lower priority never holds up one of higher priority).
    pub fn flush(&mut self, bus: &mut impl CanBus) {
        self.core.flush(bus);
    }
}
