//! The bus master: bring-up, the operational cycle, anomaly handling and the safe stop
//! (`docs/protocol.md` §3, §6.4; `docs/runtime.md`).
//!
//! ```text
//! WaitBoot ──all heartbeats──► Configure ──written and read back──► Enable ──all operational──► Operational
//!    │ timeout                    │ refused / timeout                 │ gain check fails / timeout     │ anomaly
//!    └───────────► Failed ◄───────┘                                   └──────────► SafeStop ◄──────────┘
//! ```
//!
//! In `Configure` each drive's `protocol_version` is read first (a drive of another version is
//! refused), then its parameters are written and read back.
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
//!
//! [`damiao::DamiaoMaster`] is the master on the other drive profile, Damiao motors in MIT mode
//! (`docs/damiao.md` §14): its own state machine over the same controller;
//! [`cia402::Cia402Master`] the master on CiA 402 servo drives over CANopen (`docs/cia402.md`
//! §11).

mod bringup;
pub mod cia402;
mod cycle;
pub mod damiao;
mod diagnostics;
mod safety;

pub use diagnostics::Diagnostics;
pub use safety::{ActiveLevel, SafetyIo, SafetyState};

use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::{fixed::Real, Layout, Message, NodeId, RawFrame, Target, MAX_NODES};
use heapless::Deque;
use nalgebra::RealField;

use crate::bus::CanBus;
use crate::kinematics::Data;
use crate::law::{Command, Controller, LawError, Measured, Reference, Terms};
use crate::period::Period;

use bringup::ConfigCursor;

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
    /// Time constant of the drives' safe damping, µs: each joint's `safe_damping` is written as
    /// `M_jj(q*) / τ` (its inertia at the held pose, so that after a stop every joint's speed
    /// decays in τ), within what a drive's own loop stabilises; 0 leaves the drives' default.
    pub safe_damping_time_constant_us: u32,
    /// How long a drive may keep reporting `limit` (its torque clamped to its `torque_limit`,
    /// §3.2) in consecutive operational cycles before the master stops, µs: the law's torque is
    /// not what the joint gets, so the impedance it promises no longer holds. 0: never stop
    /// (the cycles are still counted).
    pub limit_timeout_us: u32,
    /// With drive-local damping (a layout [`Layout::with_local_damping`]): the fraction of each
    /// joint's velocity-gain diagonal handed to its drive, in thousandths, 0..=1000 (default
    /// 1000; `docs/control.md`).
    pub damping_fraction_permille: u16,
}

impl RuntimeConfig {
    /// The control period.
    pub const fn period(&self) -> Period {
        Period::from_us(self.period_us)
    }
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
            safe_damping_time_constant_us: 10_000,
            limit_timeout_us: 100_000,
            damping_fraction_permille: 1000,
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
    /// A joint left its position or velocity limits, or its drive reported a position or
    /// velocity at the end of the state frame's range (so at least that far out).
    Limit {
        /// Joint index (0-based).
        joint: u8,
    },
    /// A drive kept its torque clamped to its `torque_limit` for longer than
    /// [`RuntimeConfig::limit_timeout_us`].
    DriveLimiting {
        /// The drive.
        node: u8,
    },
    /// [`Master::request_stop`].
    Requested,
    /// [`Master::bus_off`]: the platform's CAN controller went bus-off.
    BusOff,
    /// [`Master::emergency_stop_input`]: the board's emergency-stop input was pressed.
    EmergencyStopInput,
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
    /// Drives whose reply this cycle had the `limit` bit (bit `j` for joint `j`).
    reply_limited: u32,
    /// Drives whose reply this cycle had a position or velocity at the end of its field.
    reply_saturated: u32,
    /// Consecutive operational cycles each drive has reported `limit`.
    limited_cycles: [u32; N],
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
    /// Each drive's `safe_damping`, N·m·s/rad (written at bring-up).
    safe_damping: [f32; N],
    /// The damping codes sent with the torques (drive-local damping).
    damping_raw: [u8; N],
    /// Each drive's `damping_max`, N·m·s/rad (read at bring-up).
    damping_max: [f32; N],
}

/// Bit `j` of a 32-bit set of drives (`j` taken mod 32: no shift overflow on any index).
pub(crate) fn bit(j: usize) -> u32 {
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
        let mut master = Self {
            safe_damping: [1.0; N],
            damping_raw: [0; N],
            damping_max: [0.0; N],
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
            reply_limited: 0,
            reply_saturated: 0,
            limited_cycles: [0; N],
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
        };
        master.size_safe_damping();
        Ok(master)
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Why the master stopped, if it did.
    pub fn stop_reason(&self) -> Option<StopReason> {
        self.stop
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &RuntimeConfig {
        &self.config
    }

    /// The anomaly counters.
    pub fn diagnostics(&self) -> Diagnostics {
        self.diag
    }

    /// The damping each drive was last sent, N·m·s/rad (zeros without drive-local damping).
    pub fn damping_nm_s_rad(&self) -> [f64; N] {
        let mut d = [0.0; N];
        for (j, (o, raw)) in d.iter_mut().zip(self.damping_raw.iter()).enumerate() {
            if let Some(f) = Self::node(j).and_then(|n| self.layout.command_damping(n)) {
                *o = f.decode::<f64>(i32::from(*raw));
            }
        }
        d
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

    /// The board's emergency-stop input was pressed ([`SafetyIo`]): the emergency stop frame goes
    /// on the bus (`docs/protocol.md` §5.1, reason operator, source 0: the master), every drive
    /// goes to its safe state, and the master stops as on any anomaly. In bring-up, before any
    /// torque, the master fails instead (and still sends the frame).
    pub fn emergency_stop_input(&mut self) {
        if matches!(self.phase, Phase::SafeStop | Phase::Failed) {
            return;
        }
        use armbus_protocol::wire::acyclic::{EmergencyStopRepr, StopReason as EstopReason};
        self.queue(&Message::EmergencyStop(EmergencyStopRepr { reason: EstopReason::Operator, source: 0 }));
        self.safe_stop(StopReason::EmergencyStopInput);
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
        self.damping_raw = [0; N];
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
        let t = flush_outbox(&mut self.outbox, bus);
        self.diag.tx_displaced += u64::from(t.displaced);
        self.diag.tx_dropped += u64::from(t.dropped);
        self.diag.tx_errors += u64::from(t.errors);
    }
}

/// What one [`flush_outbox`] counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct TxCount {
    /// Frames the controller displaced to send ours (queued again).
    pub displaced: u32,
    /// Frames lost because the queue was full.
    pub dropped: u32,
    /// Frames the controller refused.
    pub errors: u32,
}

/// Moves `outbox` to the bus controller in order, honouring a displaced frame and stopping when
/// the controller is full (what is left stays queued): the transmit path of both masters.
pub(crate) fn flush_outbox<const C: usize>(outbox: &mut Deque<RawFrame, C>, bus: &mut impl CanBus) -> TxCount {
    let mut t = TxCount::default();
    while let Some(f) = outbox.pop_front() {
        match bus.transmit(&f) {
            Ok(None) => {}
            Ok(Some(displaced)) => {
                t.displaced += 1;
                if outbox.push_front(displaced).is_err() {
                    t.dropped += 1;
                }
            }
            Err(nb::Error::WouldBlock) => {
                if outbox.push_front(f).is_err() {
                    t.dropped += 1;
                }
                break;
            }
            Err(nb::Error::Other(_)) => t.errors += 1,
        }
    }
    t
}

/// Why a master refuses to enable at the measured pose ([`check_before_enable`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Refusal {
    /// The gain check failed there.
    GainCheck,
    /// The law gave no torque there.
    Law(LawError),
}

/// How a master runs [`check_before_enable`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct EnableCheck {
    /// The control period, µs.
    pub period_us: u32,
    /// The gain check models the one-period command delay.
    pub delayed: bool,
    /// The drives damp in their own loops (drive-local damping).
    pub local_damping: bool,
    /// Run the gain check at all.
    pub gain_check: bool,
    /// The law's reference is the measured pose (`hold_enabled_pose`), not the configured one.
    pub hold_measured_pose: bool,
}

/// What every master checks once at the measured pose `m` before it enables a drive: with
/// `gain_check` the gain check must say stable, or with drive-local damping, whose fast modes are
/// the drives' own and which the host's exact discrete-time check judges before the master is
/// configured, at least have its modes (M positive definite, the task regular: Λ defined); then
/// one step of the law at `reference` (or at `m` with `hold_measured_pose`) must give a torque,
/// and with `gain_check` without the damping of its singularity robustness (a pose that near a
/// singularity is refused). An error there would stop the first operational cycle, so it refuses
/// the enable instead; on a host the step also brings the law's code and data into memory before
/// the first cycle that has a deadline.
pub(crate) fn check_before_enable<S: RealField + Copy + Real, const N: usize>(
    controller: &Controller<S, N>,
    data: &mut Data<S, N>,
    terms: &mut Terms<S, N>,
    m: &Measured<S, N>,
    reference: &Reference<S, N>,
    how: &EnableCheck,
) -> Result<(), Refusal> {
    let c = controller;
    if how.gain_check {
        let period_s = <S as Real>::from_i64(i64::from(how.period_us)) / <S as Real>::from_i64(1_000_000);
        let ok = matches!(
            crate::stability::check_gains_delayed(c.model(), &c.law, &c.gains, period_s, how.delayed, [&m.q_rad]),
            Ok(r) if r.verdict == crate::stability::Verdict::Stable || how.local_damping
        );
        if !ok {
            return Err(Refusal::GainCheck);
        }
    }
    let held;
    let reference = if how.hold_measured_pose {
        held = Reference::hold(c.model(), data, &m.q_rad);
        &held
    } else {
        reference
    };
    let command = c.step_in(data, terms, m, reference).map_err(Refusal::Law)?;
    // Near a singularity the law runs damped least squares (its damping above zero), which the
    // check does not model, and whether Λ factors there at all is round-off: refused as well.
    if how.gain_check && command.damping > S::zero() {
        return Err(Refusal::GainCheck);
    }
    Ok(())
}
