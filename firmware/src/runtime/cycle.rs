//! The cycle: frames in ([`Master::handle_frame`]), the cycle frame out ([`Master::start_cycle`]),
//! and at the deadline the replies checked, the law run and the torques encoded
//! ([`Master::end_cycle`]).

use crate::bus::CanBus;
use crate::law::{LawError, Measured};
use armbus_protocol::bits::BitField;
use armbus_protocol::e2e::check_reply_fresh;
use armbus_protocol::node::{FaultCode, NodeState};
use armbus_protocol::wire::cycle::CycleRepr;
use armbus_protocol::wire::state::{POSITION, VELOCITY};
use armbus_protocol::{fixed::Real, Message, NodeId, RawFrame};
use nalgebra::{RealField, SVector};

use super::*;

/// `raw` is the most negative or the most positive value of `field`: the sender clamped it.
fn at_field_end(raw: i32, field: BitField) -> bool {
    let raw = i64::from(raw);
    raw <= field.raw_min() || raw >= field.raw_max()
}

impl<S: RealField + Copy + Real, const N: usize> Master<S, N> {
    /// Reads every frame waiting in the controller.
    pub fn receive_all(&mut self, now_us: u64, bus: &mut impl CanBus) {
        for _ in 0..256 {
            match bus.receive() {
                Ok(f) => self.handle_frame(now_us, &f),
                Err(_) => return,
            }
        }
    }

    /// Handles one received frame.
    pub fn handle_frame(&mut self, now_us: u64, frame: &RawFrame) {
        let msg = match Message::from_fd_frame(&self.layout, frame) {
            Ok(m) => m,
            Err(_) => {
                self.diag.malformed_frames += 1;
                return;
            }
        };
        let index = |n: NodeId| usize::from(n.get()) - 1;
        match msg {
            Message::Heartbeat(n, hb) => {
                self.diag.heartbeats += 1;
                let j = index(n);
                if let Some(s) = self.drive_state.get_mut(j) {
                    *s = hb.state;
                }
                self.booted |= bit(j);
                if self.phase == Phase::Operational && hb.state != NodeState::Operational {
                    self.safe_stop(StopReason::DriveFault { node: n.get(), code: hb.fault });
                }
            }
            Message::State(n, st) => {
                let j = index(n);
                if !self.cycling || check_reply_fresh(frame.raw_id() as u16, self.counter, st.counter).is_err() {
                    self.diag.stale_replies += 1;
                    return;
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
            }
            Message::Fault(n, f) => {
                self.diag.drive_faults += 1;
                if let Some(s) = self.drive_state.get_mut(index(n)) {
                    *s = f.state;
                }
                if matches!(self.phase, Phase::Enable | Phase::Operational) {
                    self.safe_stop(StopReason::DriveFault { node: n.get(), code: f.code });
                }
            }
            Message::EmergencyStop(_) => self.safe_stop(StopReason::EmergencyStop),
            Message::ParamResponse(n, r) => self.on_param_response(now_us, n, r.op, r.index, r.status, r.value),
            Message::Cycle { .. } | Message::NodeCommand(..) | Message::ParamRequest(..) => {
                self.diag.foreign_frames += 1;
            }
        }
    }

    /// Starts a control period at `now_us`: bring-up steps, or the cycle frame(s) with the counter
    /// and the torques computed at the last [`Master::end_cycle`].
    pub fn start_cycle(&mut self, now_us: u64) {
        let started = *self.started_at.get_or_insert(now_us);
        match self.phase {
            Phase::WaitBoot => {
                let all = if N >= 32 { u32::MAX } else { (1u32 << N) - 1 };
                if self.booted & all == all {
                    rt_log!(info, "all {} drives booted: configuring", "all {} drives booted: configuring", N);
                    self.phase = Phase::Configure;
                    self.send_config_request(now_us);
                } else if now_us.saturating_sub(started) > self.config.boot_timeout_us {
                    self.safe_stop(StopReason::BootTimeout { missing: all & !self.booted });
                }
                return;
            }
            Phase::Configure => {
                if let Some(t) = self.cursor.sent_at {
                    // A request queued while handling a frame waits for the platform's next flush,
                    // at the latest the one after this call: its timeout runs from here.
                    if !self.cursor.on_wire {
                        self.cursor.on_wire = true;
                        self.cursor.sent_at = Some(now_us.max(t));
                    } else if now_us.saturating_sub(t) > self.config.param_timeout_us {
                        let (id, _) = self.config_param(self.cursor.joint, bringup::config_step(self.cursor.step).1);
                        let node = u8::try_from(self.cursor.joint + 1).unwrap_or(0);
                        self.safe_stop(StopReason::ConfigFailed { node, index: id as u8 });
                    }
                }
                return;
            }
            Phase::Failed => return,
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
                self.queue(&Message::Cycle { index: k as u8, repr });
            }
        }
    }

    /// The deadline of the cycle: checks the replies, runs the law, encodes the next torques.
    pub fn end_cycle(&mut self, _now_us: u64) {
        // Only a cycle that was started has replies to check.
        if !core::mem::replace(&mut self.cycle_open, false) {
            return;
        }
        match self.phase {
            Phase::Enable => self.end_enable_cycle(),
            Phase::Operational => self.end_operational_cycle(),
            _ => {}
        }
    }

    pub(super) fn take_replies(&mut self) -> Result<(), StopReason> {
        for j in 0..N {
            let node = u8::try_from(j + 1).unwrap_or(0);
            let reply = self.reply.get(j).copied().flatten();
            let (Some(valid), Some(held), Some(have)) =
                (self.last_valid.get_mut(j), self.held.get_mut(j), self.have_valid.get_mut(j))
            else {
                continue;
            };
            match reply {
                Some(r) => {
                    *valid = r;
                    *held = 0;
                    *have = true;
                }
                None => {
                    self.diag.missing_replies += 1;
                    if *have && *held < self.config.hold_cycles {
                        *held += 1;
                        self.diag.held_states += 1;
                    } else {
                        return Err(StopReason::MissingReply { node });
                    }
                }
            }
        }
        Ok(())
    }

    /// Counts each drive's consecutive cycles with the `limit` bit; a drive past
    /// [`RuntimeConfig::limit_timeout_us`] stops the master.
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

    pub(super) fn measured(&self) -> Measured<S, N> {
        let q = SVector::<S, N>::from_fn(|i, _| self.last_valid.get(i).map(|x| x.0).unwrap_or_else(S::zero));
        let qd = SVector::<S, N>::from_fn(|i, _| self.last_valid.get(i).map(|x| x.1).unwrap_or_else(S::zero));
        Measured::state(q, qd)
    }

    pub(super) fn end_operational_cycle(&mut self) {
        if let Err(r) = self.take_replies() {
            self.safe_stop(r);
            return;
        }
        for (j, s) in self.drive_state.iter().enumerate() {
            if *s != NodeState::Operational {
                let node = u8::try_from(j + 1).unwrap_or(0);
                self.safe_stop(StopReason::DriveFault { node, code: FaultCode::None });
                return;
            }
        }
        let m = self.measured();
        let joints = self.controller.model().joints.iter().zip(m.q_rad.iter().zip(m.qd_rad_s.iter()));
        for (j, (joint, (&q, &qd))) in joints.enumerate() {
            let (lo, hi) = joint.position_limits_rad;
            // A field at the end of its range reads "at least this far": beyond any limit it can
            // hold, and beyond what the master can check otherwise (§3.2).
            let saturated = self.reply_saturated & bit(j) != 0;
            if saturated || q < lo || q > hi || qd.abs() > joint.velocity_limit_rad_s {
                self.diag.limit_violations += 1;
                self.safe_stop(StopReason::Limit { joint: j as u8 });
                return;
            }
        }
        if let Err(r) = self.count_limited_cycles() {
            self.safe_stop(r);
            return;
        }
        let fraction: Option<S> = self
            .layout
            .local_damping()
            .then(|| nalgebra::convert(f64::from(self.config.damping_fraction_permille) * 1e-3));
        let (cmd, local) =
            match self.controller.step_damped_in(&mut self.data, &mut self.terms, &m, &self.reference, fraction) {
                Ok(c) => c,
                Err(e) => {
                    self.diag.law_errors += 1;
                    self.safe_stop(StopReason::Law(e));
                    return;
                }
            };
        // Drive-local damping: each drive gets d_j and τ_ff = τ + d_j q̇_j (d_j as the code carries
        // it), so that at the sample drive and law agree (docs/control.md).
        let mut tau_ff = cmd.torque_nm;
        let mut codes = [0u8; N];
        if let Some(d) = local {
            for (j, (code, &dj)) in codes.iter_mut().zip(d.iter()).enumerate() {
                let Some(f) = Self::node(j).and_then(|n| self.layout.command_damping(n)) else { continue };
                let max: S = nalgebra::convert(f64::from(self.damping_max.get(j).copied().unwrap_or(0.0)));
                let e = match f.encode_down(dj.min(max), "damping") {
                    Ok(e) => e,
                    Err(_) => {
                        self.diag.law_errors += 1;
                        self.safe_stop(StopReason::Law(LawError::NonFiniteOutput));
                        return;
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
            let Some(node) = Self::node(j) else { continue };
            match self.layout.command_torque(node).encode(tau, "torque") {
                Ok(e) => {
                    if e.saturated {
                        self.diag.saturated_torques += 1;
                    }
                    *r = e.raw as i16;
                }
                Err(_) => {
                    self.diag.law_errors += 1;
                    self.safe_stop(StopReason::Law(LawError::NonFiniteOutput));
                    return;
                }
            }
        }
        self.diag.commanded_cycles += 1;
        self.torque_raw = raw;
        self.damping_raw = codes;
        self.last_command = Some(cmd);
    }
}
