//! Bring-up: every drive's protocol version checked, its configuration written and read back
//! (`docs/protocol.md` §6.4), then the gain check and the enable (`Configure` and `Enable` of
//! the native [`super::Master`]).

use armbus_protocol::node::{NodeCommand, NodeState};
use armbus_protocol::params::{ParamId, ParamStatus, ParamValue};
use armbus_protocol::wire::param::{ParamOp, ParamRequestRepr};
use armbus_protocol::{fixed::Real, Message, NodeId, Target};
use nalgebra::RealField;

use crate::runtime::check::EnableCheck;
use crate::runtime::shared::Core;
use crate::runtime::vocabulary::{bit, BringUp, StopCategory};

use super::{node, Native, Phase, Queue, StopReason};

/// The parameters written to each drive at bring-up, in order, without the safe state's hold.
pub(super) const CONFIG_PARAMS: usize = 10;
/// With the hold: [`CONFIG_PARAMS`], then `safe_stiffness` and `standstill_window`.
pub(super) const CONFIG_PARAMS_HOLD: usize = CONFIG_PARAMS + 2;
/// The index [`Native::config_param`] gives the `protocol_version` check.
const VERSION_CHECK: usize = CONFIG_PARAMS_HOLD;
/// The index [`Native::config_param`] gives the `damping_max` read.
const DAMPING_MAX_READ: usize = CONFIG_PARAMS_HOLD + 1;

/// The exchanges with each drive when `params` parameters are written: its `protocol_version`
/// read, then the writes and as many reads back, then its `damping_max` read (kept, not compared).
pub(super) const fn config_steps(params: usize) -> usize {
    2 + 2 * params
}

/// Step `step` of a drive's bring-up when `params` parameters are written: a write or a read,
/// and which of [`Native::config_param`].
pub(super) const fn config_step(step: usize, params: usize) -> (ParamOp, usize) {
    if step == 0 {
        (ParamOp::Read, VERSION_CHECK)
    } else if step <= params {
        (ParamOp::Write, step - 1)
    } else if step <= 2 * params {
        (ParamOp::Read, step - 1 - params)
    } else {
        (ParamOp::Read, DAMPING_MAX_READ)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct ConfigCursor {
    pub(super) joint: usize,
    pub(super) step: usize,
    /// When the pending request was (at the latest) put on the bus.
    pub(super) sent_at: Option<u64>,
    /// The pending request has been through a `start_cycle` (the latest it is flushed);
    /// until then its timeout has not started.
    pub(super) on_wire: bool,
}

/// Largest safe damping a drive is asked for, as a multiple of the joint's inertia, 1/s: a drive
/// that applies `−d q̇` in its own loop at ≥ 10 kHz (Δ ≤ 100 µs) is stable for `d Δ / M < 2`;
/// this keeps a factor of 4 (`d ≤ M / (2 Δ)`).
const MAX_SAFE_DAMPING_PER_INERTIA: f64 = 5_000.0;

impl<S: RealField + Copy + Real, const N: usize> Native<S, N> {
    /// The start of a period in `WaitBoot` and `Configure`: every drive booted, the parameter
    /// request's timeout.
    pub(super) fn bringup_begin(
        &mut self,
        core: &mut Core<S, N, Queue>,
        now_us: u64,
        started: u64,
    ) -> Result<(), StopReason> {
        if self.bring == Phase::WaitBoot {
            let all = if N >= 32 { u32::MAX } else { (1u32 << N) - 1 };
            if self.booted & all == all {
                rt_log!(target: "runtime::cycle", info, "all {} drives booted: configuring", "all {} drives booted: configuring", N);
                self.bring = Phase::Configure;
                self.send_config_request(core, now_us);
            } else if now_us.saturating_sub(started) > self.config.boot_timeout_us {
                return Err(StopReason::BootTimeout { missing: all & !self.booted });
            }
            return Ok(());
        }
        if let Some(t) = self.cursor.sent_at {
            // A request queued while handling a frame waits for the platform's next flush, at the
            // latest the one after this call: its timeout runs from here.
            if !self.cursor.on_wire {
                self.cursor.on_wire = true;
                self.cursor.sent_at = Some(now_us.max(t));
            } else if now_us.saturating_sub(t) > self.config.param_timeout_us {
                let (id, _) = self.config_param(core, self.cursor.joint, self.step(core).1);
                let node = u8::try_from(self.cursor.joint + 1).unwrap_or(0);
                return Err(StopReason::ConfigFailed { node, index: id as u8 });
            }
        }
        Ok(())
    }

    /// The safe state's position hold is written at bring-up: the stop policy holds the arm (SS2
    /// for some class of stop; the emergency-stop input never holds) and the safe damping is
    /// sized from the model.
    pub(super) fn writes_safe_hold(&self, core: &Core<S, N, Queue>) -> bool {
        let p = core.stop_policy;
        let holds = [p.missing_reply, p.limit, p.law, p.drive_fault, p.requested].contains(&StopCategory::StopThenHold);
        holds && self.config.safe_damping_time_constant_us > 0
    }

    /// The `standstill_window` written with the hold, rad.
    pub(super) fn standstill_window_rad(&self) -> f32 {
        f32::from(self.config.standstill_window_mrad) / 1000.0
    }

    /// The parameters written to each drive.
    fn config_params(&self, core: &Core<S, N, Queue>) -> usize {
        if self.writes_safe_hold(core) {
            CONFIG_PARAMS_HOLD
        } else {
            CONFIG_PARAMS
        }
    }

    /// The current step of the bring-up (see [`config_step`]).
    fn step(&self, core: &Core<S, N, Queue>) -> (ParamOp, usize) {
        config_step(self.cursor.step, self.config_params(core))
    }

    /// Sizes every drive's `safe_damping` from the model at the held pose `q*`:
    /// `d_j = M_jj(q*) / τ` (τ = `safe_damping_time_constant_us`), below
    /// [`MAX_SAFE_DAMPING_PER_INERTIA`]` · M_jj`, within the parameter's range, and on a 1/64
    /// N·m·s/rad grid (so that an f32 and an f64 master write the same value); and the stiffness
    /// of the safe state's hold for which that damping is critical, `k_j = d_j² / (4 M_jj)`
    /// (ω = `d_j / (2 M_jj)`, 50 rad/s for τ = 10 ms), within its range, on a 1/64 N·m/rad grid.
    pub(super) fn size_safe_damping(&mut self, core: &mut Core<S, N, Queue>) {
        let tau_us = self.config.safe_damping_time_constant_us;
        if tau_us == 0 {
            return;
        }
        // In the master's own workspace (overwritten by the first law step): no second `Data` on
        // the MCU's stack.
        crate::kinematics::forward_kinematics(core.controller.model(), &mut core.data, &core.reference.q_rad);
        let m = crate::dynamics::crba(core.controller.model(), &core.data);
        let tau_s = f64::from(tau_us) * 1e-6;
        let (lo, hi) =
            armbus_protocol::params::spec(ParamId::SafeDamping as u8).map_or((0.0, 1.0e3), |s| (s.min, s.max));
        let (k_lo, k_hi) =
            armbus_protocol::params::spec(ParamId::SafeStiffness as u8).map_or((0.0, 1.0e5), |s| (s.min, s.max));
        for (j, (d, k)) in self.safe_damping.iter_mut().zip(self.safe_stiffness.iter_mut()).enumerate() {
            let mjj = m.get((j, j)).map_or(0.0, |x| x.to_f64());
            if !(mjj.is_finite() && mjj > 0.0) {
                continue;
            }
            let want = (mjj / tau_s).min(mjj * MAX_SAFE_DAMPING_PER_INERTIA).clamp(lo, hi);
            // want ≥ 0: rounding half up by the saturating cast.
            let steps = (want * 64.0 + 0.5) as u32;
            *d = (f64::from(steps.max(1)) / 64.0) as f32;
            let dj = f64::from(*d);
            let stiffness = (dj * dj / (4.0 * mjj)).clamp(k_lo, k_hi);
            *k = (f64::from((stiffness * 64.0 + 0.5) as u32) / 64.0) as f32;
        }
    }

    pub(super) fn config_param(&self, core: &Core<S, N, Queue>, joint: usize, k: usize) -> (ParamId, ParamValue) {
        let node_exp = node(joint).map(|n| self.layout.torque_lsb_exp(n)).unwrap_or(-8);
        let limit = core
            .controller
            .model()
            .joints
            .get(joint)
            .map(|j| j.torque_limit_nm.to_f64())
            .unwrap_or(10.0)
            .clamp(0.0, 10_000.0);
        match k {
            0 => (ParamId::JointCount, ParamValue::U32(N as u32)),
            1 => (ParamId::BusMode, ParamValue::U32(self.layout.kind().param_value())),
            2 => (ParamId::TorqueLsbExp, ParamValue::I32(i32::from(node_exp))),
            3 => (ParamId::ControlPeriodUs, ParamValue::U32(self.config.period_us)),
            4 => (ParamId::WatchdogCycles, ParamValue::U32(u32::from(self.config.watchdog_cycles))),
            5 => (ParamId::TorqueLimit, ParamValue::F32(limit as f32)),
            6 => (ParamId::SafeDamping, ParamValue::F32(self.safe_damping.get(joint).copied().unwrap_or(1.0))),
            7 => (ParamId::CommandTiming, ParamValue::U32(u32::from(self.config.command_timing))),
            8 => (ParamId::LocalDamping, ParamValue::U32(u32::from(self.layout.local_damping()))),
            9 => {
                let e = node(joint)
                    .and_then(|n| self.layout.damping_lsb_exps().get(n.index()).copied())
                    .unwrap_or(armbus_protocol::layout::DEFAULT_DAMPING_LSB_EXP);
                (ParamId::DampingLsbExp, ParamValue::I32(i32::from(e)))
            }
            10 => (ParamId::SafeStiffness, ParamValue::F32(self.safe_stiffness.get(joint).copied().unwrap_or(0.0))),
            11 => (ParamId::StandstillWindow, ParamValue::F32(self.standstill_window_rad())),
            DAMPING_MAX_READ => (ParamId::DampingMax, ParamValue::F32(0.0)),
            // A drive of another protocol version is not configured (its frames would not check).
            _ => (ParamId::ProtocolVersion, ParamValue::U32(armbus_protocol::params::PROTOCOL_VERSION)),
        }
    }

    pub(super) fn send_config_request(&mut self, core: &mut Core<S, N, Queue>, now_us: u64) {
        let c = self.cursor;
        let Some(node) = node(c.joint) else { return };
        let (op, k) = self.step(core);
        let (id, value) = self.config_param(core, c.joint, k);
        let write = op == ParamOp::Write;
        let req = ParamRequestRepr {
            op: if write { ParamOp::Write } else { ParamOp::Read },
            index: id as u8,
            value: if write { value.to_bits() } else { 0 },
        };
        Self::queue(core, &self.layout, &Message::ParamRequest(node, req));
        self.cursor.sent_at = Some(now_us);
        self.cursor.on_wire = false;
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn on_param_response(
        &mut self,
        core: &mut Core<S, N, Queue>,
        now_us: u64,
        n: NodeId,
        op: ParamOp,
        index: u8,
        status: ParamStatus,
        value: u32,
    ) -> Option<StopReason> {
        if self.phase(core.stage) != Phase::Configure || self.cursor.sent_at.is_none() {
            self.diag.foreign_frames += 1;
            return None;
        }
        let c = self.cursor;
        let (want_op, k) = self.step(core);
        let (id, want) = self.config_param(core, c.joint, k);
        if usize::from(n.get()) != c.joint + 1 || index != id as u8 || op != want_op {
            self.diag.foreign_frames += 1;
            return None;
        }
        if k == DAMPING_MAX_READ {
            // The drive's own limit: kept, and every damping code is clamped below it.
            let d = f32::from_bits(value);
            match (status, self.damping_max.get_mut(c.joint)) {
                (ParamStatus::Ok, Some(slot)) if d.is_finite() && d >= 0.0 => *slot = d,
                _ => return Some(StopReason::ConfigFailed { node: n.get(), index }),
            }
        } else if status != ParamStatus::Ok || value != want.to_bits() {
            return Some(StopReason::ConfigFailed { node: n.get(), index });
        }
        self.cursor.step += 1;
        self.cursor.sent_at = None;
        if self.cursor.step == config_steps(self.config_params(core)) {
            self.cursor.step = 0;
            self.cursor.joint += 1;
        }
        if self.cursor.joint == N {
            rt_log!(target: "runtime::bringup", info, "drives configured and read back: enabling", "drives configured and read back: enabling");
            self.bring = Phase::Enable;
        } else {
            self.send_config_request(core, now_us);
        }
        None
    }

    /// Takes the replies of an enabling cycle: no torque is commanded yet, so a missing reply is
    /// counted and waited for (up to `enable_timeout_cycles`), not a stop. `true` once every drive
    /// has answered at least once.
    pub(super) fn take_enable_replies(&mut self, core: &mut Core<S, N, Queue>) -> bool {
        for j in 0..N {
            let reply = self.reply.get(j).copied().flatten();
            let Some(valid) = core.last_valid.get_mut(j) else { continue };
            match reply {
                Some(r) => *valid = Some(r),
                None => core.counts.missing_replies += 1,
            }
        }
        core.last_valid.iter().all(Option::is_some)
    }

    pub(super) fn end_enable_cycle(&mut self, core: &mut Core<S, N, Queue>) -> BringUp<StopReason> {
        if !self.take_enable_replies(core) {
            return self.enable_timeout_tick();
        }
        let all_pre = self.drive_state.iter().all(|s| *s == NodeState::PreOperational);
        let all_op = self.drive_state.iter().all(|s| *s == NodeState::Operational);
        if all_op && self.enable_sent {
            rt_log!(target: "runtime::bringup", info, "all drives operational", "all drives operational");
            return BringUp::Operational { hold_pose: false, check_replies: true };
        }
        if !self.enable_sent && all_pre {
            // With drive-local damping the master checks only that the loop's modes exist
            // (`check_before_enable`); the host's exact check is the verdict on the drives' loops.
            let how = EnableCheck {
                period_us: self.config.period_us,
                delayed: self.config.command_delay_periods > 0,
                local_damping: self.layout.local_damping(),
                gain_check: self.config.gain_check,
                hold_measured_pose: false,
            };
            if let Err(a) = core.check_at_measured(&how) {
                return BringUp::Stop(crate::runtime::profile::Profile::stop_for(self, a));
            }
            Self::queue(core, &self.layout, &Message::NodeCommand(Target::All, NodeCommand::Enable));
            self.enable_sent = true;
            // The timeout now counts the wait for every drive to report operational.
            self.enable_cycles = 0;
            return BringUp::Stay;
        }
        self.enable_timeout_tick()
    }

    pub(super) fn enable_timeout_tick(&mut self) -> BringUp<StopReason> {
        self.enable_cycles = self.enable_cycles.saturating_add(1);
        if self.enable_cycles > self.config.enable_timeout_cycles {
            let mut missing = 0;
            for (j, s) in self.drive_state.iter().enumerate() {
                if *s != NodeState::Operational {
                    missing |= bit(j);
                }
            }
            return BringUp::Stop(StopReason::EnableTimeout { missing });
        }
        BringUp::Stay
    }
}
