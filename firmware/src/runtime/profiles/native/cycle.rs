//! The native profile's cycle: frames in ([`Profile::handle_frame`]), the cycle frame out
//! ([`Native::send_cycle`]), and at the deadline the replies decoded, the drives' states and
//! `limit` bits checked and the law's torques (and drive-local damping codes) encoded.

use armbus_protocol::bits::BitField;
use armbus_protocol::e2e::check_reply_fresh;
use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::wire::cycle::CycleRepr;
use armbus_protocol::wire::state::{POSITION, VELOCITY};
use armbus_protocol::{fixed::Real, Message, NodeId, RawFrame, Target};
use nalgebra::{RealField, SVector};

use crate::law::{Command, LawError, Measured};
use crate::runtime::hold::{AffectedDrive, AffectedHold};
use crate::runtime::profile::Profile;
use crate::runtime::shared::Core;
use crate::runtime::vocabulary::{bit, Anomaly, BringUp, HoldLoss, Reply, Stage};

use super::{node, Diagnostics, Native, Phase, Queue, StopReason};

/// `raw` is the most negative or the most positive value of `field`: the sender clamped it.
fn at_field_end(raw: i32, field: BitField) -> bool {
    let raw = i64::from(raw);
    raw <= field.raw_min() || raw >= field.raw_max()
}

impl<S: RealField + Copy + Real, const N: usize> Native<S, N> {
    /// The cycle frame(s) with the counter and the torques (and damping codes) computed at the
    /// last deadline.
    pub(super) fn send_cycle(&mut self, core: &mut Core<S, N, Queue>) {
        let (torques, dampings) = (self.torque_raw, self.damping_raw);
        let width = self.layout.damping_bits();
        for k in 0..self.layout.cycle_frames() {
            let slice = torques.get(self.layout.frame_joints(k)).unwrap_or(&[]);
            let codes = dampings.get(self.layout.frame_damping_joints(k)).unwrap_or(&[]);
            let repr = CycleRepr::new(self.counter, slice).and_then(|r| {
                if codes.is_empty() {
                    Ok(r)
                } else {
                    r.with_damping(codes, width)
                }
            });
            if let Ok(repr) = repr {
                Self::queue(core, &self.layout, &Message::Cycle { index: k as u8, repr });
            }
        }
    }

    /// Counts each drive's consecutive cycles with the `limit` bit; a drive past
    /// [`super::RuntimeConfig::limit_timeout_us`] stops the master.
    fn count_limited_cycles(&mut self) -> Result<(), StopReason> {
        let period_us = self.config.period_us.max(1);
        let allowed = self.config.limit_timeout_us / period_us;
        for (j, n) in self.limited_cycles.iter_mut().enumerate() {
            if self.reply_limited & bit(j) == 0 {
                *n = 0;
                continue;
            }
            self.diag.limited_replies += 1;
            *n = n.saturating_add(1);
            if self.config.limit_timeout_us > 0 && *n > allowed {
                return Err(StopReason::DriveLimiting { node: u8::try_from(j + 1).unwrap_or(0) });
            }
        }
        Ok(())
    }
}

impl<S: RealField + Copy + Real, const N: usize> Native<S, N> {
    /// A drive that still answers operational after the master sent it `go_safe` (in a stop, or
    /// affected in the hold) missed it (a lost frame): it is sent `go_safe` again, once per
    /// cycle. Otherwise it would take the stop's zero torques (or, in the hold, go unheld by its
    /// own loop), which on a brakeless arm under gravity drops its joint.
    #[cold]
    #[inline(never)]
    fn go_safe_again(&mut self, core: &mut Core<S, N, Queue>, node: NodeId, j: usize) {
        let commanded = match core.stage {
            Stage::Stopping { .. } | Stage::Stopped => self.cycling,
            Stage::Holding { .. } => core.latched.is_some_and(|l| l.drive(j) == AffectedDrive::PositionHold),
            _ => false,
        };
        if commanded && self.resent & bit(j) == 0 {
            self.resent |= bit(j);
            self.diag.go_safe_resent += 1;
            Self::queue(core, &self.layout, &Message::NodeCommand(Target::Node(node), NodeCommand::GoSafe));
        }
    }
}

impl<S: RealField + Copy + Real, const N: usize> Profile<S, N> for Native<S, N> {
    type Queue = Queue;
    type Phase = Phase;
    type Stop = StopReason;
    type Diagnostics = Diagnostics;

    fn phase_of(&self, stage: Stage) -> Phase {
        self.phase(stage)
    }

    fn stop_for(&self, anomaly: Anomaly) -> StopReason {
        match anomaly {
            Anomaly::MissingReply { joint } => StopReason::MissingReply { node: joint.saturating_add(1) },
            Anomaly::Limit { joint } => StopReason::Limit { joint },
            Anomaly::Law(e) => StopReason::Law(e),
            Anomaly::GainCheck => StopReason::GainCheck,
            Anomaly::Requested => StopReason::Requested,
            Anomaly::EmergencyStopInput => StopReason::EmergencyStopInput,
        }
    }

    fn joint_of(&self, why: &StopReason) -> Option<u8> {
        match *why {
            StopReason::MissingReply { node }
            | StopReason::DriveFault { node, .. }
            | StopReason::DriveLimiting { node } => node.checked_sub(1).filter(|j| usize::from(*j) < N),
            StopReason::Limit { joint } => Some(joint),
            _ => None,
        }
    }

    /// Where the master wrote the drives' safe-state hold at bring-up (`safe_stiffness`, §6.3),
    /// each affected drive is sent `go_safe` (once, as it joins the hold): it then holds its own
    /// joint at the position it latches, with the last torque it took as feedforward, whether or
    /// not its replies reach the master; otherwise its drive-local damping, or nothing.
    fn hold_affected(&mut self, core: &mut Core<S, N, Queue>, hold: &AffectedHold<S>) -> AffectedDrive {
        if !self.writes_safe_hold(core) {
            return if self.damping_fraction().is_some() { AffectedDrive::Damping } else { AffectedDrive::Nothing };
        }
        let sent = core.latched.is_some_and(|l| l.drive(hold.joint) == AffectedDrive::PositionHold);
        let node = u8::try_from(hold.joint + 1).ok().and_then(NodeId::new);
        if let (false, Some(node)) = (sent, node) {
            Self::queue(core, &self.layout, &Message::NodeCommand(Target::Node(node), NodeCommand::GoSafe));
        }
        AffectedDrive::PositionHold
    }

    fn hold_lost(&self, loss: HoldLoss, _why: StopReason) -> StopReason {
        StopReason::HoldLost(loss)
    }

    fn diagnostics(&self, core: &Core<S, N, Queue>) -> Diagnostics {
        let c = core.counts;
        Diagnostics {
            commanded_cycles: c.commanded_cycles,
            missing_replies: c.missing_replies,
            held_states: c.held_states,
            law_errors: c.law_errors,
            limit_violations: c.limit_violations,
            tx_dropped: c.tx_dropped,
            tx_displaced: c.tx_displaced,
            tx_errors: c.tx_errors,
            ..self.diag
        }
    }

    fn damping_fraction(&self) -> Option<S> {
        self.layout.local_damping().then(|| nalgebra::convert(f64::from(self.config.damping_fraction_permille) * 1e-3))
    }

    fn handle_frame(&mut self, core: &mut Core<S, N, Queue>, now_us: u64, frame: &RawFrame) -> Option<StopReason> {
        let msg = match Message::from_fd_frame(&self.layout, frame) {
            Ok(m) => m,
            Err(_) => {
                self.diag.malformed_frames += 1;
                return None;
            }
        };
        let phase = self.phase(core.stage);
        let index = |n: NodeId| usize::from(n.get()) - 1;
        match msg {
            Message::Heartbeat(n, hb) => {
                self.diag.heartbeats += 1;
                let j = index(n);
                if let Some(s) = self.drive_state.get_mut(j) {
                    *s = hb.state;
                }
                self.booted |= bit(j);
                if phase == Phase::Operational && hb.state != NodeState::Operational {
                    return Some(StopReason::DriveFault { node: n.get(), code: hb.fault });
                }
            }
            Message::State(n, st) => {
                let j = index(n);
                if !self.cycling || check_reply_fresh(frame.raw_id() as u16, self.counter, st.counter).is_err() {
                    self.diag.stale_replies += 1;
                    return None;
                }
                if let (Some(r), Some(s)) = (self.reply.get_mut(j), self.drive_state.get_mut(j)) {
                    *r = Some((st.position_rad::<S>(), st.velocity_rad_s::<S>()));
                    *s = st.state;
                    if st.limit {
                        self.reply_limited |= bit(j);
                    }
                    if at_field_end(st.position_raw, POSITION) || at_field_end(i32::from(st.velocity_raw), VELOCITY) {
                        self.reply_saturated |= bit(j);
                    }
                }
                if st.state == NodeState::Operational {
                    self.go_safe_again(core, n, j);
                }
            }
            Message::Fault(n, f) => {
                self.diag.drive_faults += 1;
                if let Some(s) = self.drive_state.get_mut(index(n)) {
                    *s = f.state;
                }
                if matches!(phase, Phase::Enable | Phase::Operational) {
                    return Some(StopReason::DriveFault { node: n.get(), code: f.code });
                }
            }
            Message::EmergencyStop(_) => return Some(StopReason::EmergencyStop),
            Message::ParamResponse(n, r) => {
                return self.on_param_response(core, now_us, n, r.op, r.index, r.status, r.value)
            }
            Message::Cycle { .. } | Message::NodeCommand(..) | Message::ParamRequest(..) => {
                self.diag.foreign_frames += 1;
            }
        }
        None
    }

    fn begin_cycle(&mut self, core: &mut Core<S, N, Queue>, now_us: u64) -> Result<bool, StopReason> {
        let started = *self.started_at.get_or_insert(now_us);
        match self.phase(core.stage) {
            Phase::WaitBoot | Phase::Configure => return self.bringup_begin(core, now_us, started).map(|()| false),
            Phase::Failed => return Ok(false),
            Phase::Enable | Phase::Operational | Phase::SafeStop => {}
        }
        if self.cycling {
            self.counter = self.counter.wrapping_add(1);
        }
        self.cycling = true;
        self.cycle_open = true;
        self.diag.cycles += 1;
        self.reply = [None; N];
        self.reply_limited = 0;
        self.reply_saturated = 0;
        self.resent = 0;
        Ok(true)
    }

    fn bringup_start(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64) {
        self.send_cycle(core);
    }

    fn bringup_end(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64) -> BringUp<StopReason> {
        if self.bring == Phase::Enable {
            self.end_enable_cycle(core)
        } else {
            BringUp::Stay
        }
    }

    fn send_commands(&mut self, core: &mut Core<S, N, Queue>) {
        self.send_cycle(core);
    }

    fn send_stop(&mut self, core: &mut Core<S, N, Queue>) {
        self.send_cycle(core);
    }

    fn closes_cycle(&mut self) -> bool {
        // Only a cycle that was started has replies to check.
        core::mem::replace(&mut self.cycle_open, false)
    }

    #[inline]
    fn joint_reply(&mut self, _core: &mut Core<S, N, Queue>, j: usize) -> Reply<S, StopReason> {
        match self.reply.get(j).copied().flatten() {
            Some((q, qd)) => Reply::State(q, qd),
            None => Reply::Missing,
        }
    }

    fn check_replies_after(&mut self, core: &mut Core<S, N, Queue>) -> Result<(), StopReason> {
        // In the hold the affected drives are in their safe state (or lost): another drive's
        // state is what counts.
        let affected = core.affected_joints();
        for (j, s) in self.drive_state.iter().enumerate() {
            if *s != NodeState::Operational && affected & bit(j) == 0 {
                let node = u8::try_from(j + 1).unwrap_or(0);
                return Err(StopReason::DriveFault { node, code: FaultCode::None });
            }
        }
        Ok(())
    }

    fn at_range_end(&self) -> u32 {
        // A field at the end of its range reads "at least this far": beyond any limit it can hold,
        // and beyond what the master can check otherwise (§3.2).
        self.reply_saturated
    }

    fn check_before_law(&mut self, _core: &mut Core<S, N, Queue>) -> Result<(), StopReason> {
        self.count_limited_cycles()
    }

    fn encode(
        &mut self,
        core: &mut Core<S, N, Queue>,
        cmd: &Command<S, N>,
        local: Option<&SVector<S, N>>,
        m: &Measured<S, N>,
    ) -> Result<(), StopReason> {
        // Drive-local damping: each drive gets d_j and τ_ff = τ + d_j q̇_j (d_j as the code carries
        // it), so that at the sample drive and law agree (docs/control.md).
        let mut tau_ff = cmd.torque_nm;
        let mut codes = [0u8; N];
        if let Some(d) = local {
            for (j, (code, &dj)) in codes.iter_mut().zip(d.iter()).enumerate() {
                let Some(f) = node(j).and_then(|n| self.layout.command_damping(n)) else { continue };
                let max: S = nalgebra::convert(f64::from(self.damping_max.get(j).copied().unwrap_or(0.0)));
                let e = match f.encode_down(dj.min(max), "damping") {
                    Ok(e) => e,
                    Err(_) => {
                        core.counts.law_errors += 1;
                        return Err(StopReason::Law(LawError::NonFiniteOutput));
                    }
                };
                if e.saturated || dj > max {
                    self.diag.saturated_dampings += 1;
                }
                *code = e.raw as u8;
                let dq: S = f.decode(e.raw);
                if let (Some(t), Some(qd)) = (tau_ff.get_mut(j), m.qd_rad_s.get(j)) {
                    *t += dq * *qd;
                }
            }
        }
        let mut raw = [0i16; N];
        for (j, (r, &tau)) in raw.iter_mut().zip(tau_ff.iter()).enumerate() {
            let Some(node) = node(j) else { continue };
            match self.layout.command_torque(node).encode(tau, "torque") {
                Ok(e) => {
                    if e.saturated {
                        self.diag.saturated_torques += 1;
                    }
                    *r = e.raw as i16;
                }
                Err(_) => {
                    core.counts.law_errors += 1;
                    return Err(StopReason::Law(LawError::NonFiniteOutput));
                }
            }
        }
        self.torque_raw = raw;
        self.damping_raw = codes;
        self.last_command = Some(*cmd);
        Ok(())
    }

    fn enter_stop(&mut self, core: &mut Core<S, N, Queue>, why: &StopReason) -> bool {
        rt_log!(target: "runtime", warn, "safe stop: {} (cycle {})", "safe stop: {:?} (cycle {})", why, self.diag.cycles);
        self.torque_raw = [0; N];
        self.damping_raw = [0; N];
        if self.cycling {
            Self::queue(core, &self.layout, &Message::NodeCommand(Target::All, NodeCommand::GoSafe));
        }
        self.cycling
    }

    fn emergency_stop_frame(&mut self, core: &mut Core<S, N, Queue>) {
        use armbus_protocol::wire::acyclic::{EmergencyStopRepr, StopReason as EstopReason};
        let msg = Message::EmergencyStop(EmergencyStopRepr { reason: EstopReason::Operator, source: 0 });
        Self::queue(core, &self.layout, &msg);
    }
}
