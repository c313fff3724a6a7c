//! The armbus native drive profile: a simulated joint drive that speaks `docs/protocol.md`
//! exactly: the state machine (§6), the
//! cycle (§3: latch on SYNC, reply, apply the torque on receipt or at the next SYNC), end-to-end
//! checks (§4), the emergency stop, fault frames, node commands, parameter access (§5, §7), the
//! heartbeat, the watchdog and the safe behaviour (§6.3: damping, or the position hold around
//! the position latched on entry with standstill monitoring), and the malformed-frame rules (§10).
//!
//! The drive is a pure state machine over time: [`SimDrive::receive`] takes a frame at a time
//! `now_us`, [`SimDrive::poll`] advances its timers (boot, heartbeat, watchdog, limits); both push
//! the frames it sends into `out`. [`SimDrive::torque_nm`] is the torque it applies to its joint,
//! through its [`DriveTrain`] (the physics shared by every profile).

use armbus_protocol::node::{FaultCode, NodeCommand, NodeState, SafeMode};
use armbus_protocol::params::{ParamId, ParamStore, ParamValue};
use armbus_protocol::wire::acyclic::{FaultRepr, HeartbeatRepr};
use armbus_protocol::wire::param::{ParamOp, ParamResponseRepr};
use armbus_protocol::wire::state::StateRepr;
use armbus_protocol::{e2e::SequenceChecker, BusKind, Error, FrameId, Layout, Message, NodeId, RawFrame, Target};

use crate::sim::drive::train::DriveTrain;
use crate::sim::drive::{DriveOptions, JointSense, Latch};

/// Counters of what the drive saw (beyond the parameters `malformed_count` and `e2e_error_count`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriveStats {
    /// Valid cycle (SYNC) frames answered.
    pub replies: u64,
    /// Commands applied.
    pub commands: u64,
    /// Cycles reported lost by the counter check.
    pub lost_cycles: u64,
    /// Frames dropped as malformed (§10), cyclic ones included.
    pub malformed: u64,
    /// Cyclic frames rejected by the end-to-end checks.
    pub e2e_errors: u64,
}

/// One simulated drive.
#[derive(Debug, Clone)]
pub struct SimDrive {
    node: NodeId,
    params: ParamStore,
    state: NodeState,
    fault: FaultCode,
    boot_done_us: Option<u64>,
    next_heartbeat_us: u64,
    seq: SequenceChecker,
    sync_counter: Option<u8>,
    /// The counter last accepted in each classic cycle frame 1.. (a second one in a cycle is a repeat).
    frame_counter: [Option<u8>; 16],
    consecutive_e2e: u32,
    last_command_us: u64,
    commanded_nm: f64,
    pending_nm: Option<f64>,
    limiting: bool,
    train: DriveTrain,
    sense: JointSense,
    stats: DriveStats,
    deferred: Option<u8>,
    /// [`SimDrive::layout`] of the current parameters (rebuilt when a parameter is written).
    layout: Result<Layout, Error>,
    /// `|torque_limit|` of the current parameters, N·m (likewise).
    torque_limit_nm: f64,
    /// The local damping loop (§3.4).
    local: LocalLoop,
    /// The feedforward of the last command taken, N·m: the commanded torque, or with local
    /// damping the law's own torque `τ_ff − d v_sent` (§6.3).
    feedforward_nm: f64,
    /// Likewise for a command waiting for the next SYNC.
    pending_feedforward_nm: Option<f64>,
    /// What the safe state's hold latched on entry: `(q_e, τ_ff)` (rad, N·m); `None` outside
    /// safe state and fault, or when the position read was not a number.
    latch: Option<(f64, f64)>,
}

/// A drive's local damping loop: `τ = τ_ff − d v̂`, `v̂` re-estimated at every tick and the torque
/// held between ticks (§3.4).
#[derive(Debug, Clone, Copy, Default)]
struct LocalLoop {
    /// `local_damping` is on.
    on: bool,
    /// Ticks per second.
    hz: u32,
    /// `damping_max`, N·m·s/rad.
    max: f64,
    /// The damping applied, N·m·s/rad.
    d: f64,
    /// A damping received with the torque, waiting for the next SYNC (`command_timing` 1).
    pending_d: Option<f64>,
    /// The torque of a classic cycle whose damping code comes in a later frame: (counter, N·m).
    partial: Option<(u8, f64)>,
    /// The velocity estimate at the last tick, rad/s.
    v_est: f64,
    /// The encoder's position at the last tick (encoder differencing).
    q_prev: Option<f64>,
    /// Ticks run (0: nobody runs the loop; the damping then uses the last sensed speed).
    ticks: u64,
    /// The rounding residual of the velocity in the last two replies, `(counter, v̂ − v_sent,
    /// v_sent)`: the command of cycle k answers the reply of cycle k − 1, and its damping acts on
    /// `v̂ − residual`, so that at that sample drive and law agree exactly (§3.4).
    residuals: [Option<(u8, f64, f64)>; 2],
    /// The residual of the command being applied, rad/s.
    residual: f64,
    /// Likewise for a command waiting for the next SYNC.
    pending_residual: f64,
}

impl SimDrive {
    /// A drive that powers on at time `now_us`, with `params` written over the defaults (as if
    /// stored in its non-volatile memory: e.g. `joint_count`, `bus_mode`, `torque_lsb_exp`).
    pub fn new(node: NodeId, now_us: u64, options: DriveOptions, params: &[(ParamId, ParamValue)]) -> Self {
        let mut d = Self {
            node,
            params: ParamStore::default(),
            state: NodeState::Boot,
            fault: FaultCode::None,
            boot_done_us: None,
            next_heartbeat_us: 0,
            seq: SequenceChecker::new_u8(1),
            sync_counter: None,
            frame_counter: [None; 16],
            consecutive_e2e: 0,
            last_command_us: now_us,
            commanded_nm: 0.0,
            pending_nm: None,
            limiting: false,
            train: DriveTrain::new(options, options.seed ^ (u64::from(node.get()) << 32), now_us),
            sense: JointSense::default(),
            stats: DriveStats::default(),
            deferred: None,
            layout: Err(Error::BadLayout),
            torque_limit_nm: 0.0,
            local: LocalLoop::default(),
            feedforward_nm: 0.0,
            pending_feedforward_nm: None,
            latch: None,
        };
        d.power_on(now_us, params);
        d
    }

    fn power_on(&mut self, now_us: u64, params: &[(ParamId, ParamValue)]) {
        self.params = ParamStore::default();
        self.params.set_internal(ParamId::NodeIdParam, ParamValue::U32(u32::from(self.node.get())));
        // What the drive's integrator stored: its loop rate and damping limit.
        let o = self.train.options;
        if o.local_loop_hz > 0 {
            self.params.set_internal(ParamId::LocalLoopHz, ParamValue::U32(o.local_loop_hz));
        }
        if o.damping_max_nm_s_rad > 0.0 {
            self.params.set_internal(ParamId::DampingMax, ParamValue::F32(o.damping_max_nm_s_rad as f32));
        }
        for (id, v) in params {
            self.params.set_internal(*id, *v);
        }
        self.local = LocalLoop::default();
        self.refresh_from_params();
        self.state = NodeState::Boot;
        self.fault = FaultCode::None;
        self.boot_done_us = Some(now_us + self.train.options.boot_us);
        self.seq.reset();
        self.frame_counter = [None; 16];
        self.sync_counter = None;
        self.consecutive_e2e = 0;
        self.commanded_nm = 0.0;
        self.pending_nm = None;
        self.feedforward_nm = 0.0;
        self.pending_feedforward_nm = None;
        self.latch = None;
    }

    /// Node id.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// Current state.
    pub fn state(&self) -> NodeState {
        self.state
    }

    /// Active fault.
    pub fn fault(&self) -> FaultCode {
        self.fault
    }

    /// Parameters.
    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// Counters.
    pub fn stats(&self) -> DriveStats {
        self.stats
    }

    /// The layout this drive expects, from its parameters (`joint_count`, `bus_mode`, own
    /// `torque_lsb_exp` for every slot: it only decodes its own).
    pub fn layout(&self) -> Result<Layout, Error> {
        self.layout
    }

    /// Rebuilds what is kept of the parameters (after power-on or a write).
    fn refresh_from_params(&mut self) {
        self.layout = self.layout_from_params();
        self.torque_limit_nm = self.f32_param(ParamId::TorqueLimit).abs();
        self.local.on = self.u32_param(ParamId::LocalDamping) == 1;
        self.local.hz = self.u32_param(ParamId::LocalLoopHz).max(1);
        self.local.max = self.f32_param(ParamId::DampingMax).abs();
    }

    /// The local loop's rate, Hz, when `local_damping` is on (`None` otherwise).
    pub fn local_loop_hz(&self) -> Option<u32> {
        self.local.on.then_some(self.local.hz)
    }

    /// The damping the drive's own loop applies, N·m·s/rad.
    pub fn damping_nm_s_rad(&self) -> f64 {
        if self.local.on {
            self.local.d
        } else {
            0.0
        }
    }

    /// The velocity the local loop damps: its estimate at the last tick, or (no tick run) the last
    /// sensed speed.
    fn damped_velocity(&self, qd: f64) -> f64 {
        if self.local.ticks > 0 {
            self.local.v_est
        } else {
            qd
        }
    }

    /// One tick of the local loop at `now_us`, `dt_s` after the last: the torque lag advances to
    /// now, and the velocity estimate is taken from `sense` (the speed itself with exact sensing;
    /// with encoder counts the difference of the encoder's positions over the tick), through the
    /// first-order filter when the drive has one. The torque `τ_ff − d v̂` then holds until the
    /// next tick.
    pub fn local_tick(&mut self, now_us: u64, sense: JointSense, dt_s: f64) {
        self.lag_now(now_us);
        self.sense = sense;
        let o = self.train.options;
        let raw = if o.encoder_counts_per_rev > 0 && dt_s > 0.0 {
            let q = self.train.encoder_position(sense.q_rad);
            let v = self.local.q_prev.map_or(0.0, |p| (q - p) / dt_s);
            self.local.q_prev = Some(q);
            v
        } else {
            sense.qd_rad_s
        };
        let v = if o.velocity_filter_hz > 0.0 && self.local.ticks > 0 {
            let a = 1.0 - (-core::f64::consts::TAU * o.velocity_filter_hz * dt_s).exp();
            self.local.v_est + a * (raw - self.local.v_est)
        } else {
            raw
        };
        self.local.v_est = if v.is_finite() { v } else { 0.0 };
        self.local.ticks += 1;
    }

    fn layout_from_params(&self) -> Result<Layout, Error> {
        let n = match self.params.get(ParamId::JointCount) {
            ParamValue::U32(n) => n as usize,
            _ => 7,
        };
        let kind = match self.params.get(ParamId::BusMode) {
            ParamValue::U32(v) => BusKind::from_param(v).unwrap_or(BusKind::Classic),
            _ => BusKind::Classic,
        };
        let exp = match self.params.get(ParamId::TorqueLsbExp) {
            ParamValue::I32(e) => e as i8,
            _ => -8,
        };
        let layout = Layout::uniform(kind, n, exp)?;
        if self.u32_param(ParamId::LocalDamping) == 1 {
            let e = match self.params.get(ParamId::DampingLsbExp) {
                ParamValue::I32(e) => e as i8,
                _ => armbus_protocol::layout::DEFAULT_DAMPING_LSB_EXP,
            };
            let exps = [e; armbus_protocol::id::MAX_NODES];
            layout.with_local_damping(exps.get(..n).unwrap_or(&[]))
        } else {
            Ok(layout)
        }
    }

    fn f32_param(&self, id: ParamId) -> f64 {
        self.params.get(id).as_f64()
    }

    fn u32_param(&self, id: ParamId) -> u32 {
        match self.params.get(id) {
            ParamValue::U32(v) => v,
            other => other.as_f64() as u32,
        }
    }

    fn period_us(&self) -> u64 {
        u64::from(self.u32_param(ParamId::ControlPeriodUs).max(1))
    }

    fn count_malformed(&mut self, cyclic: bool) {
        self.stats.malformed += 1;
        let m = self.u32_param(ParamId::MalformedCount).saturating_add(1);
        self.params.set_internal(ParamId::MalformedCount, ParamValue::U32(m));
        if cyclic {
            self.count_e2e();
        }
    }

    fn count_e2e(&mut self) {
        self.stats.e2e_errors += 1;
        let e = self.u32_param(ParamId::E2eErrorCount).saturating_add(1);
        self.params.set_internal(ParamId::E2eErrorCount, ParamValue::U32(e));
    }

    fn emit(&self, msg: &Message, out: &mut Vec<RawFrame>) {
        if let Ok(layout) = self.layout() {
            if let Ok(f) = msg.to_raw(&layout) {
                out.push(f);
            }
        }
    }

    fn enter_fault(&mut self, code: FaultCode, detail: u16, out: &mut Vec<RawFrame>) {
        if self.state == NodeState::Boot {
            return;
        }
        let next = code.resulting_state(self.state);
        if next != self.state && self.state == NodeState::Operational {
            self.seq.reset();
            self.frame_counter = [None; 16];
        }
        self.latch_on_entry(next);
        self.state = next;
        self.fault = code;
        self.params.set_internal(ParamId::ActiveFault, ParamValue::U32(code as u32));
        self.pending_nm = None;
        self.pending_feedforward_nm = None;
        self.emit(&Message::Fault(self.node, FaultRepr { code, state: self.state, detail }), out);
    }

    /// The drive detects an internal fault (e.g. over-temperature): it enters the fault's state
    /// and sends the fault frame, once (a fault already active is not re-sent).
    pub fn detect_fault(&mut self, code: FaultCode, out: &mut Vec<RawFrame>) {
        if self.fault != code && self.state != NodeState::Fault {
            self.enter_fault(code, 0, out);
        }
    }

    /// Entering safe state or fault from a state without safe behaviour: the hold latches the
    /// joint's position and the last command's feedforward (§6.3); leaving them drops the latch.
    fn latch_on_entry(&mut self, next: NodeState) {
        if !next.applies_safe_behaviour() {
            self.latch = None;
        } else if !self.state.applies_safe_behaviour() {
            let q = self.sense.q_rad;
            let ff = if self.state == NodeState::Operational { self.feedforward_nm } else { 0.0 };
            self.latch = q.is_finite().then_some((q, ff));
        }
    }

    /// Where the hold keeps the joint, rad, while a position is latched (the standstill
    /// window's centre).
    pub fn latched_position_rad(&self) -> Option<f64> {
        self.latch.map(|(q, _)| q)
    }

    fn set_state(&mut self, s: NodeState) {
        self.latch_on_entry(s);
        if self.state == NodeState::Operational && s != NodeState::Operational {
            self.seq.reset();
            self.frame_counter = [None; 16];
            self.pending_nm = None;
            self.pending_feedforward_nm = None;
        }
        if s == NodeState::Operational && self.state != NodeState::Operational {
            self.seq.reset();
            self.frame_counter = [None; 16];
            self.consecutive_e2e = 0;
            self.commanded_nm = 0.0;
            self.pending_nm = None;
            self.feedforward_nm = 0.0;
            self.pending_feedforward_nm = None;
            self.local.d = 0.0;
            self.local.pending_d = None;
            self.local.partial = None;
        }
        if s == NodeState::PreOperational {
            self.fault = FaultCode::None;
            self.params.set_internal(ParamId::ActiveFault, ParamValue::U32(0));
        }
        self.state = s;
    }

    /// Advances the timers to `now_us` with the joint measured at `sense`: boot, heartbeat,
    /// watchdog, position and velocity limits, the torque lag.
    pub fn poll(&mut self, now_us: u64, sense: JointSense, out: &mut Vec<RawFrame>) {
        self.update_torque(now_us);
        self.sense = sense;
        if let Some(t) = self.boot_done_us {
            if now_us >= t {
                self.boot_done_us = None;
                self.emit(
                    &Message::Heartbeat(self.node, HeartbeatRepr { state: NodeState::Boot, fault: FaultCode::None }),
                    out,
                );
                self.state = NodeState::PreOperational;
                self.next_heartbeat_us = now_us + 1000 * u64::from(self.u32_param(ParamId::HeartbeatPeriodMs));
            }
            return;
        }
        let hb_ms = self.u32_param(ParamId::HeartbeatPeriodMs);
        if hb_ms > 0 && now_us >= self.next_heartbeat_us {
            self.emit(&Message::Heartbeat(self.node, HeartbeatRepr { state: self.state, fault: self.fault }), out);
            self.next_heartbeat_us = now_us + 1000 * u64::from(hb_ms);
        }
        if self.state == NodeState::Operational {
            let limit = u64::from(self.u32_param(ParamId::WatchdogCycles)) * self.period_us();
            let elapsed = now_us.saturating_sub(self.last_command_us);
            if elapsed >= limit {
                let periods = (elapsed / self.period_us()).min(u64::from(u16::MAX)) as u16;
                self.enter_fault(FaultCode::Watchdog, periods, out);
            }
        }
        if !(sense.q_rad.is_finite() && sense.qd_rad_s.is_finite()) {
            // The drive's own sensor check: no number, no position.
            if self.state != NodeState::Fault {
                self.enter_fault(FaultCode::Encoder, 0, out);
            }
        } else if self.state != NodeState::Fault {
            let (lo, hi) = (self.f32_param(ParamId::PositionMin), self.f32_param(ParamId::PositionMax));
            if sense.q_rad < lo || sense.q_rad > hi {
                self.enter_fault(FaultCode::PositionLimit, 0, out);
            } else if sense.qd_rad_s.abs() > self.f32_param(ParamId::VelocityLimit) {
                self.enter_fault(FaultCode::VelocityLimit, 0, out);
            }
        }
        self.monitor_standstill(sense.q_rad, out);
    }

    /// Standstill monitoring (§6.3): in safe state and fault (not `encoder`, not `standstill`),
    /// a joint further than `standstill_window` from the latched position puts the drive in
    /// fault `standstill`, torque off.
    fn monitor_standstill(&mut self, q: f64, out: &mut Vec<RawFrame>) {
        let window = self.f32_param(ParamId::StandstillWindow);
        let watched = self.state.applies_safe_behaviour()
            && !matches!(self.fault, FaultCode::Standstill | FaultCode::Encoder)
            && window > 0.0;
        let Some(q_e) = self.latched_position_rad().filter(|_| watched) else { return };
        let away = (q - q_e).abs();
        if away > window {
            let mrad = (away * 1e3).min(f64::from(u16::MAX)) as u16;
            self.enter_fault(FaultCode::Standstill, mrad, out);
        }
    }

    fn update_torque(&mut self, now_us: u64) {
        if self.local.on && self.local.ticks > 0 {
            // The local loop's ticks move the torque (held between them, §3.4).
            return;
        }
        self.lag_now(now_us);
    }

    fn lag_now(&mut self, now_us: u64) {
        let target = self.target_torque();
        self.train.lag_to(now_us, target);
    }

    fn target_torque(&self) -> f64 {
        self.target_torque_at(self.sense.qd_rad_s)
    }

    /// The torque target at joint speed `qd`: the command in operational, the safe behaviour's
    /// damping in safe state and fault.
    fn target_torque_at(&self, qd: f64) -> f64 {
        let lim = self.torque_limit_nm;
        match self.state {
            NodeState::Operational if self.local.on => {
                (self.commanded_nm - self.local.d * (self.damped_velocity(qd) - self.local.residual)).clamp(-lim, lim)
            }
            NodeState::Operational => self.commanded_nm.clamp(-lim, lim),
            NodeState::SafeState | NodeState::Fault => self.safe_torque_at(qd),
            NodeState::Boot | NodeState::PreOperational => 0.0,
        }
    }

    /// The safe behaviour (§6.3) at joint speed `qd` (the position is the last sensed): zero
    /// torque, damping, or with `safe_stiffness` > 0 the hold `τ_ff + k (q_e − q) − d q̇`; zero
    /// torque after a standstill fault.
    fn safe_torque_at(&self, qd: f64) -> f64 {
        let lim = self.torque_limit_nm;
        if self.fault == FaultCode::Standstill {
            return 0.0;
        }
        if SafeMode::from_raw(self.u32_param(ParamId::SafeMode)) != Some(SafeMode::Damping) {
            return 0.0;
        }
        let d = self.f32_param(ParamId::SafeDamping);
        let k = self.f32_param(ParamId::SafeStiffness);
        match self.latch.filter(|_| k > 0.0 && self.fault != FaultCode::Encoder) {
            Some((q_e, ff)) => (ff + k * (q_e - self.sense.q_rad) - d * qd).clamp(-lim, lim),
            None => (-d * qd).clamp(-lim, lim),
        }
    }

    /// The torque the drive applies now, N·m (in safe state it depends on the last sensed speed):
    /// the lagged command, saturated by the power stage, less the drive train's friction at the
    /// last sensed speed.
    pub fn torque_nm(&self) -> f64 {
        self.torque_at(self.sense.qd_rad_s)
    }

    /// The torque the drive applies while its joint turns at `qd`: what depends on the speed (the
    /// safe behaviour's damping, the drive train's friction) is a drive's own fast loop, far
    /// faster than the bus period, so the plant evaluates it at every integration stage; the
    /// command itself is held.
    pub fn torque_at(&self, qd: f64) -> f64 {
        self.train.output(|| self.target_torque_at(qd), qd)
    }

    /// The last torque command the drive accepted from the bus, N·m (decoded, before any limit).
    pub fn command_nm(&self) -> f64 {
        self.commanded_nm
    }

    /// Handles a frame received at `now_us` (the drive sees every frame on the bus).
    pub fn receive(&mut self, now_us: u64, frame: &RawFrame, out: &mut Vec<RawFrame>) {
        self.update_torque(now_us);
        if !self.accepts(frame) {
            return;
        }
        if self.boot_done_us.is_some() {
            // Boot: ignored; malformed frames are still counted.
            if self.layout().and_then(|l| Message::from_fd_frame(&l, frame)).is_err() {
                self.count_malformed(false);
            }
            return;
        }
        let Ok(layout) = self.layout() else { return };
        let id = if frame.is_extended() { u16::MAX } else { u16::try_from(frame.raw_id()).unwrap_or(u16::MAX) };
        let cyclic = (0x080..0x100).contains(&id);
        let msg = match Message::from_fd_frame(&layout, frame) {
            Ok(m) => m,
            Err(_) => {
                self.count_malformed(cyclic);
                self.on_e2e_error(cyclic, out);
                return;
            }
        };
        match msg {
            Message::Cycle { index, repr } => self.on_cycle(now_us, &layout, id, index, &repr, out),
            Message::EmergencyStop(_) if self.state != NodeState::Fault => {
                self.enter_fault(FaultCode::EmergencyStop, 0, out);
            }
            Message::NodeCommand(target, cmd) if target == Target::All || target == Target::Node(self.node) => {
                self.on_command(now_us, cmd);
            }
            Message::ParamRequest(node, req) if node == self.node => {
                let (status, value) = match req.op {
                    ParamOp::Read => self.params.read(req.index),
                    ParamOp::Write => {
                        let answer = self.params.write(req.index, req.value, self.state);
                        self.refresh_from_params();
                        answer
                    }
                };
                let resp = ParamResponseRepr { op: req.op, index: req.index, status, value };
                self.emit(&Message::ParamResponse(self.node, resp), out);
            }
            _ => {}
        }
    }

    /// The acceptance filter of a drive's CAN controller: frames that other drives send (state,
    /// fault, parameter response, heartbeat) and commands or parameter requests addressed to
    /// another node never reach the firmware. Everything else, unknown identifiers included,
    /// is received (and a malformed one counted).
    fn accepts(&self, frame: &RawFrame) -> bool {
        if frame.is_extended() {
            return true;
        }
        let Ok(id) = u16::try_from(frame.raw_id()) else { return true };
        match FrameId::from_raw(id) {
            Ok(FrameId::State(_) | FrameId::Fault(_) | FrameId::ParamResponse(_) | FrameId::Heartbeat(_)) => false,
            Ok(FrameId::NodeCommand(Target::Node(n)) | FrameId::ParamRequest(n)) => n == self.node,
            _ => true,
        }
    }

    fn on_e2e_error(&mut self, cyclic: bool, out: &mut Vec<RawFrame>) {
        if !cyclic || self.state != NodeState::Operational {
            return;
        }
        self.consecutive_e2e += 1;
        if self.consecutive_e2e >= self.u32_param(ParamId::E2eErrorLimit) {
            let n = self.consecutive_e2e.min(u32::from(u16::MAX)) as u16;
            self.enter_fault(FaultCode::EndToEnd, n, out);
        }
    }

    fn on_command(&mut self, now_us: u64, cmd: NodeCommand) {
        if cmd == NodeCommand::ResetNode {
            self.power_on(now_us, &[]);
            return;
        }
        if let Ok(next) = self.state.on_command(cmd) {
            if next == NodeState::Operational && self.state != NodeState::Operational {
                self.last_command_us = now_us;
            }
            self.set_state(next);
        }
    }

    fn on_cycle(
        &mut self,
        now_us: u64,
        layout: &Layout,
        id: u16,
        index: u8,
        repr: &armbus_protocol::wire::cycle::CycleRepr,
        out: &mut Vec<RawFrame>,
    ) {
        // End-to-end: the SYNC's counter in sequence; later frames of a classic cycle must carry it.
        // A rejected counter is a malformed cyclic frame (§10): both counters.
        if index == 0 {
            let mut checked = self.seq.check(id, repr.counter);
            if matches!(checked, Err(armbus_protocol::Error::Stale { .. })) && self.state != NodeState::Operational {
                // Outside operational no torque is applied: a counter behind the last is a master
                // that started again, taken as it is (§4); in operational it is an old frame.
                self.seq.reset();
                checked = self.seq.check(id, repr.counter);
            }
            match checked {
                Ok(fresh) => {
                    self.stats.lost_cycles += u64::from(fresh.lost);
                    if fresh.lost > 0 {
                        let n = self.u32_param(ParamId::LostCycles).saturating_add(u32::from(fresh.lost));
                        self.params.set_internal(ParamId::LostCycles, ParamValue::U32(n));
                    }
                    self.sync_counter = Some(repr.counter);
                }
                Err(_) => {
                    self.count_malformed(true);
                    self.on_e2e_error(true, out);
                    return;
                }
            }
        } else {
            // Frame k of this cycle: the SYNC's counter, and only once (§4).
            let last = self.frame_counter.get_mut(usize::from(index));
            let repeated = last.as_ref().is_some_and(|c| **c == Some(repr.counter));
            if self.sync_counter != Some(repr.counter) || repeated {
                self.count_malformed(true);
                self.on_e2e_error(true, out);
                return;
            }
            if let Some(c) = last {
                *c = Some(repr.counter);
            }
        }
        self.consecutive_e2e = 0;
        let timing_next_sync = self.u32_param(ParamId::CommandTiming) == 1;
        if index == 0 {
            // SYNC: a command held for the next SYNC takes effect now; latch and reply.
            if let Some(t) = self.pending_nm.take() {
                self.commanded_nm = t;
            }
            if let Some(ff) = self.pending_feedforward_nm.take() {
                self.feedforward_nm = ff;
            }
            if let Some(d) = self.local.pending_d.take() {
                self.local.d = d;
                self.local.residual = self.local.pending_residual;
            }
            if self.train.options.latch == Latch::EndOfPeriod {
                self.deferred = Some(repr.counter);
            } else {
                self.reply(layout, repr.counter, out);
            }
        }
        self.take_command(now_us, layout, index, repr, timing_next_sync);
    }

    /// With [`Latch::EndOfPeriod`]: samples `sense` now and sends the reply to the last SYNC.
    pub fn reply_deferred(&mut self, now_us: u64, sense: JointSense, out: &mut Vec<RawFrame>) {
        self.update_torque(now_us);
        self.sense = sense;
        if let (Some(c), Ok(layout)) = (self.deferred.take(), self.layout()) {
            self.reply(&layout, c, out);
        }
    }

    fn reply(&mut self, layout: &Layout, counter: u8, out: &mut Vec<RawFrame>) {
        {
            let torque_fixed = layout.measured_torque(self.node);
            let (q, mut qd) = self.train.measure(self.sense);
            let o = &self.train.options;
            if self.local.on && self.local.ticks > 0 && (o.encoder_counts_per_rev > 0 || o.velocity_filter_hz > 0.0) {
                // A drive that estimates its speed reports its estimate (what its loop damps).
                qd = self.local.v_est + (qd - self.sense.qd_rad_s);
            }
            let (st, sat) = match StateRepr::from_physical(
                counter,
                self.state,
                self.limiting,
                q,
                qd,
                self.torque_nm(),
                torque_fixed,
            ) {
                Ok(v) => v,
                Err(_) => return,
            };
            let mut st = st;
            st.limit |= sat.position || sat.velocity || sat.torque;
            if self.local.on {
                let sent: f64 = st.velocity_rad_s();
                let r = self.damped_velocity(self.sense.qd_rad_s) - sent;
                let r = if r.is_finite() { r } else { 0.0 };
                self.local.residuals = [Some((counter, r, sent)), self.local.residuals[0]];
            }
            self.emit(&Message::State(self.node, st), out);
            self.stats.replies += 1;
        }
    }

    fn take_command(
        &mut self,
        now_us: u64,
        layout: &Layout,
        index: u8,
        repr: &armbus_protocol::wire::cycle::CycleRepr,
        timing_next_sync: bool,
    ) {
        if self.state != NodeState::Operational {
            return;
        }
        // The torque, if this frame carries this drive's slot.
        let (frame_k, slot) = layout.cycle_slot(self.node);
        let torque = if usize::from(index) == frame_k {
            let Some(raw) = repr.torques().get(slot) else { return };
            Some(layout.command_torque(self.node).decode::<f64>(i32::from(*raw)))
        } else {
            None
        };
        if !layout.local_damping() {
            if let Some(t) = torque {
                self.apply_command(now_us, t, None, timing_next_sync);
            }
            return;
        }
        // With local damping the command is the torque and the damping code of one cycle; on
        // classic CAN the code may come in a later frame than the torque (§3.4).
        if let Some(t) = torque {
            self.local.partial = Some((repr.counter, t));
        }
        let Some((dk, dslot)) = layout.damping_slot(self.node) else { return };
        if usize::from(index) != dk {
            return;
        }
        let Some(code) = repr.dampings().get(dslot) else { return };
        let Some((counter, t)) = self.local.partial.take() else { return };
        if counter != repr.counter {
            return;
        }
        let d = layout.command_damping(self.node).map_or(0.0, |f| f.decode::<f64>(i32::from(*code)));
        if d > self.local.max {
            // Above what the drive's own loop takes: refused (§3.4), as a malformed frame; the
            // previous command stands until the watchdog.
            self.count_malformed(false);
            return;
        }
        // The reply this command answers: the one to the cycle before.
        let answered = repr.counter.wrapping_sub(1);
        let (residual, v_sent) = self
            .local
            .residuals
            .iter()
            .flatten()
            .find(|(c, ..)| *c == answered)
            .map_or((0.0, 0.0), |(_, r, v)| (*r, *v));
        self.apply_command(now_us, t, Some((d, residual, v_sent)), timing_next_sync);
    }

    /// Applies a command: the torque, and with local damping `(d, residual, v_sent)` (the
    /// velocity of the reply it answers, for the law's own torque `τ_ff − d v_sent`, §6.3).
    fn apply_command(&mut self, now_us: u64, torque: f64, damping: Option<(f64, f64, f64)>, timing_next_sync: bool) {
        let lim = self.torque_limit_nm;
        let d_now = damping.map_or(0.0, |(d, r, _)| d * (self.damped_velocity(self.sense.qd_rad_s) - r));
        let feedforward = damping.map_or(torque, |(d, _, v_sent)| torque - d * v_sent);
        self.limiting = (torque - d_now).abs() > lim;
        self.last_command_us = now_us;
        self.stats.commands += 1;
        if timing_next_sync {
            self.pending_nm = Some(torque);
            self.pending_feedforward_nm = Some(feedforward);
            self.local.pending_d = damping.map(|(d, ..)| d);
            self.local.pending_residual = damping.map_or(0.0, |(_, r, _)| r);
        } else {
            self.commanded_nm = torque;
            self.feedforward_nm = feedforward;
            if let Some((d, r, _)) = damping {
                self.local.d = d;
                self.local.residual = r;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armbus_protocol::params::ParamStatus;
    use armbus_protocol::wire::acyclic::{EmergencyStopRepr, StopReason};
    use armbus_protocol::wire::cycle::CycleRepr;
    use armbus_protocol::wire::param::ParamRequestRepr;

    const T: u64 = 1000;

    fn fd() -> Layout {
        Layout::r2(BusKind::Fd { brs: true })
    }

    fn node(n: u8) -> NodeId {
        NodeId::new(n).unwrap()
    }

    fn drive(n: u8, layout: &Layout) -> SimDrive {
        let exp = layout.torque_lsb_exp(node(n));
        SimDrive::new(
            node(n),
            0,
            DriveOptions { boot_us: 5000, ..Default::default() },
            &[
                (ParamId::BusMode, ParamValue::U32(layout.kind().param_value())),
                (ParamId::JointCount, ParamValue::U32(layout.joints() as u32)),
                (ParamId::TorqueLsbExp, ParamValue::I32(i32::from(exp))),
            ],
        )
    }

    /// The cycle frames of counter `c` with torques `tau` (N·m) for every joint.
    fn cycle(layout: &Layout, c: u8, tau: &[f64]) -> Vec<RawFrame> {
        let raw: Vec<i16> = layout
            .nodes()
            .zip(tau)
            .map(|(n, t)| layout.command_torque(n).encode(*t, "t").unwrap().raw as i16)
            .collect();
        (0..layout.cycle_frames())
            .map(|k| {
                let repr = CycleRepr::new(c, &raw[layout.frame_joints(k)]).unwrap();
                Message::Cycle { index: k as u8, repr }.to_raw(layout).unwrap()
            })
            .collect()
    }

    fn msgs(layout: &Layout, out: &[RawFrame]) -> Vec<Message> {
        out.iter().map(|f| Message::from_fd_frame(layout, f).unwrap()).collect()
    }

    fn boot(d: &mut SimDrive, layout: &Layout) -> u64 {
        let mut out = Vec::new();
        d.poll(1000, JointSense::default(), &mut out);
        assert!(out.is_empty(), "still booting");
        // In boot a SYNC is not answered.
        d.receive(1000, &cycle(layout, 0, &[0.0; 7])[0], &mut out);
        assert!(out.is_empty());
        d.poll(5000, JointSense::default(), &mut out);
        assert_eq!(
            msgs(layout, &out),
            [Message::Heartbeat(d.node(), HeartbeatRepr { state: NodeState::Boot, fault: FaultCode::None })]
        );
        assert_eq!(d.state(), NodeState::PreOperational);
        5000
    }

    fn command(d: &mut SimDrive, layout: &Layout, t: u64, cmd: NodeCommand) {
        let f = Message::NodeCommand(Target::All, cmd).to_raw(layout).unwrap();
        d.receive(t, &f, &mut Vec::new());
    }

    #[test]
    fn acceptance_filter_drops_other_drives_traffic_not_unknown_identifiers() {
        let l = fd();
        let mut d = drive(2, &l);
        let t = boot(&mut d, &l);
        let mut out = Vec::new();
        // Garbage under another drive's state, fault, response and heartbeat identifiers, and a
        // parameter request to another node: filtered, so neither answered nor counted.
        for id in [0x103u16, 0x183, 0x303, 0x703, 0x283] {
            let f = RawFrame::new_standard(id, &[0xAA; 3], true, true).unwrap();
            d.receive(t, &f, &mut out);
        }
        assert!(out.is_empty());
        assert_eq!(d.stats().malformed, 0);
        // An identifier no node uses reaches the firmware and is counted as malformed (§10).
        let f = RawFrame::new_standard(0x602, &[0xAA; 3], true, true).unwrap();
        d.receive(t, &f, &mut out);
        assert_eq!(d.stats().malformed, 1);
        // A request to this node gets its answer.
        let req = ParamRequestRepr { op: ParamOp::Read, index: 1, value: 0 };
        d.receive(t, &Message::ParamRequest(node(2), req).to_raw(&l).unwrap(), &mut out);
        assert!(matches!(msgs(&l, &out)[..], [Message::ParamResponse(n, _)] if n == node(2)));
    }

    #[test]
    fn boot_sync_reply_enable_and_torque() {
        let l = fd();
        let mut d = drive(3, &l);
        let mut t = boot(&mut d, &l);
        let mut out = Vec::new();
        let sense = JointSense { q_rad: 0.25, qd_rad_s: -0.5 };
        d.poll(t, sense, &mut out);
        // Pre-operational: reply, torque ignored.
        d.receive(t, &cycle(&l, 10, &[1.0; 7])[0], &mut out);
        let m = msgs(&l, &out);
        let Message::State(n, st) = m[0] else { panic!("{m:?}") };
        assert_eq!((n, st.counter, st.state), (node(3), 10, NodeState::PreOperational));
        assert_eq!(st.position_rad::<f64>(), 0.25);
        assert_eq!(st.velocity_rad_s::<f64>(), -0.5);
        assert_eq!(d.torque_nm(), 0.0);
        // Enable: the command is applied on receipt.
        command(&mut d, &l, t, NodeCommand::Enable);
        assert_eq!(d.state(), NodeState::Operational);
        for c in 11..20u8 {
            t += T;
            out.clear();
            d.poll(t, sense, &mut out);
            d.receive(t, &cycle(&l, c, &[0.5, 0.0, 2.5, 0.0, 0.0, 0.0, 0.0])[0], &mut out);
            assert_eq!(d.torque_nm(), 2.5);
            let Message::State(_, st) = msgs(&l, &out)[0] else { panic!() };
            assert_eq!((st.counter, st.state), (c, NodeState::Operational));
        }
        assert_eq!(d.stats().commands, 9);
        // Disable: back to zero torque.
        command(&mut d, &l, t, NodeCommand::Disable);
        assert_eq!((d.state(), d.torque_nm()), (NodeState::PreOperational, 0.0));
    }

    #[test]
    fn watchdog_puts_the_drive_in_safe_state_with_damping() {
        let l = fd();
        let mut d = drive(1, &l);
        let mut t = boot(&mut d, &l);
        command(&mut d, &l, t, NodeCommand::Enable);
        let sense = JointSense { q_rad: 0.0, qd_rad_s: 2.0 };
        let mut out = Vec::new();
        d.receive(t, &cycle(&l, 0, &[3.0; 7])[0], &mut out);
        assert_eq!(d.torque_nm(), 3.0);
        // The controller stops: after watchdog_cycles (3) periods, safe state.
        for _ in 0..2 {
            t += T;
            d.poll(t, sense, &mut out);
            assert_eq!(d.state(), NodeState::Operational);
        }
        out.clear();
        t += T;
        d.poll(t, sense, &mut out);
        assert_eq!(d.state(), NodeState::SafeState);
        assert!(msgs(&l, &out).contains(&Message::Fault(
            node(1),
            FaultRepr { code: FaultCode::Watchdog, state: NodeState::SafeState, detail: 3 }
        )));
        // Safe behaviour: damping 1 N·m·s/rad.
        assert_eq!(d.torque_nm(), -2.0);
        // Torque commands are ignored now, SYNC still answered; enable is refused.
        out.clear();
        d.receive(t, &cycle(&l, 1, &[3.0; 7])[0], &mut out);
        assert_eq!(d.torque_nm(), -2.0);
        assert_eq!(out.len(), 1);
        command(&mut d, &l, t, NodeCommand::Enable);
        assert_eq!(d.state(), NodeState::SafeState);
        command(&mut d, &l, t, NodeCommand::ResetFault);
        assert_eq!((d.state(), d.fault()), (NodeState::PreOperational, FaultCode::None));
    }

    /// Writes parameter `id` = `v` as the master would, and checks the answer.
    fn write(d: &mut SimDrive, l: &Layout, t: u64, id: ParamId, v: ParamValue) {
        let req = ParamRequestRepr { op: ParamOp::Write, index: id as u8, value: v.to_bits() };
        let mut out = Vec::new();
        d.receive(t, &Message::ParamRequest(d.node(), req).to_raw(l).unwrap(), &mut out);
        match msgs(l, &out).as_slice() {
            [Message::ParamResponse(_, r)] => assert_eq!(r.status, ParamStatus::Ok, "{id:?}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_safe_state_holds_the_latched_position_with_the_last_feedforward() {
        let l = fd();
        let mut d = drive(1, &l);
        let mut t = boot(&mut d, &l);
        write(&mut d, &l, t, ParamId::SafeStiffness, ParamValue::F32(100.0));
        write(&mut d, &l, t, ParamId::SafeDamping, ParamValue::F32(4.0));
        write(&mut d, &l, t, ParamId::StandstillWindow, ParamValue::F32(0.05));
        command(&mut d, &l, t, NodeCommand::Enable);
        let mut out = Vec::new();
        let at = |q_rad: f64, qd_rad_s: f64| JointSense { q_rad, qd_rad_s };
        d.poll(t, at(0.5, 0.0), &mut out);
        d.receive(t, &cycle(&l, 0, &[3.0; 7])[0], &mut out);
        for _ in 0..3 {
            t += T;
            d.poll(t, at(0.5, 0.0), &mut out);
        }
        assert_eq!((d.state(), d.latched_position_rad()), (NodeState::SafeState, Some(0.5)));
        // At the latched position the hold gives the last command's torque (what held the joint).
        assert_eq!(d.torque_nm(), 3.0);
        // Displaced by 0.01 rad and moving: the stiffness pulls back, the damping resists.
        d.poll(t + T, at(0.51, 0.5), &mut out);
        assert!((d.torque_nm() - (3.0 - 100.0 * 0.01 - 4.0 * 0.5)).abs() < 1e-9, "{}", d.torque_nm());
        // go_safe and an emergency stop keep the latch.
        command(&mut d, &l, t + T, NodeCommand::GoSafe);
        assert_eq!(d.latched_position_rad(), Some(0.5));
        // Out of the standstill window: fault standstill, torque off, until reset_fault.
        out.clear();
        d.poll(t + 2 * T, at(0.5 - 0.06, 0.0), &mut out);
        assert_eq!((d.state(), d.fault()), (NodeState::Fault, FaultCode::Standstill));
        assert!(msgs(&l, &out).contains(&Message::Fault(
            node(1),
            FaultRepr { code: FaultCode::Standstill, state: NodeState::Fault, detail: 60 }
        )));
        assert_eq!(d.torque_nm(), 0.0);
        command(&mut d, &l, t + 2 * T, NodeCommand::ResetFault);
        assert_eq!((d.state(), d.latched_position_rad(), d.torque_nm()), (NodeState::PreOperational, None, 0.0));
    }

    #[test]
    fn without_stiffness_the_safe_state_damps_only_and_with_a_window_still_watches() {
        let l = fd();
        let mut d = drive(1, &l);
        let mut t = boot(&mut d, &l);
        write(&mut d, &l, t, ParamId::StandstillWindow, ParamValue::F32(0.05));
        command(&mut d, &l, t, NodeCommand::Enable);
        let mut out = Vec::new();
        d.receive(t, &cycle(&l, 0, &[3.0; 7])[0], &mut out);
        command(&mut d, &l, t, NodeCommand::GoSafe);
        t += T;
        d.poll(t, JointSense { q_rad: 0.04, qd_rad_s: 2.0 }, &mut out);
        // Today's damping, no feedforward.
        assert_eq!((d.state(), d.torque_nm()), (NodeState::SafeState, -2.0));
        d.poll(t + T, JointSense { q_rad: 0.06, qd_rad_s: 2.0 }, &mut out);
        assert_eq!((d.state(), d.fault(), d.torque_nm()), (NodeState::Fault, FaultCode::Standstill, 0.0));
    }

    #[test]
    fn malformed_and_stale_frames_are_counted_and_never_acted_on() {
        let l = fd();
        let mut d = drive(2, &l);
        let t = boot(&mut d, &l);
        command(&mut d, &l, t, NodeCommand::Enable);
        let mut out = Vec::new();
        d.receive(t, &cycle(&l, 5, &[1.0; 7])[0], &mut out);
        assert_eq!(d.torque_nm(), 1.0);
        // Bad CRC.
        let good = cycle(&l, 6, &[4.0; 7]).remove(0);
        let mut bytes = good.payload().to_vec();
        bytes[0] ^= 0x55;
        let bad = RawFrame::new_standard(0x080, &bytes, true, true).unwrap();
        out.clear();
        d.receive(t, &bad, &mut out);
        assert!(out.is_empty());
        assert_eq!(d.torque_nm(), 1.0);
        // Repeated counter: rejected.
        d.receive(t, &cycle(&l, 5, &[4.0; 7])[0], &mut out);
        assert!(out.is_empty());
        assert_eq!(d.torque_nm(), 1.0);
        // Classic frame on the FD bus, wrong length, unknown id.
        d.receive(t, &RawFrame::new_standard(0x080, &bytes[..8], false, false).unwrap(), &mut out);
        d.receive(t, &RawFrame::new_standard(0x555, &[1, 2], false, false).unwrap(), &mut out);
        // Every one counted (§10: the repeated counter too).
        assert_eq!(d.params().get(ParamId::MalformedCount), ParamValue::U32(4));
        // Three consecutive rejected cycle frames: safe state, fault end_to_end.
        assert_eq!(d.state(), NodeState::SafeState, "bad CRC, repeat, wrong format = 3 e2e errors");
        assert_eq!(d.fault(), FaultCode::EndToEnd);
        assert_eq!(d.params().get(ParamId::E2eErrorCount), ParamValue::U32(3));
    }

    #[test]
    fn a_second_classic_frame_of_a_cycle_is_a_repeat() {
        let l = Layout::r2(BusKind::Classic);
        let mut d = drive(5, &l);
        let t = boot(&mut d, &l);
        command(&mut d, &l, t, NodeCommand::Enable);
        let mut out = Vec::new();
        let frames = cycle(&l, 9, &[1.0; 7]);
        for f in &frames {
            d.receive(t, f, &mut out);
        }
        assert_eq!(d.torque_nm(), 1.0);
        // Frame 1 (J4–J6) again, same counter, another torque: rejected, counted, not applied.
        let again = cycle(&l, 9, &[3.0; 7]).remove(1);
        d.receive(t, &again, &mut out);
        assert_eq!(d.torque_nm(), 1.0);
        assert_eq!(d.params().get(ParamId::E2eErrorCount), ParamValue::U32(1));
        // The next cycle is taken as usual.
        for f in &cycle(&l, 10, &[2.0; 7]) {
            d.receive(t, f, &mut out);
        }
        assert_eq!(d.torque_nm(), 2.0);
        assert_eq!(d.state(), NodeState::Operational);
    }

    #[test]
    fn parameters_emergency_stop_and_classic_layout() {
        let l = Layout::r2(BusKind::Classic);
        let mut d = drive(5, &l);
        let t = boot(&mut d, &l);
        let req = |op, index, value| {
            Message::ParamRequest(node(5), ParamRequestRepr { op, index, value }).to_raw(&l).unwrap()
        };
        let mut out = Vec::new();
        d.receive(t, &req(ParamOp::Write, 0x01, 25.0f32.to_bits()), &mut out);
        d.receive(t, &req(ParamOp::Read, 0x01, 0), &mut out);
        d.receive(t, &req(ParamOp::Write, 0x10, 7), &mut out);
        d.receive(t, &req(ParamOp::Read, 0x7F, 0), &mut out);
        let got: Vec<(ParamStatus, u32)> = msgs(&l, &out)
            .into_iter()
            .map(|m| match m {
                Message::ParamResponse(_, r) => (r.status, r.value),
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(
            got,
            [
                (ParamStatus::Ok, 25.0f32.to_bits()),
                (ParamStatus::Ok, 25.0f32.to_bits()),
                (ParamStatus::ReadOnly, armbus_protocol::params::PROTOCOL_VERSION),
                (ParamStatus::UnknownParam, 0)
            ]
        );
        // A request for another drive is not answered.
        out.clear();
        d.receive(
            t,
            &Message::ParamRequest(node(4), ParamRequestRepr { op: ParamOp::Read, index: 1, value: 0 })
                .to_raw(&l)
                .unwrap(),
            &mut out,
        );
        assert!(out.is_empty());
        // Pre-op parameters are refused in operational.
        command(&mut d, &l, t, NodeCommand::Enable);
        d.receive(t, &req(ParamOp::Write, 0x03, 5), &mut out);
        let Message::ParamResponse(_, r) = msgs(&l, &out)[0] else { panic!() };
        assert_eq!(r.status, ParamStatus::WrongState);
        // Classic: joint 5 sits in frame 1, slot 1; applied on receipt of that frame.
        out.clear();
        let frames = cycle(&l, 1, &[0.0, 0.0, 0.0, 0.0, 7.5, 0.0, 0.0]);
        assert_eq!(frames.len(), 3);
        d.receive(t, &frames[0], &mut out);
        assert_eq!(d.torque_nm(), 0.0);
        d.receive(t, &frames[1], &mut out);
        assert_eq!(d.torque_nm(), 7.5);
        // Emergency stop: safe state at once, fault frame.
        out.clear();
        let stop =
            Message::EmergencyStop(EmergencyStopRepr { reason: StopReason::Operator, source: 0 }).to_raw(&l).unwrap();
        d.receive(t, &stop, &mut out);
        assert_eq!(d.state(), NodeState::SafeState);
        assert!(matches!(msgs(&l, &out)[0], Message::Fault(_, FaultRepr { code: FaultCode::EmergencyStop, .. })));
    }

    #[test]
    fn command_at_next_sync_and_torque_limit() {
        let l = fd();
        let mut d = SimDrive::new(
            node(1),
            0,
            DriveOptions::default(),
            &[
                (ParamId::BusMode, ParamValue::U32(2)),
                (ParamId::CommandTiming, ParamValue::U32(1)),
                (ParamId::TorqueLimit, ParamValue::F32(2.0)),
            ],
        );
        let mut out = Vec::new();
        d.poll(0, JointSense::default(), &mut out);
        command(&mut d, &l, 0, NodeCommand::Enable);
        d.receive(0, &cycle(&l, 0, &[1.5; 7])[0], &mut out);
        assert_eq!(d.torque_nm(), 0.0, "held until the next SYNC");
        d.receive(T, &cycle(&l, 1, &[5.0; 7])[0], &mut out);
        assert_eq!(d.torque_nm(), 1.5);
        d.receive(2 * T, &cycle(&l, 2, &[0.0; 7])[0], &mut out);
        assert_eq!(d.torque_nm(), 2.0, "5 N·m clamped to the 2 N·m limit");
    }

    #[test]
    fn garbage_never_panics() {
        let l = fd();
        let mut d = drive(1, &l);
        let mut out = Vec::new();
        let mut x: u64 = 20261213;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for k in 0..200_000u64 {
            let len = [0usize, 1, 2, 4, 8, 12, 16, 64][(next() % 8) as usize];
            let bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            let id = (next() % 0x800) as u16;
            let fd = next() % 2 == 0;
            if let Some(f) = RawFrame::new_standard(id, &bytes, fd, fd) {
                d.receive(k * 10, &f, &mut out);
            }
            d.poll(k * 10, JointSense { q_rad: 0.1, qd_rad_s: 0.0 }, &mut out);
            assert!(d.torque_nm().is_finite());
            out.clear();
        }
        assert!(d.stats().malformed > 100_000);
    }

    #[test]
    fn noise_is_seeded_friction_opposes_motion_saturation_clamps_and_nan_is_an_encoder_fault() {
        let layout = fd();
        let noisy = |seed| {
            let mut d = SimDrive::new(
                node(2),
                0,
                DriveOptions { noise_position_rad: 1e-3, noise_velocity_rad_s: 1e-2, seed, ..Default::default() },
                &[
                    (ParamId::BusMode, ParamValue::U32(layout.kind().param_value())),
                    (ParamId::JointCount, ParamValue::U32(7)),
                    (ParamId::TorqueLsbExp, ParamValue::I32(i32::from(layout.torque_lsb_exp(node(2))))),
                ],
            );
            let mut out = Vec::new();
            d.poll(0, JointSense { q_rad: 0.5, qd_rad_s: 0.0 }, &mut out);
            let mut qs = Vec::new();
            for c in 0..50u8 {
                let mut out = Vec::new();
                d.receive(u64::from(c) * 1000, &cycle(&layout, c, &[0.0; 7])[0], &mut out);
                for m in msgs(&layout, &out) {
                    if let Message::State(_, st) = m {
                        qs.push(st.position_rad::<f64>());
                    }
                }
            }
            qs
        };
        let (a, b, c) = (noisy(1), noisy(1), noisy(2));
        assert_eq!(a.len(), 50);
        assert_eq!(a, b, "same seed, same noise");
        assert_ne!(a, c, "another seed, other noise");
        let mean = a.iter().sum::<f64>() / 50.0;
        let sd = (a.iter().map(|q| (q - mean).powi(2)).sum::<f64>() / 49.0).sqrt();
        assert!((mean - 0.5).abs() < 1e-3 && (sd - 1e-3).abs() < 5e-4, "mean {mean}, sd {sd}");

        let mut f = drive(1, &layout);
        f.train.options.viscous_nm_s_rad = 2.0;
        f.train.options.coulomb_nm = 0.5;
        f.train.options.torque_saturation_nm = 3.0;
        // Pre-operational: no command, so the torque is friction alone, against the motion.
        assert!((f.torque_at(1.0) - (-2.0 - 0.5)).abs() < 1e-6);
        assert!(f.torque_at(-1.0) > 2.4);
        assert_eq!(f.torque_at(0.0), 0.0);
        assert_eq!(f.torque_at(f64::NAN), 0.0, "never a non-finite torque");
        f.commanded_nm = 10.0;
        f.state = NodeState::Operational;
        assert!((f.torque_at(0.0) - 3.0).abs() < 1e-9, "the power stage saturates at 3 N·m");

        let mut g = drive(3, &layout);
        let t = boot(&mut g, &layout);
        let mut out = Vec::new();
        g.poll(t + 1000, JointSense { q_rad: f64::NAN, qd_rad_s: 0.0 }, &mut out);
        assert_eq!(g.state(), NodeState::Fault);
        assert_eq!(g.fault(), FaultCode::Encoder);
    }
}
