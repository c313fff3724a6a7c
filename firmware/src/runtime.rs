//! The bus master: bring-up, the operational cycle, anomaly handling and the safe stop
//! (`docs/protocol.md` §3, §6.4; `docs/runtime.md`).
//!
//! ```text
//! WaitBoot ──all heartbeats──► Configure ──written and read back──► Enable ──all operational──► Operational
//!    │ timeout                    │ refused / timeout                 │ gain check fails / timeout     │ anomaly
//!    └───────────► Failed ◄───────┘                                   └──────────► SafeStop ◄──────────┘
//! ```
//!
//! Each control period the platform calls [`Master::start_cycle`] (queue the cycle frame with the
//! counter and the torques computed last cycle), feeds every received frame to
//! [`Master::handle_frame`], and at the deadline (`T − compute`) calls [`Master::end_cycle`]: the
//! N replies are checked, the law runs, and the torques for the next cycle are encoded.
//! [`Master::flush`] moves queued frames to the controller, honouring a displaced frame.
//!
//! A missing, late, corrupt or stale reply is replaced by the joint's last valid state for at most
//! `hold_cycles` (default 1) consecutive cycles; beyond that, and on a drive fault or a drive that
//! left operational, an emergency stop, a law error (non-finite input or result, M not positive
//! definite), a joint outside its position or velocity limits, or a gain check that fails before
//! enabling, the master commands `go_safe` to every drive and keeps cycling with zero torques so the
//! drives' safe behaviour brakes the arm while their replies are still watched. Nothing on this path
//! panics or allocates; every anomaly is counted in [`Diagnostics`].

use armbus_protocol::e2e::check_reply_fresh;
use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::params::{ParamId, ParamStatus, ParamValue};
use armbus_protocol::wire::cycle::CycleRepr;
use armbus_protocol::wire::param::{ParamOp, ParamRequestRepr};
use armbus_protocol::{fixed::Real, Layout, Message, NodeId, RawFrame, Target, MAX_NODES};
use heapless::Deque;
use nalgebra::{RealField, SVector};

use crate::bus::CanBus;
use crate::kinematics::Data;
use crate::law::{Command, Controller, LawError, Measured, Reference, Terms};
use crate::stability::{check_gains_delayed, Verdict};

/// Settings of the runtime.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RuntimeConfig {
    /// Control period, µs (written to every drive).
    pub period_us: u32,
    /// Cycles a joint's last valid state may stand in for a missing reply (default 1).
    pub hold_cycles: u8,
    /// Time allowed for every drive's boot heartbeat, µs.
    pub boot_timeout_us: u64,
    /// Time allowed for one parameter response, µs (protocol: 10 ms), counted from the first
    /// [`Master::start_cycle`] after the request was queued (the latest the platform flushes it).
    pub param_timeout_us: u64,
    /// Drive watchdog, cycles (written to every drive).
    pub watchdog_cycles: u8,
    /// 0: drives apply a command on receipt; 1: at the next SYNC (written to every drive).
    pub command_timing: u8,
    /// Cycles allowed between `enable` and every drive reporting operational.
    pub enable_timeout_cycles: u8,
    /// Run the gain check at the measured pose before enabling, and refuse to enable if it fails.
    pub gain_check: bool,
    /// Periods from a state sample to its command taking effect, as the gain check models it: 1 on
    /// a real bus (§3.3), 0 in the lockstep simulator that collapses the delay.
    pub command_delay_periods: u8,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        Self {
            period_us: 1000,
            hold_cycles: 1,
            boot_timeout_us: 1_000_000,
            param_timeout_us: 10_000,
            watchdog_cycles: 3,
            command_timing: 0,
            enable_timeout_cycles: 10,
            gain_check: true,
            command_delay_periods: 1,
        }
    }
}

/// Where the master is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// Waiting for every drive's heartbeat.
    WaitBoot,
    /// Writing and reading back the drives' parameters.
    Configure,
    /// Cycling with zero torques; `enable` sent once every drive answers.
    Enable,
    /// The law commands the torques.
    Operational,
    /// Drives commanded to their safe state; cycling with zero torques.
    SafeStop,
    /// Bring-up failed before any torque; nothing is sent.
    Failed,
}

/// Why the master stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StopReason {
    /// These drives (bit `j−1` for node `j`) sent no heartbeat in time.
    BootTimeout {
        /// Missing drives.
        missing: u32,
    },
    /// A parameter write was refused, read back different, or not answered.
    ConfigFailed {
        /// The drive.
        node: u8,
        /// The parameter index.
        index: u8,
    },
    /// These drives did not reach operational after `enable`.
    EnableTimeout {
        /// Drives not operational.
        missing: u32,
    },
    /// The gain check failed at the measured pose: not enabled.
    GainCheck,
    /// A drive's reply was missing, late, corrupt or stale beyond `hold_cycles`.
    MissingReply {
        /// The drive.
        node: u8,
    },
    /// A drive reported a fault or left operational.
    DriveFault {
        /// The drive.
        node: u8,
        /// Its fault code (`None` if it only changed state).
        code: FaultCode,
    },
    /// An emergency stop frame was seen.
    EmergencyStop,
    /// The law produced no torque.
    Law(LawError),
    /// A joint left its position or velocity limits.
    Limit {
        /// Joint index (0-based).
        joint: u8,
    },
    /// [`Master::request_stop`].
    Requested,
    /// [`Master::bus_off`]: the platform's CAN controller went bus-off.
    BusOff,
}

/// Counters of every anomaly, readable by the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Diagnostics {
    /// Cycles started.
    pub cycles: u64,
    /// Operational cycles whose torques came from the law.
    pub commanded_cycles: u64,
    /// Replies missing (or late, corrupt, stale) at a deadline.
    pub missing_replies: u64,
    /// Replies rejected as stale (counter of another cycle).
    pub stale_replies: u64,
    /// Frames that failed to decode (§10).
    pub malformed_frames: u64,
    /// Times a last valid state stood in for a reply.
    pub held_states: u64,
    /// Fault frames received.
    pub drive_faults: u64,
    /// Law errors.
    pub law_errors: u64,
    /// Position or velocity limit violations.
    pub limit_violations: u64,
    /// Frames dropped because the outbox was full.
    pub tx_dropped: u64,
    /// Frames handed back by the controller and queued again.
    pub tx_displaced: u64,
    /// Controller transmit errors.
    pub tx_errors: u64,
    /// Heartbeats received.
    pub heartbeats: u64,
    /// Frames only another master would send (cycle, commands, parameter requests).
    pub foreign_frames: u64,
    /// Torques that were clipped to a joint's limit.
    pub saturated_torques: u64,
}

/// The parameters written to each drive at bring-up, in order.
const CONFIG_PARAMS: usize = 7;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ConfigCursor {
    joint: usize,
    step: usize,
    /// When the pending request was (at the latest) put on the bus.
    sent_at: Option<u64>,
    /// The pending request has been through a [`Master::start_cycle`] (the latest it is flushed);
    /// until then its timeout has not started.
    on_wire: bool,
}

/// The bus master for N joints.
#[derive(Debug)]
pub struct Master<S: RealField + Copy + Real, const N: usize> {
    layout: Layout,
    config: RuntimeConfig,
    controller: Controller<S, N>,
    reference: Reference<S, N>,
    data: Data<S, N>,
    /// The law's workspace (kept so that a step neither clears nor copies it).
    terms: Terms<S, N>,
    phase: Phase,
    stop: Option<StopReason>,
    started_at: Option<u64>,
    counter: u8,
    cycling: bool,
    cycle_open: bool,
    torque_raw: [i16; N],
    reply: [Option<(S, S)>; N],
    last_valid: [(S, S); N],
    have_valid: [bool; N],
    held: [u8; N],
    drive_state: [NodeState; N],
    booted: u32,
    cursor: ConfigCursor,
    enable_sent: bool,
    enable_cycles: u8,
    outbox: Deque<RawFrame, 32>,
    diag: Diagnostics,
    last_command: Option<Command<S, N>>,
}

fn bit(j: usize) -> u32 {
    1u32 << (j & 31)
}

impl<S: RealField + Copy + Real, const N: usize> Master<S, N> {
    /// A master for `layout` (which must have N joints) running `controller` towards `reference`.
    ///
    /// # Errors
    /// [`armbus_protocol::Error::BadLayout`] when the layout's joint count is not N.
    pub fn new(
        layout: Layout,
        controller: Controller<S, N>,
        reference: Reference<S, N>,
        config: RuntimeConfig,
    ) -> Result<Self, armbus_protocol::Error> {
        if layout.joints() != N || N > MAX_NODES {
            return Err(armbus_protocol::Error::BadLayout);
        }
        Ok(Self {
            layout,
            config,
            controller,
            reference,
            data: Data::default(),
            terms: Terms::zeroed(),
            phase: Phase::WaitBoot,
            stop: None,
            started_at: None,
            counter: 0,
            cycling: false,
            cycle_open: false,
            torque_raw: [0; N],
            reply: [None; N],
            last_valid: [(S::zero(), S::zero()); N],
            have_valid: [false; N],
            held: [0; N],
            drive_state: [NodeState::Boot; N],
            booted: 0,
            cursor: ConfigCursor { joint: 0, step: 0, sent_at: None, on_wire: false },
            enable_sent: false,
            enable_cycles: 0,
            outbox: Deque::new(),
            diag: Diagnostics::default(),
            last_command: None,
        })
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Why the master stopped, if it did.
    pub fn stop_reason(&self) -> Option<StopReason> {
        self.stop
    }

    /// The anomaly counters.
    pub fn diagnostics(&self) -> Diagnostics {
        self.diag
    }

    /// The last command the law produced.
    pub fn last_command(&self) -> Option<&Command<S, N>> {
        self.last_command.as_ref()
    }

    /// The counter of the current cycle.
    pub fn counter(&self) -> u8 {
        self.counter
    }

    /// The references (to change them between cycles, e.g. along a trajectory).
    pub fn reference_mut(&mut self) -> &mut Reference<S, N> {
        &mut self.reference
    }

    /// The joint states the law used last (held or received), rad and rad/s.
    pub fn joint_states(&self) -> [(S, S); N] {
        self.last_valid
    }

    /// State replies accepted so far in the open cycle (a host loop may run the law as soon as all
    /// N are in instead of waiting for the deadline).
    pub fn replies_received(&self) -> usize {
        self.reply.iter().filter(|r| r.is_some()).count()
    }

    /// Asks for a safe stop (e.g. from an operator input).
    pub fn request_stop(&mut self) {
        self.safe_stop(StopReason::Requested);
    }

    /// The platform's CAN controller reported bus-off: a safe stop. Nothing the master sends gets
    /// out until the controller is back on the bus (its automatic recovery after 128 × 11
    /// recessive bits, or a restart); the drives' watchdogs stop them meanwhile, and the queued
    /// `go_safe` and the zero-torque cycles go out once it is back. The master never resumes
    /// torque by itself after a bus-off.
    pub fn bus_off(&mut self) {
        self.safe_stop(StopReason::BusOff);
    }

    fn node(j: usize) -> Option<NodeId> {
        NodeId::new(u8::try_from(j + 1).ok()?)
    }

    fn queue(&mut self, msg: &Message) {
        match msg.to_raw(&self.layout) {
            Ok(f) => {
                if self.outbox.push_back(f).is_err() {
                    self.diag.tx_dropped += 1;
                }
            }
            Err(_) => self.diag.tx_dropped += 1,
        }
    }

    fn safe_stop(&mut self, reason: StopReason) {
        if matches!(self.phase, Phase::SafeStop | Phase::Failed) {
            return;
        }
        rt_log!(warn, "safe stop: {} (cycle {})", "safe stop: {:?} (cycle {})", reason, self.diag.cycles);
        self.stop = Some(reason);
        self.torque_raw = [0; N];
        if self.cycling {
            self.phase = Phase::SafeStop;
            self.queue(&Message::NodeCommand(Target::All, NodeCommand::GoSafe));
        } else {
            self.phase = Phase::Failed;
        }
    }

    /// Moves queued frames to the controller. A displaced frame goes back to the front of the
    /// queue, so a frame of lower priority never holds up one of higher priority.
    pub fn flush(&mut self, bus: &mut impl CanBus) {
        while let Some(f) = self.outbox.pop_front() {
            match bus.transmit(&f) {
                Ok(None) => {}
                Ok(Some(displaced)) => {
                    self.diag.tx_displaced += 1;
                    if self.outbox.push_front(displaced).is_err() {
                        self.diag.tx_dropped += 1;
                    }
                }
                Err(nb::Error::WouldBlock) => {
                    if self.outbox.push_front(f).is_err() {
                        self.diag.tx_dropped += 1;
                    }
                    return;
                }
                Err(nb::Error::Other(_)) => self.diag.tx_errors += 1,
            }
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

    fn config_param(&self, joint: usize, k: usize) -> (ParamId, ParamValue) {
        let node_exp = Self::node(joint).map(|n| self.layout.torque_lsb_exp(n)).unwrap_or(-8);
        let limit = self
            .controller
            .model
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
            _ => (ParamId::CommandTiming, ParamValue::U32(u32::from(self.config.command_timing))),
        }
    }

    fn send_config_request(&mut self, now_us: u64) {
        let c = self.cursor;
        let Some(node) = Self::node(c.joint) else { return };
        let (id, value) = self.config_param(c.joint, c.step % CONFIG_PARAMS);
        let write = c.step < CONFIG_PARAMS;
        let req = ParamRequestRepr {
            op: if write { ParamOp::Write } else { ParamOp::Read },
            index: id as u8,
            value: if write { value.to_bits() } else { 0 },
        };
        self.queue(&Message::ParamRequest(node, req));
        self.cursor.sent_at = Some(now_us);
        self.cursor.on_wire = false;
    }

    fn on_param_response(&mut self, now_us: u64, n: NodeId, op: ParamOp, index: u8, status: ParamStatus, value: u32) {
        if self.phase != Phase::Configure || self.cursor.sent_at.is_none() {
            self.diag.foreign_frames += 1;
            return;
        }
        let c = self.cursor;
        let (id, want) = self.config_param(c.joint, c.step % CONFIG_PARAMS);
        let want_op = if c.step < CONFIG_PARAMS { ParamOp::Write } else { ParamOp::Read };
        if usize::from(n.get()) != c.joint + 1 || index != id as u8 || op != want_op {
            self.diag.foreign_frames += 1;
            return;
        }
        if status != ParamStatus::Ok || value != want.to_bits() {
            self.safe_stop(StopReason::ConfigFailed { node: n.get(), index });
            return;
        }
        self.cursor.step += 1;
        self.cursor.sent_at = None;
        if self.cursor.step == 2 * CONFIG_PARAMS {
            self.cursor.step = 0;
            self.cursor.joint += 1;
        }
        if self.cursor.joint == N {
            rt_log!(info, "drives configured and read back: enabling", "drives configured and read back: enabling");
            self.phase = Phase::Enable;
        } else {
            self.send_config_request(now_us);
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
                        let (id, _) = self.config_param(self.cursor.joint, self.cursor.step % CONFIG_PARAMS);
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
        let torques = self.torque_raw;
        for k in 0..self.layout.cycle_frames() {
            let slice = torques.get(self.layout.frame_joints(k)).unwrap_or(&[]);
            if let Ok(repr) = CycleRepr::new(self.counter, slice) {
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

    fn take_replies(&mut self) -> Result<(), StopReason> {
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

    fn measured(&self) -> Measured<S, N> {
        let q = SVector::<S, N>::from_fn(|i, _| self.last_valid.get(i).map(|x| x.0).unwrap_or_else(S::zero));
        let qd = SVector::<S, N>::from_fn(|i, _| self.last_valid.get(i).map(|x| x.1).unwrap_or_else(S::zero));
        Measured::state(q, qd)
    }

    /// Takes the replies of an enabling cycle: no torque is commanded yet, so a missing reply is
    /// counted and waited for (up to `enable_timeout_cycles`), not a stop. `true` once every drive
    /// has answered at least once.
    fn take_enable_replies(&mut self) -> bool {
        for j in 0..N {
            let reply = self.reply.get(j).copied().flatten();
            let (Some(valid), Some(have)) = (self.last_valid.get_mut(j), self.have_valid.get_mut(j)) else {
                continue;
            };
            match reply {
                Some(r) => {
                    *valid = r;
                    *have = true;
                }
                None => self.diag.missing_replies += 1,
            }
        }
        self.have_valid.iter().all(|h| *h)
    }

    fn end_enable_cycle(&mut self) {
        if !self.take_enable_replies() {
            self.enable_timeout_tick();
            return;
        }
        let all_pre = self.drive_state.iter().all(|s| *s == NodeState::PreOperational);
        let all_op = self.drive_state.iter().all(|s| *s == NodeState::Operational);
        if all_op && self.enable_sent {
            rt_log!(info, "all drives operational", "all drives operational");
            self.phase = Phase::Operational;
            self.end_operational_cycle();
            return;
        }
        if !self.enable_sent && all_pre {
            let m = self.measured();
            if self.config.gain_check {
                let c = &self.controller;
                let period: S = nalgebra::convert(f64::from(self.config.period_us) * 1e-6);
                let ok = matches!(
                    check_gains_delayed(&c.model, &c.law, &c.gains, period, self.config.command_delay_periods > 0, [&m.q_rad]),
                    Ok(r) if r.verdict == Verdict::Stable
                );
                if !ok {
                    self.safe_stop(StopReason::GainCheck);
                    return;
                }
            }
            // The law once at the measured state before the drives are enabled: an error here (M
            // not positive definite, a non-finite result) would stop the first operational cycle,
            // so it refuses the enable instead. On a host it also brings the law's code and data
            // into memory before the first cycle that has a deadline (an emulated or loaded
            // machine otherwise stalls that cycle on the page faults).
            if let Err(e) = self.controller.step_in(&mut self.data, &mut self.terms, &m, &self.reference) {
                self.safe_stop(StopReason::Law(e));
                return;
            }
            self.queue(&Message::NodeCommand(Target::All, NodeCommand::Enable));
            self.enable_sent = true;
            // The timeout now counts the wait for every drive to report operational.
            self.enable_cycles = 0;
            return;
        }
        self.enable_timeout_tick();
    }

    fn enable_timeout_tick(&mut self) {
        self.enable_cycles = self.enable_cycles.saturating_add(1);
        if self.enable_cycles > self.config.enable_timeout_cycles {
            let mut missing = 0;
            for (j, s) in self.drive_state.iter().enumerate() {
                if *s != NodeState::Operational {
                    missing |= bit(j);
                }
            }
            self.safe_stop(StopReason::EnableTimeout { missing });
        }
    }

    fn end_operational_cycle(&mut self) {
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
        let joints = self.controller.model.joints.iter().zip(m.q_rad.iter().zip(m.qd_rad_s.iter()));
        for (j, (joint, (&q, &qd))) in joints.enumerate() {
            let (lo, hi) = joint.position_limits_rad;
            if q < lo || q > hi || qd.abs() > joint.velocity_limit_rad_s {
                self.diag.limit_violations += 1;
                self.safe_stop(StopReason::Limit { joint: j as u8 });
                return;
            }
        }
        let cmd = match self.controller.step_in(&mut self.data, &mut self.terms, &m, &self.reference) {
            Ok(c) => c,
            Err(e) => {
                self.diag.law_errors += 1;
                self.safe_stop(StopReason::Law(e));
                return;
            }
        };
        let mut raw = [0i16; N];
        for (j, (r, &tau)) in raw.iter_mut().zip(cmd.torque_nm.iter()).enumerate() {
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
        self.last_command = Some(cmd);
    }
}
