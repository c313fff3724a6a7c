//! The bus master on the CiA 402 profile (`docs/cia402.md` §11): the same controller and law as
//! [`crate::runtime::Master`], over CiA 402 servo drives on CANopen in cyclic synchronous torque. A state
//! machine of its own, sans I/O like the others (frames in with [`Cia402Master::handle_frame`], out
//! with [`Cia402Master::flush`]).
//!
//! ```text
//! WaitBoot (NMT reset communication to all; every drive's boot-up message)
//!    ──► Configure (per drive, all drives in step, one expedited SDO each: `STEPS`, or `STEPS_CSV`)
//!    ──► Enable (NMT start; SYNC, RPDO1 with the controlword towards operation enabled)
//!    ──► Operational ──anomaly──► SafeStop (quick stop) ──► Stopped (disable voltage)
//!    └── abort / mismatch / no answer ──► Failed (nothing enabled)
//! ```
//!
//! Bring-up checks the device type (profile 402), the supported modes (CST), the rated torque
//! against the configured one (a wrong rated torque turns a per-mille command into another torque)
//! and the encoder resolution; maps RPDO1 (controlword + target torque, applied on arrival) and
//! TPDO1 (statusword + torque actual + mode display) and TPDO2 (position + velocity actual), both
//! every SYNC; sets the drive's heartbeat, its consumer heartbeat of the master (its watchdog: three
//! master heartbeats), the cycle period, the max torque from the model's torque limit, target
//! torque 0 and CST, and reads the mode display back.
//!
//! Each operational cycle: SYNC with its counter, one RPDO1 per drive (the torques computed at the
//! last cycle's end, rounded to per mille), the master's heartbeat when due. TPDOs carry no
//! counter: the first TPDO1 and TPDO2 of a drive after a SYNC are that cycle's, a second one is
//! counted as a duplicate; a missing one is held (`hold_cycles`), then stops. A statusword out of
//! operation enabled, an EMCY other than "error reset", a drive heartbeat older than three of its
//! periods, a position that jumps further than the joint's speed limit allows in one period, a
//! joint outside its limits or a law error stops: quick stop in RPDO1 for `stop_cycles`, then
//! disable voltage.
//! With [`Cia402Config::stop_holds_load`] (an arm under gravity) the stop keeps the load: for the
//! first half of `stop_cycles` the drives still in operation enabled take the hold's torque
//! (`crate::runtime::hold`, from their TPDO2s toward the pose latched at the stop), the affected
//! drive quick stop; then quick stop for all (each drive's own stop to rest, then its brake).
//!
//! In the hold (SS2, `docs/runtime.md`): the healthy drives take the hold's torque; the affected
//! drive alone gets quick stop in its RPDO1 (its drive brakes it to rest, then, out of a torque
//! state, holds its brake where the joint has one), and its heartbeat, EMCY and TPDOs are no longer
//! watched.
//!
//! **The damping path** ([`Cia402Config::damping_path`], `docs/cia402.md` §17): CST has no damping
//! term, so the drives run cyclic synchronous velocity instead, `τ = K_v (v_target − v) + offset`
//! in their own fast loop. RPDO1 carries the controlword, the target velocity (the velocity of the
//! drive's last TPDO2, as it came) and the law's torque in the torque offset (0x60B2): at the
//! sample drive and law agree, and between samples the drive damps the change of speed with its
//! velocity gain `K_v` (0x2000, written at bring-up: the law's velocity-gain diagonal at the
//! configured reference pose, times the fraction). Bring-up checks CSV in 0x6502 and the mode
//! display 9 instead of CST.

use armbus_protocol::canopen::cia402::{command, Mode, State};
use armbus_protocol::canopen::emcy::EmcyRepr;
use armbus_protocol::canopen::nmt::{parse_heartbeat, NmtState};
use armbus_protocol::canopen::sdo::SdoResponse;
use armbus_protocol::canopen::sync::{SyncRepr, MAX_COUNTER};
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::{fixed::Real, RawFrame};
use nalgebra::{RealField, SVector};

use crate::kinematics::Data as KinData;
use crate::law::{Command, Controller, LawError, Measured, Reference, Terms};
use crate::runtime::hold::{hold_command, AffectedDrive, AffectedHold, HoldGains, Latched};
use crate::runtime::master::BusMaster;
use crate::runtime::profile::Profile;
use crate::runtime::shared::{Core, FrameQueue, Sequence};
use crate::runtime::vocabulary::{bit, Anomaly, BringUp, Reply, Stage};

mod bringup;
mod steps;

pub use steps::{CONFIG_STEPS, CONFIG_STEPS_CSV};

/// One drive of the CiA 402 bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Cia402Drive {
    /// Its node id, 1..=127.
    pub node: u8,
    /// Its rated torque (0x6076) as configured, mN·m: bring-up refuses a drive that says another.
    pub rated_torque_mnm: u32,
    /// Its peak torque, per mille of the rated: the max torque (0x6072) written is the joint's
    /// torque limit, capped here.
    pub peak_permille: u16,
}

/// Settings of the CiA 402 master.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Cia402Config {
    /// Control period (the SYNC period), µs.
    pub period_us: u32,
    /// Cycles a drive's last TPDOs may stand in for missing ones.
    pub hold_cycles: u8,
    /// Cycles an SDO request may wait for its answer.
    pub answer_cycles: u8,
    /// Cycles the 402 walk to operation enabled may take.
    pub enable_cycles: u16,
    /// Cycles the drives may take to boot after the master's reset communication.
    pub boot_cycles: u16,
    /// The drives' heartbeat period (0x1017), and the master's own, ms.
    pub heartbeat_ms: u16,
    /// The master's node id for its heartbeat (0x700 + id), which the drives watch (0x1016.1).
    pub master_node: u8,
    /// Cycles of quick stop after an anomaly, before disable voltage.
    pub stop_cycles: u16,
    /// SS1 keeps the load (`docs/cia402.md` §18): for the first half of `stop_cycles` the drives
    /// still in operation enabled take the hold's torque (gravity from the last valid state and
    /// the coupled spring and damper toward the pose latched at the stop, as in the hold), the
    /// affected drive (and any drive out of operation enabled) quick stop; then quick stop for
    /// all, each drive's own ramp to rest and its brake; then disable voltage. Off: quick stop for
    /// every drive from the stop on.
    pub stop_holds_load: bool,
    /// Hold the pose the arm is in when every drive is in operation enabled (the reference becomes
    /// that pose and joint posture), instead of the configured reference: what a real arm needs.
    pub hold_enabled_pose: bool,
    /// The damping path (`docs/cia402.md` §17): cyclic synchronous velocity with the target
    /// velocity at the last measured velocity and the law's torque in the torque offset (0x60B2),
    /// the drive's velocity gain (0x2000) set at bring-up; off: cyclic synchronous torque.
    pub damping_path: bool,
    /// With the damping path: the fraction of each joint's velocity-gain diagonal (the law's, at
    /// the configured reference pose, at rest) written as its drive's velocity gain, in
    /// thousandths, 0..=1000.
    pub damping_fraction_permille: u16,
    /// Before the 402 walk, check the gains at the measured pose (`stability::check_gains_delayed`
    /// with the one period of command delay; on the damping path only that the loop's modes exist
    /// there, the host's exact check being the verdict) and run the law once: a failure refuses to
    /// enable ([`Cia402Stop::GainCheck`], [`Cia402Stop::Law`]).
    pub gain_check: bool,
}

impl Default for Cia402Config {
    fn default() -> Self {
        Self {
            period_us: 3500,
            hold_cycles: 1,
            answer_cycles: 10,
            enable_cycles: 100,
            boot_cycles: 600,
            heartbeat_ms: 100,
            master_node: 0x7F,
            stop_cycles: 300,
            stop_holds_load: false,
            hold_enabled_pose: false,
            damping_path: false,
            damping_fraction_permille: 1000,
            gain_check: true,
        }
    }
}

/// Where the master is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Cia402Phase {
    /// NMT reset communication sent; waiting for every drive's boot-up, this many cycles in.
    WaitBoot {
        /// Cycles since the reset.
        cycles: u16,
    },
    /// Every drive at bring-up step `step` of the bring-up (0..[`CONFIG_STEPS`]).
    Configure {
        /// Step.
        step: u8,
    },
    /// NMT started; walking the 402 state machine, this many cycles in.
    Enable {
        /// Cycles since NMT start.
        cycles: u16,
    },
    /// The law commands the drives.
    Operational,
    /// Quick stop, this many cycles in.
    SafeStop {
        /// Cycles since the stop.
        cycles: u16,
    },
    /// Disable voltage sent after a stop; only SYNC and heartbeats go on.
    Stopped,
    /// Bring-up failed; nothing was enabled.
    Failed,
}

/// Why the master stopped (or failed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Cia402Stop {
    /// A drive sent no boot-up message in time after the reset communication.
    NoBoot {
        /// Node.
        node: u8,
    },
    /// An SDO request got no answer in time.
    NoAnswer {
        /// Node.
        node: u8,
        /// Object index.
        index: u16,
        /// Subindex.
        sub: u8,
    },
    /// An SDO request was aborted.
    Abort {
        /// Node.
        node: u8,
        /// Object index.
        index: u16,
        /// Subindex.
        sub: u8,
        /// The abort code.
        code: u32,
    },
    /// A value read back is not what the master needs (device type, modes, rated torque, encoder,
    /// mode display).
    Mismatch {
        /// Node.
        node: u8,
        /// Object index.
        index: u16,
        /// Subindex.
        sub: u8,
    },
    /// A drive did not reach operation enabled in time.
    NotEnabled {
        /// Node.
        node: u8,
    },
    /// A drive's TPDOs were missing beyond `hold_cycles`.
    MissingTpdo {
        /// Node.
        node: u8,
    },
    /// A drive's statusword left operation enabled (fault, quick stop, disabled).
    DriveState {
        /// Node.
        node: u8,
        /// The statusword.
        statusword: u16,
    },
    /// An EMCY with an error code.
    Emcy {
        /// Node.
        node: u8,
        /// The EMCY error code.
        code: u16,
    },
    /// A drive's heartbeat is older than three of its periods.
    MissingHeartbeat {
        /// Node.
        node: u8,
    },
    /// A position further from the last one than the joint's speed limit allows.
    Implausible {
        /// Node.
        node: u8,
    },
    /// A joint left its position or velocity limits.
    Limit {
        /// Joint index.
        joint: u8,
    },
    /// The law produced no torque.
    Law(LawError),
    /// The gains are not stable at the measured pose and this period (checked before the 402 walk).
    GainCheck,
    /// [`Cia402Master::request_stop`].
    Requested,
}

/// What the master counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Cia402Diagnostics {
    /// Cycles started.
    pub cycles: u32,
    /// Operational cycles in which the law ran.
    pub commanded_cycles: u32,
    /// TPDOs missing at a cycle's end (TPDO1 or TPDO2 of a drive).
    pub missing_tpdos: u32,
    /// Second TPDOs of a drive within one cycle (dropped).
    pub duplicate_tpdos: u32,
    /// EMCY frames received (error reset included).
    pub emcy_frames: u32,
    /// Frames that are none of ours (other identifiers, unparsable, unexpected SDO answers).
    pub unexpected_frames: u32,
    /// Torques clamped at the drive's max torque.
    pub saturated_torques: u32,
    /// Frames lost because the queue was full.
    pub tx_dropped: u32,
    /// Frames the controller displaced to send ours (queued again).
    pub tx_displaced: u32,
    /// Frames the controller refused.
    pub tx_errors: u32,
}

/// What the master keeps of one drive.
#[derive(Debug, Clone, Copy, Default)]
struct DriveState {
    /// Its boot-up message came (after the master's reset).
    booted: bool,
    /// This step's SDO request went out.
    asked: bool,
    /// This step's SDO answer.
    answer: Option<SdoResponse>,
    /// This cycle's TPDO1: statusword, torque actual.
    tpdo1: Option<(u16, i16)>,
    /// This cycle's TPDO2: position, velocity (increments).
    tpdo2: Option<(i32, i32)>,
    /// The velocity of the last TPDO2 taken, increments/s: the damping path's target velocity.
    velocity_inc_s: i32,
    statusword: u16,
    prev_cw: u16,
    /// Radians per increment (from 0x608F).
    increments: u32,
    revolutions: u32,
    /// Cycles since its last heartbeat.
    heartbeat_age: u32,
    emcy: Option<u16>,
}

/// The damping path's velocity gains, µN·m·s/rad: the law's velocity-gain diagonal at the
/// reference's joint posture, at rest, times `fraction_permille` / 1000, rounded down (0 where the
/// law gives none).
fn velocity_gains<S: RealField + Copy + Real, const N: usize>(
    controller: &Controller<S, N>,
    reference: &Reference<S, N>,
    fraction_permille: u16,
) -> Result<[u32; N], LawError> {
    let mut data = KinData::default();
    // Filled in place (a returned value would be a second copy on the stack).
    let mut terms = Terms::zeroed();
    terms.update(
        controller.model(),
        &mut data,
        &reference.q_rad,
        &SVector::<S, N>::zeros(),
        controller.robustness.as_ref(),
    )?;
    // In S throughout: no f64 (soft-float on an MCU without it) in the master.
    let f = <S as Real>::from_i64(i64::from(fraction_permille.min(1000))) / <S as Real>::from_i64(1000);
    let d = controller.local_damping(&terms, f)?;
    let mut out = [0u32; N];
    for (o, dj) in out.iter_mut().zip(d.iter()) {
        let x = *dj * <S as Real>::from_i64(1_000_000);
        *o = if x.is_finite() && x > S::zero() { u32::try_from(x.trunc_i64()).unwrap_or(u32::MAX) } else { 0 };
    }
    Ok(out)
}

/// The CiA 402 profile's part of the master ([`Cia402Master`]): the drives and what it keeps of
/// each, the bring-up position, SYNC and heartbeat counters, the next torques, the scales.
#[derive(Debug)]
pub struct Cia402<S: RealField + Copy + Real, const N: usize> {
    config: Cia402Config,
    drives: [Cia402Drive; N],
    state: [DriveState; N],
    /// Where bring-up is (`WaitBoot`, `Configure` or `Enable`).
    bring: Cia402Phase,
    waited: u8,
    sync_counter: u8,
    heartbeat_cycles: u32,
    /// The next cycle's target torques (torque offsets on the damping path), per mille.
    commands: [i16; N],
    /// The drives' velocity gains on the damping path, µN·m·s/rad (the law's diagonal at the
    /// configured reference, times the fraction), or why there are none.
    velocity_gains: Result<[u32; N], LawError>,
    /// Per drive, computed once its encoder is read: radians per increment, per mille per N·m, the
    /// max torque in per mille (the cycle converts in `S`, without f64 on an MCU without it).
    scales: [(S, S, S); N],
    /// When the last TPDOs were taken (an operational cycle's deadline), µs.
    last_sample_us: Option<u64>,
    /// The time since the last sample at this deadline, s (the plausibility of a position).
    period_s: S,
    /// The gains were checked and the law ran at the measured pose: the 402 walk may go on.
    walk: bool,
    /// The profile's own counters (the shared ones are the core's).
    diag: Cia402Diagnostics,
    /// In an SS1 that keeps the load ([`Cia402Config::stop_holds_load`]): the pose latched at the
    /// stop, the hold's gains there and the affected joint (N: none).
    ss1: Option<Latched<S, N>>,
    /// In that SS1, the drives sent quick stop from its start (bit k: the affected one, any out
    /// of operation enabled); never enabled again.
    quick: u32,
}

/// The CiA 402 master for N drives (one per joint).
pub type Cia402Master<S, const N: usize> = BusMaster<Cia402<S, N>, S, N>;

/// The CiA 402 master's frame queue.
type Queue = FrameQueue<48>;

impl<S: RealField + Copy + Real, const N: usize> BusMaster<Cia402<S, N>, S, N> {
    /// A master for `drives` (drive `j` drives joint `j`), not yet started.
    pub fn new(
        controller: Controller<S, N>,
        reference: Reference<S, N>,
        config: Cia402Config,
        drives: [Cia402Drive; N],
    ) -> Self {
        let velocity_gains = if config.damping_path {
            velocity_gains(&controller, &reference, config.damping_fraction_permille)
        } else {
            Ok([0; N])
        };
        let profile = Cia402 {
            velocity_gains,
            config,
            drives,
            state: [DriveState::default(); N],
            bring: Cia402Phase::WaitBoot { cycles: 0 },
            waited: 0,
            sync_counter: 0,
            heartbeat_cycles: 0,
            commands: [0; N],
            scales: [(S::zero(), S::zero(), S::zero()); N],
            last_sample_us: None,
            period_s: S::zero(),
            walk: false,
            diag: Cia402Diagnostics::default(),
            ss1: None,
            quick: 0,
        };
        // Quick stop for `stop_cycles`, then disable voltage.
        let stop_cycles = Some(config.stop_cycles);
        Self::with_profile(
            controller,
            reference,
            profile,
            Queue::new(),
            Sequence { hold_cycles: config.hold_cycles, stop_cycles },
        )
    }

    /// Its controller.
    pub fn controller(&self) -> &Controller<S, N> {
        &self.core.controller
    }

    /// Its reference.
    pub fn reference(&self) -> &Reference<S, N> {
        &self.core.reference
    }

    /// Its settings.
    pub fn config(&self) -> Cia402Config {
        self.profile.config
    }

    /// Its drives.
    pub fn drives(&self) -> [Cia402Drive; N] {
        self.profile.drives
    }

    /// On the damping path, the velocity gains it writes to the drives (0x2000), µN·m·s/rad; all
    /// 0 in cyclic synchronous torque.
    pub fn velocity_gains_unm_s(&self) -> [u32; N] {
        self.profile.velocity_gains.unwrap_or([0; N])
    }

    /// The last valid position and speed of each joint.
    pub fn last_valid(&self) -> &[Option<(S, S)>; N] {
        &self.core.last_valid
    }
}

impl<S: RealField + Copy + Real, const N: usize> Cia402<S, N> {
    /// The mode it runs the drives in.
    fn mode(&self) -> Mode {
        if self.config.damping_path {
            Mode::CyclicVelocity
        } else {
            Mode::CyclicTorque
        }
    }

    fn queue(core: &mut Core<S, N, Queue>, id: u16, payload: &[u8]) {
        if let Some(f) = RawFrame::new_standard(id, payload, false, false) {
            core.push(f);
        }
    }

    fn node(&self, k: usize) -> u8 {
        self.drives.get(k).map_or(0, |d| d.node)
    }

    /// Drive `k`'s RPDO1: the controlword and the torque (the torque offset and the target
    /// velocity on the damping path).
    fn rpdo1(&mut self, core: &mut Core<S, N, Queue>, k: usize, cw: u16, torque_permille: i16, velocity_inc_s: i32) {
        let [c0, c1] = cw.to_le_bytes();
        let [t0, t1] = torque_permille.to_le_bytes();
        let id = 0x200 + u16::from(self.node(k));
        if self.config.damping_path {
            let [v0, v1, v2, v3] = velocity_inc_s.to_le_bytes();
            Self::queue(core, id, &[c0, c1, v0, v1, v2, v3, t0, t1]);
        } else {
            Self::queue(core, id, &[c0, c1, t0, t1]);
        }
        if let Some(s) = self.state.get_mut(k) {
            s.prev_cw = cw;
        }
    }

    fn sync(&mut self, core: &mut Core<S, N, Queue>) {
        self.sync_counter = SyncRepr::next(self.sync_counter, MAX_COUNTER);
        let (b, n) = SyncRepr { counter: Some(self.sync_counter) }.emit();
        Self::queue(core, 0x080, b.get(..n).unwrap_or(&[]));
    }

    /// EMCY and heartbeats: the reason to stop, if any (not the drive of `skip`: in the hold,
    /// the affected one).
    fn watch(&self, skip: Option<usize>) -> Option<Cia402Stop> {
        let limit = (u32::from(self.config.heartbeat_ms) * 3000 / self.config.period_us.max(1)).max(3);
        for (k, s) in self.state.iter().enumerate() {
            if skip == Some(k) {
                continue;
            }
            let node = self.node(k);
            if let Some(code) = s.emcy {
                return Some(Cia402Stop::Emcy { node, code });
            }
            if self.config.heartbeat_ms > 0 && s.heartbeat_age > limit {
                return Some(Cia402Stop::MissingHeartbeat { node });
            }
        }
        None
    }

    /// Radians per increment of drive `k`.
    fn rad_per_inc(&self, k: usize) -> S {
        self.scales.get(k).map_or_else(S::zero, |x| x.0)
    }

    /// Drive `k`'s TPDO2 as a joint state (and its velocity kept as the damping path's target).
    fn take(&mut self, k: usize) -> Option<(S, S)> {
        let r = self.rad_per_inc(k);
        let (p, v) = self.state.get(k).and_then(|s| s.tpdo2)?;
        if let Some(s) = self.state.get_mut(k) {
            s.velocity_inc_s = v;
        }
        Some((<S as Real>::from_i64(i64::from(p)) * r, <S as Real>::from_i64(i64::from(v)) * r))
    }

    /// Whether drive `k`'s position `p` (increments) is one the joint cannot have reached since
    /// the last sample (twice its speed limit over the time since, and the hold): not this cycle's.
    fn implausible(&self, core: &Core<S, N, Queue>, k: usize, p: i32) -> bool {
        let (Some(Some((q_last, _))), Some(j)) = (core.last_valid.get(k), core.controller.model().joints.get(k)) else {
            return false;
        };
        let held = core.held.get(k).copied().unwrap_or(0);
        let q = <S as Real>::from_i64(i64::from(p)) * self.rad_per_inc(k);
        let most = j.velocity_limit_rad_s * self.period_s * <S as Real>::from_i64(2 * (i64::from(held) + 1))
            + <S as Real>::from_i64(1) / <S as Real>::from_i64(1000);
        (q - *q_last).abs() > most
    }

    /// The SS1 that keeps the load, at a stop `why` ([`Cia402Config::stop_holds_load`]): latches
    /// every joint's last valid position and the hold's gains there, the affected drive quick
    /// stopped; the first torques at once. Nothing when it is off, before operation (nothing is
    /// enabled), without a valid state of every joint, or when the gains cannot be sized.
    #[cold]
    #[inline(never)]
    fn enter_ss1(&mut self, core: &mut Core<S, N, Queue>, why: &Cia402Stop) {
        self.ss1 = None;
        self.quick = 0;
        let held = match core.stage {
            Stage::Holding { .. } => core.latched.map_or(0, |l| l.affected),
            Stage::Operational => 0,
            _ => return,
        };
        if !self.config.stop_holds_load || core.last_valid.iter().any(Option::is_none) {
            return;
        }
        let q_hold_rad = core.measured().q_rad;
        let Ok(full) = HoldGains::for_arm(core.controller.model(), &mut core.data, &q_hold_rad) else { return };
        let joint = self.joint_of(why).map_or(N, usize::from);
        self.quick = held | if joint < N { bit(joint) } else { 0 };
        // The quick-stopped drives' joints are the hold's affected ones: the others' spring and
        // damper sized with them free (`HoldGains::without`).
        let Ok(gains) = full.without(self.quick) else { return };
        self.ss1 = Some(Latched {
            joint,
            affected: self.quick,
            q_hold_rad,
            gains,
            mass_kg_m2: full.mass_kg_m2,
            drives: [AffectedDrive::StopAndBrake; N],
            saturated: [0; N],
        });
        self.ss1_torques(core);
    }

    /// In the SS1 that keeps the load, at the start of a cycle: this cycle's TPDO2s of the drives
    /// not quick stopped as their joints' last valid states (an implausible or missing one: the
    /// last stays), a drive out of operation enabled quick stopped from now on, and the hold's
    /// torques as the next commands. A hold that cannot be computed ends it (quick stop for all).
    #[cold]
    #[inline(never)]
    fn ss1_torques(&mut self, core: &mut Core<S, N, Queue>) {
        let Some(l) = self.ss1 else { return };
        for k in 0..N {
            let s = self.state.get(k).copied().unwrap_or_default();
            if s.tpdo1.is_some_and(|(sw, _)| State::from_statusword(sw) != Some(State::OperationEnabled)) {
                self.quick |= bit(k);
            }
            if self.quick & bit(k) != 0 {
                continue;
            }
            if let Some((p, _)) = s.tpdo2 {
                if !self.implausible(core, k, p) {
                    if let (Some(v), Some(slot)) = (self.take(k), core.last_valid.get_mut(k)) {
                        *slot = Some(v);
                    }
                }
            }
        }
        let m = core.measured();
        let ok = match hold_command(core.controller.model(), &mut core.data, &l, &m.q_rad, &m.qd_rad_s) {
            Ok(cmd) => self.encode(core, &cmd, None, &m).is_ok(),
            Err(_) => false,
        };
        if !ok {
            self.ss1 = None;
            self.commands = [0; N];
        }
    }

    /// Every drive's TPDO2 as its joint's last valid state.
    fn take_all(&mut self, core: &mut Core<S, N, Queue>) {
        for k in 0..N {
            if let (Some(v), Some(slot)) = (self.take(k), core.last_valid.get_mut(k)) {
                *slot = Some(v);
            }
        }
    }
}

impl<S: RealField + Copy + Real, const N: usize> Profile<S, N> for Cia402<S, N> {
    type Queue = Queue;
    type Phase = Cia402Phase;
    type Stop = Cia402Stop;
    type Diagnostics = Cia402Diagnostics;

    fn phase_of(&self, stage: Stage) -> Cia402Phase {
        match stage {
            Stage::BringUp => self.bring,
            Stage::Operational => Cia402Phase::Operational,
            Stage::Stopping { cycles } => Cia402Phase::SafeStop { cycles },
            Stage::Holding { .. } => Cia402Phase::SafeStop { cycles: 0 },
            Stage::Stopped => Cia402Phase::Stopped,
            Stage::Failed => Cia402Phase::Failed,
        }
    }

    fn stop_for(&self, anomaly: Anomaly) -> Cia402Stop {
        match anomaly {
            Anomaly::MissingReply { joint } => Cia402Stop::MissingTpdo { node: self.node(usize::from(joint)) },
            Anomaly::Limit { joint } => Cia402Stop::Limit { joint },
            Anomaly::Law(e) => Cia402Stop::Law(e),
            Anomaly::GainCheck => Cia402Stop::GainCheck,
            Anomaly::Requested | Anomaly::EmergencyStopInput => Cia402Stop::Requested,
        }
    }

    fn joint_of(&self, why: &Cia402Stop) -> Option<u8> {
        match *why {
            Cia402Stop::MissingTpdo { node }
            | Cia402Stop::DriveState { node, .. }
            | Cia402Stop::Emcy { node, .. }
            | Cia402Stop::MissingHeartbeat { node }
            | Cia402Stop::Implausible { node } => {
                (0..N).find(|k| self.node(*k) == node).and_then(|k| u8::try_from(k).ok())
            }
            Cia402Stop::Limit { joint } => Some(joint),
            _ => None,
        }
    }

    /// Quick stop for the affected drive alone ([`Profile::send_commands`] in the hold): its
    /// drive brakes it to rest, then holds its brake.
    fn hold_affected(&mut self, _core: &mut Core<S, N, Queue>, _hold: &AffectedHold<S>) -> AffectedDrive {
        AffectedDrive::StopAndBrake
    }

    fn diagnostics(&self, core: &Core<S, N, Queue>) -> Cia402Diagnostics {
        let c = core.counts;
        Cia402Diagnostics {
            commanded_cycles: c.commanded_cycles as u32,
            missing_tpdos: c.missing_replies as u32,
            tx_dropped: c.tx_dropped as u32,
            tx_displaced: c.tx_displaced as u32,
            tx_errors: c.tx_errors as u32,
            ..self.diag
        }
    }

    fn damping_fraction(&self) -> Option<S> {
        // The drives' damping is their velocity gain, set at bring-up: the law runs undamped.
        None
    }

    fn handle_frame(&mut self, _core: &mut Core<S, N, Queue>, _now_us: u64, f: &RawFrame) -> Option<Cia402Stop> {
        if f.is_extended() || f.fd() {
            self.diag.unexpected_frames += 1;
            return None;
        }
        let Some(cob) = CobId::classify(f.raw_id() as u16) else {
            self.diag.unexpected_frames += 1;
            return None;
        };
        let Some(k) = (0..N).find(|k| self.node(*k) == cob.node) else {
            // Our own SYNC and NMT (a loop-back), other nodes' traffic.
            let ours = matches!(cob.function, Function::Sync | Function::Nmt)
                || (cob.function == Function::Heartbeat && cob.node == self.config.master_node);
            if !ours {
                self.diag.unexpected_frames += 1;
            }
            return None;
        };
        let d = f.payload();
        let le16 = |i: usize| d.get(i..i + 2).and_then(|b| <[u8; 2]>::try_from(b).ok()).map(u16::from_le_bytes);
        let le32 = |i: usize| d.get(i..i + 4).and_then(|b| <[u8; 4]>::try_from(b).ok()).map(u32::from_le_bytes);
        let s = self.state.get_mut(k)?;
        match cob.function {
            Function::SdoTx => match SdoResponse::parse(d) {
                Some(r) if s.answer.is_none() => s.answer = Some(r),
                _ => self.diag.unexpected_frames += 1,
            },
            Function::Tpdo(1) => match (le16(0), le16(2), d.len()) {
                (Some(sw), Some(t), 5) => {
                    if s.tpdo1.is_some() {
                        self.diag.duplicate_tpdos += 1;
                    } else {
                        s.tpdo1 = Some((sw, t as i16));
                        s.statusword = sw;
                    }
                }
                _ => self.diag.unexpected_frames += 1,
            },
            Function::Tpdo(2) => match (le32(0), le32(4), d.len()) {
                (Some(p), Some(v), 8) => {
                    if s.tpdo2.is_some() {
                        self.diag.duplicate_tpdos += 1;
                    } else {
                        s.tpdo2 = Some((p as i32, v as i32));
                    }
                }
                _ => self.diag.unexpected_frames += 1,
            },
            Function::Emcy => match EmcyRepr::parse(d) {
                Some(e) => {
                    self.diag.emcy_frames += 1;
                    if !e.is_reset() {
                        s.emcy = Some(e.error_code);
                    }
                }
                None => self.diag.unexpected_frames += 1,
            },
            Function::Heartbeat => match parse_heartbeat(d) {
                Some(h) => {
                    s.heartbeat_age = 0;
                    if h == NmtState::BootUp {
                        s.booted = true;
                    }
                }
                None => self.diag.unexpected_frames += 1,
            },
            // Our own RPDOs and SDO requests (a loop-back).
            Function::Rpdo(_) | Function::SdoRx => {}
            _ => self.diag.unexpected_frames += 1,
        }
        None
    }

    fn begin_cycle(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64) -> Result<bool, Cia402Stop> {
        self.diag.cycles += 1;
        if self.ss1.is_some() && matches!(core.stage, Stage::Stopping { .. }) {
            // The last cycle's TPDOs, before they are cleared: the SS1's hold.
            self.ss1_torques(core);
        }
        for s in &mut self.state {
            s.tpdo1 = None;
            s.tpdo2 = None;
            s.heartbeat_age = s.heartbeat_age.saturating_add(1);
        }
        // The master's heartbeat, which the drives watch from bring-up on.
        let hb_cycles = (u32::from(self.config.heartbeat_ms) * 1000 / self.config.period_us.max(1)).max(1);
        self.heartbeat_cycles += 1;
        if self.heartbeat_cycles >= hb_cycles && core.stage != Stage::Failed {
            self.heartbeat_cycles = 0;
            Self::queue(core, 0x700 + u16::from(self.config.master_node), &[NmtState::Operational as u8]);
        }
        Ok(true)
    }

    fn bringup_start(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64) {
        self.bringup_frames(core);
    }

    fn bringup_end(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64) -> BringUp<Cia402Stop> {
        match self.bring {
            Cia402Phase::WaitBoot { cycles } => self.end_boot(cycles),
            Cia402Phase::Configure { step } => self.end_configure(core, step),
            Cia402Phase::Enable { cycles } => self.end_enable(core, cycles),
            _ => BringUp::Stay,
        }
    }

    /// The commands; in the hold, quick stop for the affected drive.
    fn send_commands(&mut self, core: &mut Core<S, N, Queue>) {
        self.sync(core);
        let held = match core.stage {
            Stage::Holding { joint } => Some(usize::from(joint)),
            _ => None,
        };
        for k in 0..N {
            if held == Some(k) {
                self.rpdo1(core, k, command::QUICK_STOP, 0, 0);
                continue;
            }
            let t = self.commands.get(k).copied().unwrap_or(0);
            let v = self.state.get(k).map_or(0, |s| s.velocity_inc_s);
            self.rpdo1(core, k, command::ENABLE_OPERATION, t, v);
        }
    }

    /// Quick stop; in the SS1 that keeps the load, its first half the hold's torques to the
    /// drives not quick stopped.
    fn send_stop(&mut self, core: &mut Core<S, N, Queue>) {
        self.sync(core);
        let holding = match core.stage {
            Stage::Stopping { cycles } => self.ss1.is_some() && cycles < self.config.stop_cycles / 2,
            _ => false,
        };
        for k in 0..N {
            if holding && self.quick & bit(k) == 0 {
                let t = self.commands.get(k).copied().unwrap_or(0);
                let v = self.state.get(k).map_or(0, |s| s.velocity_inc_s);
                self.rpdo1(core, k, command::ENABLE_OPERATION, t, v);
            } else {
                self.rpdo1(core, k, command::QUICK_STOP, 0, 0);
            }
        }
    }

    fn send_stopped(&mut self, core: &mut Core<S, N, Queue>) {
        self.sync(core);
    }

    fn check_replies_before(&mut self, core: &mut Core<S, N, Queue>, now_us: u64) -> Result<(), Cia402Stop> {
        let skip = match core.stage {
            Stage::Holding { joint } => Some(usize::from(joint)),
            _ => None,
        };
        if let Some(why) = self.watch(skip) {
            return Err(why);
        }
        // The time since the last sample (a period, or more after a late cycle in real time).
        let dt_us = self
            .last_sample_us
            .map_or(u64::from(self.config.period_us), |t| now_us.saturating_sub(t))
            .max(u64::from(self.config.period_us))
            .min(1_000_000_000);
        self.last_sample_us = Some(now_us);
        self.period_s = <S as Real>::from_i64(dt_us as i64) / <S as Real>::from_i64(1_000_000);
        Ok(())
    }

    #[inline]
    fn joint_reply(&mut self, core: &mut Core<S, N, Queue>, k: usize) -> Reply<S, Cia402Stop> {
        let node = self.node(k);
        let s = self.state.get(k).copied().unwrap_or_default();
        let (Some((sw, _)), Some((p, _))) = (s.tpdo1, s.tpdo2) else { return Reply::Missing };
        if State::from_statusword(sw) != Some(State::OperationEnabled) {
            return Reply::Stop(Cia402Stop::DriveState { node, statusword: sw });
        }
        if self.implausible(core, k, p) {
            return Reply::Stop(Cia402Stop::Implausible { node });
        }
        match self.take(k) {
            Some((q, qd)) => Reply::State(q, qd),
            None => Reply::Missing,
        }
    }

    fn encode(
        &mut self,
        _core: &mut Core<S, N, Queue>,
        c: &Command<S, N>,
        _local: Option<&SVector<S, N>>,
        _m: &Measured<S, N>,
    ) -> Result<(), Cia402Stop> {
        let mut next = [0i16; N];
        for (k, slot) in next.iter_mut().enumerate() {
            let (_, per_nm, max) = self.scales.get(k).copied().unwrap_or((S::zero(), S::zero(), S::zero()));
            let x = c.torque_nm.get(k).copied().unwrap_or_else(S::zero) * per_nm;
            if !x.finite() {
                return Err(Cia402Stop::Law(LawError::NonFiniteOutput));
            }
            // Rounded to the nearest per mille, saturated at the drive's max torque.
            let clamped = x.max(-max).min(max);
            self.diag.saturated_torques += u32::from(clamped != x);
            *slot = clamped.round_i64().clamp(-i64::from(i16::MAX), i64::from(i16::MAX)) as i16;
        }
        self.commands = next;
        Ok(())
    }

    fn enter_stop(&mut self, core: &mut Core<S, N, Queue>, why: &Cia402Stop) -> bool {
        self.commands = [0; N];
        self.enter_ss1(core, why);
        true
    }

    fn send_final(&mut self, core: &mut Core<S, N, Queue>) {
        self.ss1 = None;
        for k in 0..N {
            self.rpdo1(core, k, command::DISABLE_VOLTAGE, 0, 0);
        }
    }
}
