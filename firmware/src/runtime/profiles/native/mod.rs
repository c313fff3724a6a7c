//! The native profile: the bus master on armbus drives (`docs/protocol.md` §3, §6.4;
//! `docs/runtime.md`).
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
//! In: received frames, the platform's clock. Out: cycle frames (torques, drive-local damping
//! codes), parameter requests, node commands. Files: `bringup.rs` (Configure and Enable),
//! `cycle.rs` (frames in, the cycle out, the operational deadline), `diagnostics.rs` (counters).

mod bringup;
mod cycle;
mod diagnostics;

pub use diagnostics::Diagnostics;

use armbus_protocol::node::{FaultCode, NodeState};
use armbus_protocol::{fixed::Real, Layout, Message, NodeId, MAX_NODES};
use nalgebra::RealField;

use crate::law::{Command, Controller, LawError, Reference};
use crate::period::Period;
use crate::runtime::master::BusMaster;
use crate::runtime::shared::{Core, FrameQueue, Sequence};
use crate::runtime::vocabulary::{HoldLoss, Stage};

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
    /// The drives' standstill window, mrad (`standstill_window`, `docs/protocol.md` §6.3),
    /// written with the safe state's position hold: only when the stop policy holds the arm
    /// (SS2 for some class of stop) and `safe_damping_time_constant_us` > 0. Then each drive also
    /// gets `safe_stiffness` `k_j = d_j² / (4 M_jj)`, the stiffness for which its `safe_damping`
    /// `d_j` is critical (`docs/runtime.md`). 0: the hold without standstill monitoring.
    pub standstill_window_mrad: u16,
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
            standstill_window_mrad: 50,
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
    /// The hold (SS2) could not be kept: one drive too many lost, or a joint's hold torque at its
    /// limit too long (`HoldLimits`); SS1 followed.
    HoldLost(HoldLoss),
    /// [`Master::request_stop`].
    Requested,
    /// [`Master::bus_off`]: the platform's CAN controller went bus-off.
    BusOff,
    /// [`Master::emergency_stop_input`]: the board's emergency-stop input was pressed.
    EmergencyStopInput,
}

/// The native profile's part of the master ([`Master`]): its bring-up position, the cycle's
/// counter and codes, this cycle's replies, the drives' states and parameters, its counters.
#[derive(Debug)]
pub struct Native<S: RealField + Copy + Real, const N: usize> {
    layout: Layout,
    config: RuntimeConfig,
    /// Where bring-up is (`WaitBoot`, `Configure` or `Enable`).
    bring: Phase,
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
    /// Drives sent `go_safe` again this cycle (they still answered operational).
    resent: u32,
    /// Consecutive operational cycles each drive has reported `limit`.
    limited_cycles: [u32; N],
    drive_state: [NodeState; N],
    booted: u32,
    cursor: ConfigCursor,
    enable_sent: bool,
    enable_cycles: u8,
    /// The profile's own counters (the shared ones are the core's).
    diag: Diagnostics,
    last_command: Option<Command<S, N>>,
    /// Each drive's `safe_damping`, N·m·s/rad (written at bring-up).
    safe_damping: [f32; N],
    /// Each drive's `safe_stiffness`, N·m/rad (written at bring-up with the hold; 0 without).
    safe_stiffness: [f32; N],
    /// The damping codes sent with the torques (drive-local damping).
    damping_raw: [u8; N],
    /// Each drive's `damping_max`, N·m·s/rad (read at bring-up).
    damping_max: [f32; N],
}

/// The bus master for N joints on armbus drives.
pub type Master<S, const N: usize> = BusMaster<Native<S, N>, S, N>;

/// The native master's frame queue.
type Queue = FrameQueue<32>;

impl<S: RealField + Copy + Real, const N: usize> BusMaster<Native<S, N>, S, N> {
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
        let profile = Native {
            safe_damping: [1.0; N],
            safe_stiffness: [0.0; N],
            damping_raw: [0; N],
            damping_max: [0.0; N],
            layout,
            config,
            bring: Phase::WaitBoot,
            started_at: None,
            counter: 0,
            cycling: false,
            cycle_open: false,
            torque_raw: [0; N],
            reply: [None; N],
            reply_limited: 0,
            reply_saturated: 0,
            resent: 0,
            limited_cycles: [0; N],
            drive_state: [NodeState::Boot; N],
            booted: 0,
            cursor: ConfigCursor { joint: 0, step: 0, sent_at: None, on_wire: false },
            enable_sent: false,
            enable_cycles: 0,
            diag: Diagnostics::default(),
            last_command: None,
        };
        // The native stop lasts: zero torques and the drives' safe state until a reset.
        let sequence = Sequence { hold_cycles: config.hold_cycles, stop_cycles: None };
        let mut master = Self::with_profile(controller, reference, profile, Queue::new(), sequence);
        master.profile.size_safe_damping(&mut master.core);
        Ok(master)
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &RuntimeConfig {
        &self.profile.config
    }

    /// The damping each drive was last sent, N·m·s/rad (zeros without drive-local damping).
    pub fn damping_nm_s_rad(&self) -> [f64; N] {
        let mut d = [0.0; N];
        for (j, (o, raw)) in d.iter_mut().zip(self.profile.damping_raw.iter()).enumerate() {
            if let Some(f) = node(j).and_then(|n| self.profile.layout.command_damping(n)) {
                *o = f.decode::<f64>(i32::from(*raw));
            }
        }
        d
    }

    /// The last command the law produced.
    pub fn last_command(&self) -> Option<&Command<S, N>> {
        self.profile.last_command.as_ref()
    }

    /// The counter of the current cycle.
    pub fn counter(&self) -> u8 {
        self.profile.counter
    }

    /// The references (to change them between cycles, e.g. along a trajectory).
    pub fn reference_mut(&mut self) -> &mut Reference<S, N> {
        &mut self.core.reference
    }

    /// The joint states the law used last (held or received), rad and rad/s.
    pub fn joint_states(&self) -> [(S, S); N] {
        self.core.last_valid.map(|v| v.unwrap_or((S::zero(), S::zero())))
    }

    /// State replies accepted so far in the open cycle (a host loop may run the law as soon as all
    /// N are in instead of waiting for the deadline).
    pub fn replies_received(&self) -> usize {
        self.profile.reply.iter().filter(|r| r.is_some()).count()
    }

    /// Each drive's `safe_damping` as written at bring-up, N·m·s/rad.
    pub fn safe_damping(&self) -> [f32; N] {
        self.profile.safe_damping
    }

    /// Each drive's `safe_stiffness` for the safe state's position hold, N·m/rad, and the
    /// `standstill_window`, rad: what bring-up writes when the stop policy holds the arm (`None`
    /// otherwise: the drives keep their defaults, damping only, `docs/protocol.md` §6.3).
    pub fn safe_hold(&self) -> Option<([f32; N], f32)> {
        self.profile
            .writes_safe_hold(&self.core)
            .then(|| (self.profile.safe_stiffness, self.profile.standstill_window_rad()))
    }

    /// The platform's CAN controller reported bus-off: a safe stop. Nothing the master sends gets
    /// out until the controller is back on the bus (its automatic recovery after 128 × 11
    /// recessive bits, or a restart); the drives' watchdogs stop them meanwhile, and the queued
    /// `go_safe` and the zero-torque cycles go out once it is back. The master never resumes
    /// torque by itself after a bus-off.
    pub fn bus_off(&mut self) {
        self.safe_stop(StopReason::BusOff);
    }
}

/// Node `j + 1`, the drive of joint `j`.
fn node(j: usize) -> Option<NodeId> {
    NodeId::new(u8::try_from(j + 1).ok()?)
}

impl<S: RealField + Copy + Real, const N: usize> Native<S, N> {
    fn queue(core: &mut Core<S, N, Queue>, layout: &Layout, msg: &Message) {
        match msg.to_raw(layout) {
            Ok(f) => core.push(f),
            Err(_) => core.counts.tx_dropped += 1,
        }
    }

    /// The phase at the shared stage.
    fn phase(&self, stage: Stage) -> Phase {
        match stage {
            Stage::BringUp => self.bring,
            Stage::Operational => Phase::Operational,
            Stage::Stopping { .. } | Stage::Holding { .. } | Stage::Stopped => Phase::SafeStop,
            Stage::Failed => Phase::Failed,
        }
    }
}
