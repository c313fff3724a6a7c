//! The test doubles of the native profile's conformance suite, and the simulated drive it serves.
//!
//! * [`serve_drive`]: one simulated drive on a transport in real time (`armbus conformance --serve`),
//!   conforming with [`Quirk::None`] or broken by a [`Quirk`]: each quirk must fail exactly its
//!   matching drive check.
//! * [`MasterQuirk`]: the firmware master broken one rule at a time (a setting, or a
//!   [`QuirkFrames`] filter on its frames); it reaches the master through the
//!   [`MasterTamper`] hook of [`crate::rig::twoproc::control`], so that the production path of
//!   `armbus control` does not depend on this module (the command line applies `--quirk`).
//!
//! Nothing on a production path imports this module.

use std::sync::Arc;
use std::time::Duration;

use armbus_firmware::runtime::RuntimeConfig;
use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::params::{ParamId, ParamStatus};
use armbus_protocol::wire::acyclic::HeartbeatRepr;
use armbus_protocol::wire::cycle::{damping_field, CycleRepr};
use armbus_protocol::wire::param::ParamOp;
use armbus_protocol::wire::state::StateRepr;
use armbus_protocol::{BusKind, Layout, Message, NodeId, RawFrame, Target};

use super::master::cycle_index;
use crate::bus::transport::{Transport, TransportError};
use crate::conformance::{serve, Double, ServedDrive, Step, VirtualBus};
use crate::profiles::native::drive::SimDrive;
use crate::rig::twoproc::{FrameTamper, MasterTamper};
use crate::sim::drive::{DriveOptions, JointSense};

/// A deliberately broken drive behaviour (for testing the suite).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Quirk {
    /// Conforming.
    None,
    /// Sends no boot heartbeat.
    NoBootHeartbeat,
    /// Goes from safe state straight to operational on `enable` (a stop followed by torque).
    EnablesFromSafeState,
    /// Leaves every seventh SYNC unanswered.
    SkipsReplies,
    /// Its watchdog never fires.
    NoWatchdog,
    /// Repairs a bad CRC before acting on the frame (acts on corrupt frames).
    AcceptsBadCrc,
    /// Reports refused parameter writes as accepted.
    AcceptsRefusedWrites,
    /// Ignores the emergency stop.
    IgnoresEstop,
    /// Takes any damping: answers a `damping_max` write as done but keeps no limit (§3.4).
    IgnoresDampingMax,
    /// Its safe state only damps (as before the hold, §6.3): answers a `safe_stiffness` write as
    /// done but keeps 0, so there is neither stiffness nor feedforward.
    OnlyDamps,
    /// Conforming but slow: every answer comes 6 ms late, a parameter answer 9 ms (§5.4 allows
    /// 10 ms), as a drive behind a slow gateway would; it passes with `--deadline-us` ≥ 6000.
    Slow,
}

impl Quirk {
    /// Every broken behaviour.
    pub const BROKEN: [Quirk; 9] = [
        Quirk::NoBootHeartbeat,
        Quirk::EnablesFromSafeState,
        Quirk::SkipsReplies,
        Quirk::NoWatchdog,
        Quirk::AcceptsBadCrc,
        Quirk::AcceptsRefusedWrites,
        Quirk::IgnoresEstop,
        Quirk::IgnoresDampingMax,
        Quirk::OnlyDamps,
    ];

    /// The check this quirk must fail.
    pub const fn breaks(self) -> &'static str {
        match self {
            Quirk::None | Quirk::Slow => "",
            Quirk::NoBootHeartbeat => "boot-heartbeat",
            Quirk::EnablesFromSafeState => "state-transitions",
            Quirk::SkipsReplies => "reply-every-sync",
            Quirk::NoWatchdog => "watchdog",
            Quirk::AcceptsBadCrc => "malformed-rejected",
            Quirk::AcceptsRefusedWrites => "parameters",
            Quirk::IgnoresEstop => "emergency-stop",
            Quirk::IgnoresDampingMax => "local-damping",
            Quirk::OnlyDamps => "safe-hold",
        }
    }

    /// The parameter this quirk claims to take but replaces, and the value it keeps instead.
    fn claims(self) -> Option<(ParamId, armbus_protocol::params::ParamValue)> {
        use armbus_protocol::params::ParamValue;
        match self {
            Quirk::IgnoresDampingMax => Some((ParamId::DampingMax, ParamValue::F32(1.0e4))),
            Quirk::OnlyDamps => Some((ParamId::SafeStiffness, ParamValue::F32(0.0))),
            _ => None,
        }
    }
}

/// The simulated drive of the conformance suite, sans I/O: frames in ([`QuirkDrive::receive`]),
/// time passing ([`QuirkDrive::poll`]), and out the frames it sends, each with the time it is
/// due on the bus (its answer latency: 0, or the slow drive's). [`serve_drive`] runs it on a
/// transport in real time, [`VirtualDriveBus`] on a virtual clock (it is a
/// [`ServedDrive`]).
pub struct QuirkDrive {
    drive: SimDrive,
    quirk: Quirk,
    layout: Layout,
    syncs: u64,
    last_cycle: Option<RawFrame>,
    last_fed_us: u64,
    /// [`Quirk::claims`]: the value it claims to have of its parameter (the bits written).
    claimed: Option<u32>,
}

/// How late the [`Quirk::Slow`] drive answers: state replies and heartbeats, µs.
pub const SLOW_REPLY_US: u64 = 6_000;
/// How late the [`Quirk::Slow`] drive answers a parameter request, µs (§5.4 allows 10 ms).
pub const SLOW_PARAM_US: u64 = 9_000;

impl QuirkDrive {
    /// Drive `node`, booting at `now_us`.
    pub fn new(node: NodeId, quirk: Quirk, now_us: u64) -> Self {
        Self {
            drive: SimDrive::new(node, now_us, DriveOptions::default(), &[]),
            quirk,
            layout: Layout::r2(BusKind::Classic),
            syncs: 0,
            last_cycle: None,
            last_fed_us: now_us,
            claimed: None,
        }
    }

    /// The drive's state.
    pub fn state(&self) -> NodeState {
        self.drive.state()
    }

    /// Advances the drive's timers to `now_us`; what it sends goes to `out` with its due time.
    pub fn poll(&mut self, now_us: u64, out: &mut Vec<(u64, RawFrame)>) {
        let mut sent = Vec::new();
        self.drive.poll(now_us, JointSense::default(), &mut sent);
        if self.quirk == Quirk::NoWatchdog
            && self.drive.state() == NodeState::Operational
            && now_us.saturating_sub(self.last_fed_us) > 500
        {
            // Keeps itself alive with the last command, as a drive without a watchdog would.
            if let Some(f) = self.last_cycle {
                let lay = self.drive.layout().unwrap_or(self.layout);
                if let Ok(Message::Cycle { index, repr }) = Message::from_fd_frame(&lay, &f) {
                    let next = CycleRepr::new(repr.counter.wrapping_add(1), repr.torques());
                    if let Ok(g) = next.map(|repr| Message::Cycle { index, repr }).and_then(|m| m.to_raw(&lay)) {
                        let mut sink = Vec::new();
                        self.drive.receive(now_us, &g, &mut sink);
                        self.last_cycle = Some(g);
                    }
                }
            }
            self.last_fed_us = now_us;
        }
        self.emit(now_us, sent, out);
    }

    /// Takes frame `f` at `now_us`; the answers go to `out` with their due times.
    pub fn receive(&mut self, now_us: u64, f: &RawFrame, out: &mut Vec<(u64, RawFrame)>) {
        let mut f = *f;
        let node = self.drive.node();
        let id = if f.is_extended() { u32::MAX } else { f.raw_id() };
        let lay = self.drive.layout().unwrap_or(self.layout);
        let pass = match self.quirk {
            Quirk::IgnoresEstop => id != 0x000,
            _ => true,
        };
        let enable = matches!(Message::from_fd_frame(&lay, &f), Ok(Message::NodeCommand(_, NodeCommand::Enable)));
        if self.quirk == Quirk::EnablesFromSafeState && enable && self.drive.state() == NodeState::SafeState {
            // Clears the stop itself first.
            if let Ok(r) = Message::NodeCommand(Target::Node(node), NodeCommand::ResetFault).to_raw(&lay) {
                let mut sink = Vec::new();
                self.drive.receive(now_us, &r, &mut sink);
            }
        }
        if self.quirk == Quirk::AcceptsBadCrc && (0x080..0x100).contains(&id) && f.payload().len() > 1 {
            let mut data = [0u8; 64];
            let n = f.payload().len();
            data[..n].copy_from_slice(f.payload());
            armbus_protocol::e2e::fill(id as u16, &mut data[..n]);
            if let Some(g) = RawFrame::new_standard(id as u16, &data[..n], f.fd(), f.brs()) {
                f = g;
            }
        }
        if (0x080..0x100).contains(&id) {
            self.last_cycle = Some(f);
            self.last_fed_us = now_us;
        }
        if let Some((id, kept)) = self.quirk.claims() {
            if let Ok(Message::ParamRequest(n, mut r)) = Message::from_fd_frame(&lay, &f) {
                if n == node && r.op == ParamOp::Write && r.index == id as u8 {
                    // Claims the value, keeps its own.
                    self.claimed = Some(r.value);
                    r.value = kept.to_bits();
                    if let Ok(g) = Message::ParamRequest(n, r).to_raw(&lay) {
                        f = g;
                    }
                }
            }
        }
        let mut sent = Vec::new();
        if pass {
            self.drive.receive(now_us, &f, &mut sent);
        }
        if id == 0x080 || id == 0x081 {
            self.syncs += 1;
        }
        self.emit(now_us, sent, out);
    }

    fn emit(&self, now_us: u64, sent: Vec<RawFrame>, out: &mut Vec<(u64, RawFrame)>) {
        let lay = self.drive.layout().unwrap_or(self.layout);
        for f in sent {
            let m = Message::from_fd_frame(&lay, &f);
            let drop = match (self.quirk, &m) {
                (Quirk::NoBootHeartbeat, Ok(Message::Heartbeat(_, hb))) => hb.state == NodeState::Boot,
                (Quirk::SkipsReplies, Ok(Message::State(..))) => self.syncs.is_multiple_of(7),
                _ => false,
            };
            if drop {
                continue;
            }
            let latency_us = match (self.quirk, &m) {
                (Quirk::Slow, Ok(Message::ParamResponse(..))) => SLOW_PARAM_US,
                (Quirk::Slow, _) => SLOW_REPLY_US,
                _ => 0,
            };
            let f = match (self.quirk, m) {
                (Quirk::AcceptsRefusedWrites, Ok(Message::ParamResponse(n, mut r))) if r.status != ParamStatus::Ok => {
                    r.status = ParamStatus::Ok;
                    Message::ParamResponse(n, r).to_raw(&lay).unwrap_or(f)
                }
                (q, Ok(Message::ParamResponse(n, mut r)))
                    if q.claims().is_some_and(|(id, _)| r.index == id as u8) && self.claimed.is_some() =>
                {
                    r.value = self.claimed.unwrap_or(r.value);
                    Message::ParamResponse(n, r).to_raw(&lay).unwrap_or(f)
                }
                _ => f,
            };
            out.push((now_us.saturating_add(latency_us), f));
        }
    }
}

impl ServedDrive for QuirkDrive {
    const STEP: Step = Step::Grid(100);
    const POLL_BEFORE_WAIT: bool = true;

    fn poll(&mut self, now_us: u64, out: &mut Vec<(u64, RawFrame)>) {
        QuirkDrive::poll(self, now_us, out);
    }

    fn take(&mut self, now_us: u64, f: &RawFrame, out: &mut Vec<(u64, RawFrame)>) {
        self.receive(now_us, f, out);
    }
}

/// Serves one simulated drive on `bus` in real time until `stop` passes or the other end closes.
///
/// # Errors
/// A transport failure.
pub fn serve_drive<T: Transport>(
    bus: &mut T,
    node: NodeId,
    quirk: Quirk,
    stop: Duration,
) -> Result<(), TransportError> {
    serve(bus, stop, |now_us| QuirkDrive::new(node, quirk, now_us))
}

/// The simulated drive and the bus to it on a virtual clock, for the drive checks in one process
/// (`armbus conformance --bus in-process --role drive`): its timers run every 100 µs while the
/// checker waits.
pub type VirtualDriveBus = VirtualBus<QuirkDrive>;

impl VirtualBus<QuirkDrive> {
    /// Drive `node` with `quirk`, booting at time 0.
    pub fn new(node: NodeId, quirk: Quirk) -> Self {
        Self::serving(QuirkDrive::new(node, quirk, 0), 0)
    }

    /// The drive's state.
    pub fn drive_state(&self) -> NodeState {
        self.served().state()
    }
}

/// A deliberately broken master (for testing the suite): the firmware master with one rule broken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MasterQuirk {
    /// Conforming.
    None,
    /// Its clock runs 5 % slow: cycles 1.05 T apart while it tells the drives T.
    SlowClock,
    /// Every fourth SYNC goes out T/2 late.
    Jitters,
    /// One cycle frame in every 50 cycles has a wrong CRC.
    BadCrc,
    /// Every 40th cycle the counter skips a value.
    SkipsCounter,
    /// Puts a torque in the cycle frames before it has enabled the drives.
    EarlyTorque,
    /// Bridges a missing reply for 255 cycles instead of stopping.
    HoldsForever,
    /// Does not see drive faults (drops fault frames, reads a faulted drive as operational).
    IgnoresFaults,
    /// Enables without the gain check.
    NoGainCheck,
    /// With drive-local damping, misses its clamp at `damping_max` once every 50 cycles (the first
    /// code of each frame that carries codes at the field's maximum, §3.4).
    ExceedsDampingMax,
}

impl MasterQuirk {
    /// Every broken behaviour.
    pub const BROKEN: [MasterQuirk; 9] = [
        MasterQuirk::SlowClock,
        MasterQuirk::Jitters,
        MasterQuirk::BadCrc,
        MasterQuirk::SkipsCounter,
        MasterQuirk::EarlyTorque,
        MasterQuirk::HoldsForever,
        MasterQuirk::IgnoresFaults,
        MasterQuirk::NoGainCheck,
        MasterQuirk::ExceedsDampingMax,
    ];

    /// The check this quirk must fail.
    pub const fn breaks(self) -> &'static str {
        match self {
            MasterQuirk::None => "",
            MasterQuirk::SlowClock => "cycle-period",
            MasterQuirk::Jitters => "cycle-jitter",
            MasterQuirk::BadCrc => "well-formed",
            MasterQuirk::SkipsCounter => "cycle-counters",
            MasterQuirk::EarlyTorque => "no-torque-before-enable",
            MasterQuirk::HoldsForever => "safe-stop-silent-drive",
            MasterQuirk::IgnoresFaults => "safe-stop-drive-fault",
            MasterQuirk::NoGainCheck => "refuses-failing-gains",
            MasterQuirk::ExceedsDampingMax => "local-damping",
        }
    }

    /// Applies the quirk's settings to the master's configuration; returns the period its clock
    /// runs at, µs (the configured one unless the clock is slow).
    pub fn configure(self, config: &mut RuntimeConfig) -> u64 {
        match self {
            MasterQuirk::HoldsForever => config.hold_cycles = u8::MAX,
            MasterQuirk::NoGainCheck => config.gain_check = false,
            _ => {}
        }
        let p = config.period().clock_us();
        if self == MasterQuirk::SlowClock {
            p + p / 20
        } else {
            p
        }
    }

    /// Whether the quirk acts on the frames (then they pass through a [`QuirkFrames`]).
    pub const fn on_frames(self) -> bool {
        matches!(
            self,
            MasterQuirk::Jitters
                | MasterQuirk::BadCrc
                | MasterQuirk::SkipsCounter
                | MasterQuirk::EarlyTorque
                | MasterQuirk::IgnoresFaults
                | MasterQuirk::ExceedsDampingMax
        )
    }
}

impl Double for Quirk {
    const BROKEN_ONES: &'static [Self] = &Quirk::BROKEN;

    fn must_fail(self) -> &'static str {
        self.breaks()
    }
}

impl Double for MasterQuirk {
    const BROKEN_ONES: &'static [Self] = &MasterQuirk::BROKEN;

    fn must_fail(self) -> &'static str {
        self.breaks()
    }
}

/// A [`MasterQuirk`] acting on the frames the master sends or receives (pure: frames in, frames
/// and delays out; [`crate::rig::twoproc::TamperedTransport`] puts it on a transport).
#[derive(Debug, Clone)]
pub struct QuirkFrames {
    quirk: MasterQuirk,
    period_us: u64,
    cycle_frames: u64,
    syncs: u64,
    counter_skip: u8,
    enabled: bool,
}

impl QuirkFrames {
    /// The quirk's frame filter; `period_us` is the master's period (for [`MasterQuirk::Jitters`]).
    pub fn new(quirk: MasterQuirk, period_us: u64) -> Self {
        Self { quirk, period_us, cycle_frames: 0, syncs: 0, counter_skip: 0, enabled: false }
    }

    fn rewrite(f: &RawFrame, edit: impl FnOnce(&mut [u8])) -> RawFrame {
        let mut data = [0u8; 64];
        let n = f.payload().len();
        data[..n].copy_from_slice(f.payload());
        edit(&mut data[..n]);
        RawFrame::new_standard(f.raw_id() as u16, &data[..n], f.fd(), f.brs()).unwrap_or(*f)
    }

    /// A drive's frame as the broken master reads it: fault frames dropped, a state reply or a
    /// heartbeat in fault read as operational.
    fn hide_fault(f: RawFrame) -> Option<RawFrame> {
        let lay = Layout::r2(if f.fd() { BusKind::Fd { brs: f.brs() } } else { BusKind::Classic });
        match Message::from_fd_frame(&lay, &f) {
            Ok(Message::Fault(..)) => None,
            Ok(Message::State(n, s)) if s.state == NodeState::Fault => {
                let s = StateRepr { state: NodeState::Operational, ..s };
                Some(Message::State(n, s).to_raw(&lay).unwrap_or(f))
            }
            Ok(Message::Heartbeat(n, h)) if h.state == NodeState::Fault => {
                let h = HeartbeatRepr { state: NodeState::Operational, fault: FaultCode::None };
                Some(Message::Heartbeat(n, h).to_raw(&lay).unwrap_or(f))
            }
            _ => Some(f),
        }
    }
}

impl FrameTamper for QuirkFrames {
    fn outgoing(&mut self, frame: &RawFrame) -> (RawFrame, u64) {
        let mut delay_us = 0;
        let mut f = *frame;
        if !f.is_extended() && f.raw_id() == 0x200 && f.payload().first() == Some(&(NodeCommand::Enable as u8)) {
            self.enabled = true;
        }
        if !f.is_extended()
            && (0x201..0x280).contains(&f.raw_id())
            && f.payload().first() == Some(&(NodeCommand::Enable as u8))
        {
            self.enabled = true;
        }
        if let Some(index) = cycle_index(&f) {
            self.cycle_frames += 1;
            if index == 0 {
                self.syncs += 1;
            }
            let id = f.raw_id() as u16;
            match self.quirk {
                MasterQuirk::Jitters if index == 0 && self.syncs.is_multiple_of(4) => {
                    delay_us = self.period_us / 2;
                }
                // The FD frame, or classic frame 1, of every 50th cycle: one rejected frame, which
                // a drive rides through (three in a row would stop it, §4).
                MasterQuirk::BadCrc if (id == 0x080 || index == 1) && self.syncs.is_multiple_of(50) => {
                    f = Self::rewrite(&f, |d| d[0] ^= 0x55);
                }
                MasterQuirk::SkipsCounter => {
                    if index == 0 && self.syncs.is_multiple_of(40) {
                        self.counter_skip = self.counter_skip.wrapping_add(1);
                    }
                    let skip = self.counter_skip;
                    f = Self::rewrite(&f, |d| {
                        if let Some(c) = d.get_mut(1) {
                            *c = c.wrapping_add(skip);
                        }
                        armbus_protocol::e2e::fill(id, d);
                    });
                }
                // Where the armbus master puts the codes of the default arm (e_d = −1); a frame
                // without them is too short for the field and stays as it is. One refused frame
                // in 50 cycles, which the drive rides through.
                MasterQuirk::ExceedsDampingMax if self.syncs.is_multiple_of(50) => {
                    let kind = if f.fd() { BusKind::Fd { brs: f.brs() } } else { BusKind::Classic };
                    if let Ok(lay) = Layout::r2(kind).with_local_damping(&[-1; 7]) {
                        let k = usize::from(index);
                        if !lay.frame_damping_joints(k).is_empty() {
                            let width = lay.damping_bits();
                            let field = damping_field(lay.torques_in_frame(k), 0, width);
                            f = Self::rewrite(&f, |d| {
                                if field.set(d, (1i64 << width) - 1) {
                                    armbus_protocol::e2e::fill(id, d);
                                }
                            });
                        }
                    }
                }
                MasterQuirk::EarlyTorque if !self.enabled => {
                    f = Self::rewrite(&f, |d| {
                        if let Some(t) = d.get_mut(2..4) {
                            t.copy_from_slice(&100i16.to_le_bytes());
                        }
                        armbus_protocol::e2e::fill(id, d);
                    });
                }
                _ => {}
            }
        }
        (f, delay_us)
    }

    fn incoming(&mut self, f: RawFrame) -> Option<RawFrame> {
        match self.quirk {
            // The replies carry the skipped counter; the master, which skipped it, expects them so
            // (its own reply check must not be what fails).
            MasterQuirk::SkipsCounter => {
                let skip = self.counter_skip;
                Some(match f.raw_id() {
                    id @ 0x101..=0x17F if !f.is_extended() => Self::rewrite(&f, |d| {
                        let id = id as u16;
                        let low = d.get(1).map_or(0, |b| b & 0x0F);
                        // The cycle the reply answers is in its CRC (§4): move it back by the skip.
                        let Ok(c) = armbus_protocol::e2e::recover_cycle_counter(id, d, low) else { return };
                        let c = c.wrapping_sub(skip);
                        if let Some(b) = d.get_mut(1) {
                            *b = (*b & 0xF0) | (c & 0x0F);
                        }
                        armbus_protocol::e2e::fill_state(id, d, c);
                    }),
                    _ => f,
                })
            }
            MasterQuirk::IgnoresFaults => Self::hide_fault(f),
            _ => Some(f),
        }
    }
}

impl MasterTamper for MasterQuirk {
    fn configure(&self, config: &mut RuntimeConfig) -> u64 {
        MasterQuirk::configure(*self, config)
    }

    fn frames(&self, clock_us: u64) -> Option<Box<dyn FrameTamper>> {
        self.on_frames().then(|| Box::new(QuirkFrames::new(*self, clock_us)) as Box<dyn FrameTamper>)
    }

    fn name(&self) -> String {
        format!("{self:?}")
    }
}

impl MasterQuirk {
    /// The tamper hook of this quirk for [`crate::rig::twoproc::ControlOptions`] (`None` when
    /// conforming).
    pub fn tamper(self) -> Option<Arc<dyn MasterTamper>> {
        (self != MasterQuirk::None).then(|| Arc::new(self) as Arc<dyn MasterTamper>)
    }
}
