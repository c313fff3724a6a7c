//! The bus master on the CiA 402 profile (`docs/cia402.md` §11): the same controller and law as
//! [`super::Master`], over CiA 402 servo drives on CANopen in cyclic synchronous torque. A state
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
//!
//! **The damping path** ([`Cia402Config::damping_path`], `docs/cia402.md` §17): CST has no damping
//! term, so the drives run cyclic synchronous velocity instead, `τ = K_v (v_target − v) + offset`
//! in their own fast loop. RPDO1 carries the controlword, the target velocity (the velocity of the
//! drive's last TPDO2, as it came) and the law's torque in the torque offset (0x60B2): at the
//! sample drive and law agree, and between samples the drive damps the change of speed with its
//! velocity gain `K_v` (0x2000, written at bring-up: the law's velocity-gain diagonal at the
//! configured reference pose, times the fraction). Bring-up checks CSV in 0x6502 and the mode
//! display 9 instead of CST.

use armbus_protocol::canopen::cia402::{
    controlword_towards, mapping_entry, objects as o, supported_mode_bit, Mode, Object, State, PROFILE_402,
};
use armbus_protocol::canopen::emcy::EmcyRepr;
use armbus_protocol::canopen::nmt::{parse_heartbeat, NmtCommand, NmtRepr, NmtState};
use armbus_protocol::canopen::sdo::{Address, Data, SdoRequest, SdoResponse};
use armbus_protocol::canopen::sync::{SyncRepr, MAX_COUNTER};
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::{fixed::Real, RawFrame};
use heapless::Deque;
use nalgebra::{RealField, SVector};

use crate::bus::CanBus;
use crate::kinematics::Data as KinData;
use crate::law::{Controller, LawError, Measured, Reference, Terms};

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

/// One bring-up step: read an object (and check it), or write a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Read an object (a reference: the steps' tables stay small in flash).
    Read(&'static Object),
    /// Write the value the master computes for the object and node.
    Write(Address, Value, u8),
}

/// A value written at bring-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Value {
    /// A constant.
    Const(u32),
    /// A COB-ID base + node, with the invalid bit or not.
    Cob(u16, bool),
    /// A mapping entry.
    Map(&'static Object),
    /// The drive's heartbeat period.
    Heartbeat,
    /// The consumer heartbeat of the master (three master periods).
    Consumer,
    /// The cycle period.
    Period,
    /// The max torque of the joint, per mille.
    MaxTorque,
    /// The drive's velocity gain, µN·m·s/rad (the damping path).
    VelocityGain,
}

const fn a(index: u16, sub: u8) -> Address {
    Address { index, sub }
}

const fn w(index: u16, sub: u8, v: Value, len: u8) -> Step {
    Step::Write(a(index, sub), v, len)
}

/// The first bring-up steps of both paths: the checks.
static CHECKS: [Step; 5] = [
    Step::Read(&o::DEVICE_TYPE),
    Step::Read(&o::SUPPORTED_MODES),
    Step::Read(&o::RATED_TORQUE),
    Step::Read(&o::ENCODER_INCREMENTS),
    Step::Read(&o::ENCODER_REVOLUTIONS),
];

/// RPDO1 in cyclic synchronous torque: controlword + target torque, applied on arrival (type 255).
static RPDO_CST: [Step; 7] = [
    w(0x1400, 1, Value::Cob(0x200, true), 4),
    w(0x1600, 0, Value::Const(0), 1),
    w(0x1600, 1, Value::Map(&o::CONTROLWORD), 4),
    w(0x1600, 2, Value::Map(&o::TARGET_TORQUE), 4),
    w(0x1600, 0, Value::Const(2), 1),
    w(0x1400, 2, Value::Const(255), 1),
    w(0x1400, 1, Value::Cob(0x200, false), 4),
];

/// RPDO1 on the damping path: controlword + target velocity + torque offset, applied on arrival.
static RPDO_CSV: [Step; 8] = [
    w(0x1400, 1, Value::Cob(0x200, true), 4),
    w(0x1600, 0, Value::Const(0), 1),
    w(0x1600, 1, Value::Map(&o::CONTROLWORD), 4),
    w(0x1600, 2, Value::Map(&o::TARGET_VELOCITY), 4),
    w(0x1600, 3, Value::Map(&o::TORQUE_OFFSET), 4),
    w(0x1600, 0, Value::Const(3), 1),
    w(0x1400, 2, Value::Const(255), 1),
    w(0x1400, 1, Value::Cob(0x200, false), 4),
];

/// The TPDOs and the watchdogs, the same on both paths.
static TPDOS: [Step; 19] = [
    // TPDO1: statusword + torque actual + mode display, every SYNC.
    w(0x1800, 1, Value::Cob(0x180, true), 4),
    w(0x1A00, 0, Value::Const(0), 1),
    w(0x1A00, 1, Value::Map(&o::STATUSWORD), 4),
    w(0x1A00, 2, Value::Map(&o::TORQUE_ACTUAL), 4),
    w(0x1A00, 3, Value::Map(&o::MODES_DISPLAY), 4),
    w(0x1A00, 0, Value::Const(3), 1),
    w(0x1800, 2, Value::Const(1), 1),
    w(0x1800, 1, Value::Cob(0x180, false), 4),
    // TPDO2: position + velocity actual, every SYNC.
    w(0x1801, 1, Value::Cob(0x280, true), 4),
    w(0x1A01, 0, Value::Const(0), 1),
    w(0x1A01, 1, Value::Map(&o::POSITION_ACTUAL), 4),
    w(0x1A01, 2, Value::Map(&o::VELOCITY_ACTUAL), 4),
    w(0x1A01, 0, Value::Const(2), 1),
    w(0x1801, 2, Value::Const(1), 1),
    w(0x1801, 1, Value::Cob(0x280, false), 4),
    w(0x1017, 0, Value::Heartbeat, 2),
    w(0x1016, 1, Value::Consumer, 4),
    w(0x1006, 0, Value::Period, 4),
    w(0x6072, 0, Value::MaxTorque, 2),
];

/// The last steps in cyclic synchronous torque: target torque 0, the mode, read back.
static TAIL_CST: [Step; 3] = [
    w(0x6071, 0, Value::Const(0), 2),
    w(0x6060, 0, Value::Const(Mode::CyclicTorque as u32), 1),
    Step::Read(&o::MODES_DISPLAY),
];

/// The last steps of the damping path: the velocity gain, zero offset and velocity, the mode.
static TAIL_CSV: [Step; 5] = [
    w(o::VELOCITY_GAIN.index, o::VELOCITY_GAIN.sub, Value::VelocityGain, 4),
    w(0x60B2, 0, Value::Const(0), 2),
    w(0x60FF, 0, Value::Const(0), 4),
    w(0x6060, 0, Value::Const(Mode::CyclicVelocity as u32), 1),
    Step::Read(&o::MODES_DISPLAY),
];

/// The bring-up steps in cyclic synchronous torque, for every drive in step (one SDO per drive
/// per cycle), as the parts both paths share.
static STEPS: [&[Step]; 4] = [&CHECKS, &RPDO_CST, &TPDOS, &TAIL_CST];

/// The bring-up steps of the damping path (cyclic synchronous velocity with the torque offset).
static STEPS_CSV: [&[Step]; 4] = [&CHECKS, &RPDO_CSV, &TPDOS, &TAIL_CSV];

/// Step `i` of the parts `parts`, one after the other.
fn step_of(parts: &[&[Step]], i: usize) -> Option<Step> {
    let mut i = i;
    for p in parts {
        match p.get(i) {
            Some(s) => return Some(*s),
            None => i -= p.len(),
        }
    }
    None
}

/// Number of bring-up steps in cyclic synchronous torque.
pub const CONFIG_STEPS: u8 = (CHECKS.len() + RPDO_CST.len() + TPDOS.len() + TAIL_CST.len()) as u8;

/// Number of bring-up steps on the damping path.
pub const CONFIG_STEPS_CSV: u8 = (CHECKS.len() + RPDO_CSV.len() + TPDOS.len() + TAIL_CSV.len()) as u8;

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
    held: u8,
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

/// The CiA 402 master for N drives (one per joint).
#[derive(Debug)]
pub struct Cia402Master<S: RealField + Copy + Real, const N: usize> {
    controller: Controller<S, N>,
    reference: Reference<S, N>,
    config: Cia402Config,
    drives: [Cia402Drive; N],
    state: [DriveState; N],
    data: KinData<S, N>,
    terms: Terms<S, N>,
    phase: Cia402Phase,
    stop: Option<Cia402Stop>,
    outbox: Deque<RawFrame, 48>,
    waited: u8,
    sync_counter: u8,
    heartbeat_cycles: u32,
    last_valid: [Option<(S, S)>; N],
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
    /// The gains were checked and the law ran at the measured pose: the 402 walk may go on.
    walk: bool,
    diag: Cia402Diagnostics,
}

impl<S: RealField + Copy + Real, const N: usize> Cia402Master<S, N> {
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
        Self {
            velocity_gains,
            controller,
            reference,
            config,
            drives,
            state: [DriveState::default(); N],
            data: KinData::default(),
            terms: Terms::zeroed(),
            phase: Cia402Phase::WaitBoot { cycles: 0 },
            stop: None,
            outbox: Deque::new(),
            waited: 0,
            sync_counter: 0,
            heartbeat_cycles: 0,
            last_valid: [None; N],
            commands: [0; N],
            scales: [(S::zero(), S::zero(), S::zero()); N],
            last_sample_us: None,
            walk: false,
            diag: Cia402Diagnostics::default(),
        }
    }

    /// Its controller.
    pub fn controller(&self) -> &Controller<S, N> {
        &self.controller
    }

    /// Its reference.
    pub fn reference(&self) -> &Reference<S, N> {
        &self.reference
    }

    /// Its settings.
    pub fn config(&self) -> Cia402Config {
        self.config
    }

    /// Its drives.
    pub fn drives(&self) -> [Cia402Drive; N] {
        self.drives
    }

    /// Where it is.
    pub fn phase(&self) -> Cia402Phase {
        self.phase
    }

    /// Why it stopped, if it did.
    pub fn stop_reason(&self) -> Option<Cia402Stop> {
        self.stop
    }

    /// Its counters.
    pub fn diagnostics(&self) -> Cia402Diagnostics {
        self.diag
    }

    /// On the damping path, the velocity gains it writes to the drives (0x2000), µN·m·s/rad; all
    /// 0 in cyclic synchronous torque.
    pub fn velocity_gains_unm_s(&self) -> [u32; N] {
        self.velocity_gains.unwrap_or([0; N])
    }

    /// Bring-up step `i` of the master's path.
    fn step(&self, i: u8) -> Option<Step> {
        step_of(if self.config.damping_path { &STEPS_CSV } else { &STEPS }, usize::from(i))
    }

    /// Number of bring-up steps of the master's path.
    fn steps(&self) -> u8 {
        if self.config.damping_path {
            CONFIG_STEPS_CSV
        } else {
            CONFIG_STEPS
        }
    }

    /// The mode it runs the drives in.
    fn mode(&self) -> Mode {
        if self.config.damping_path {
            Mode::CyclicVelocity
        } else {
            Mode::CyclicTorque
        }
    }

    /// The last valid position and speed of each joint.
    pub fn last_valid(&self) -> &[Option<(S, S)>; N] {
        &self.last_valid
    }

    /// Stops as after an anomaly.
    pub fn request_stop(&mut self) {
        self.safe_stop(Cia402Stop::Requested);
    }

    fn queue(&mut self, id: u16, payload: &[u8]) {
        if let Some(f) = RawFrame::new_standard(id, payload, false, false) {
            if self.outbox.push_back(f).is_err() {
                self.diag.tx_dropped += 1;
            }
        }
    }

    fn node(&self, k: usize) -> u8 {
        self.drives.get(k).map_or(0, |d| d.node)
    }

    /// The max torque of joint `k`, per mille of its drive's rated torque (its model's limit capped
    /// at the drive's peak, rounded down, at least 1).
    fn max_torque_permille(&self, k: usize) -> u16 {
        let (rated, peak) = self.drives.get(k).map_or((1, 1), |d| (d.rated_torque_mnm.max(1), d.peak_permille.max(1)));
        let limit = self.controller.model().joints.get(k).map_or_else(S::zero, |j| j.torque_limit_nm);
        let pm = limit * <S as Real>::from_i64(1_000_000) / <S as Real>::from_i64(i64::from(rated));
        if pm.is_finite() && pm >= S::one() {
            let cap = i64::from(peak.min(i16::MAX as u16));
            u16::try_from(pm.trunc_i64().min(cap)).unwrap_or(1)
        } else {
            1
        }
    }

    fn value(&self, k: usize, v: Value) -> u32 {
        let node = u32::from(self.node(k));
        match v {
            Value::Const(x) => x,
            Value::Cob(base, invalid) => (u32::from(base) + node) | if invalid { 0x8000_0000 } else { 0 },
            Value::Map(obj) => mapping_entry(obj),
            Value::Heartbeat => u32::from(self.config.heartbeat_ms),
            Value::Consumer => {
                (u32::from(self.config.master_node) << 16) | (u32::from(self.config.heartbeat_ms) * 3).min(0xFFFF)
            }
            Value::Period => self.config.period_us,
            Value::MaxTorque => u32::from(self.max_torque_permille(k)),
            Value::VelocityGain => self.velocity_gains.ok().and_then(|g| g.get(k).copied()).unwrap_or(0),
        }
    }

    fn request(&self, k: usize, step: u8) -> Option<SdoRequest> {
        Some(match self.step(step)? {
            Step::Read(obj) => SdoRequest::Upload(a(obj.index, obj.sub)),
            Step::Write(at, v, len) => SdoRequest::Download(at, Data::of(self.value(k, v), len)),
        })
    }

    /// Drive `k`'s RPDO1: the controlword and the torque (the torque offset and the target
    /// velocity on the damping path).
    fn rpdo1(&mut self, k: usize, cw: u16, torque_permille: i16, velocity_inc_s: i32) {
        let [c0, c1] = cw.to_le_bytes();
        let [t0, t1] = torque_permille.to_le_bytes();
        let id = 0x200 + u16::from(self.node(k));
        if self.config.damping_path {
            let [v0, v1, v2, v3] = velocity_inc_s.to_le_bytes();
            self.queue(id, &[c0, c1, v0, v1, v2, v3, t0, t1]);
        } else {
            self.queue(id, &[c0, c1, t0, t1]);
        }
        if let Some(s) = self.state.get_mut(k) {
            s.prev_cw = cw;
        }
    }

    fn sync(&mut self) {
        self.sync_counter = SyncRepr::next(self.sync_counter, MAX_COUNTER);
        let (b, n) = SyncRepr { counter: Some(self.sync_counter) }.emit();
        self.queue(0x080, b.get(..n).unwrap_or(&[]));
    }

    /// The start of a control period at `now_us`: queues this cycle's frames.
    pub fn start_cycle(&mut self, _now_us: u64) {
        self.diag.cycles += 1;
        for s in &mut self.state {
            s.tpdo1 = None;
            s.tpdo2 = None;
            s.heartbeat_age = s.heartbeat_age.saturating_add(1);
        }
        // The master's heartbeat, which the drives watch from bring-up on.
        let hb_cycles = (u32::from(self.config.heartbeat_ms) * 1000 / self.config.period_us.max(1)).max(1);
        self.heartbeat_cycles += 1;
        if self.heartbeat_cycles >= hb_cycles && !matches!(self.phase, Cia402Phase::Failed) {
            self.heartbeat_cycles = 0;
            self.queue(0x700 + u16::from(self.config.master_node), &[NmtState::Operational as u8]);
        }
        match self.phase {
            Cia402Phase::WaitBoot { cycles: 0 } => {
                self.queue(0x000, &NmtRepr { command: NmtCommand::ResetCommunication, node: 0 }.emit());
            }
            Cia402Phase::WaitBoot { .. } => {}
            Cia402Phase::Configure { step } => {
                // One request per drive and step; the answer is waited for (not asked again).
                for k in 0..N {
                    if self.state.get(k).is_some_and(|s| s.asked) {
                        continue;
                    }
                    if let Some(r) = self.request(k, step) {
                        self.queue(0x600 + u16::from(self.node(k)), &r.emit());
                    }
                    if let Some(s) = self.state.get_mut(k) {
                        s.asked = true;
                    }
                }
            }
            Cia402Phase::Enable { .. } => {
                self.sync();
                for k in 0..N {
                    let s = self.state.get(k).copied().unwrap_or_default();
                    let state = State::from_statusword(s.statusword).unwrap_or(State::NotReadyToSwitchOn);
                    // Until the gains are checked at the measured pose, the drives stay disabled.
                    let cw = if self.walk {
                        controlword_towards(state, State::OperationEnabled, s.prev_cw).unwrap_or(s.prev_cw)
                    } else {
                        armbus_protocol::canopen::cia402::command::DISABLE_VOLTAGE
                    };
                    self.rpdo1(k, cw, 0, 0);
                }
            }
            Cia402Phase::Operational => {
                self.sync();
                for k in 0..N {
                    let t = self.commands.get(k).copied().unwrap_or(0);
                    let v = self.state.get(k).map_or(0, |s| s.velocity_inc_s);
                    self.rpdo1(k, 0x000F, t, v);
                }
            }
            Cia402Phase::SafeStop { .. } => {
                self.sync();
                for k in 0..N {
                    self.rpdo1(k, armbus_protocol::canopen::cia402::command::QUICK_STOP, 0, 0);
                }
            }
            Cia402Phase::Stopped => self.sync(),
            Cia402Phase::Failed => {}
        }
    }

    /// A frame from the bus.
    pub fn handle_frame(&mut self, _now_us: u64, f: &RawFrame) {
        if f.is_extended() || f.fd() {
            self.diag.unexpected_frames += 1;
            return;
        }
        let Some(cob) = CobId::classify(f.raw_id() as u16) else {
            self.diag.unexpected_frames += 1;
            return;
        };
        let Some(k) = (0..N).find(|k| self.node(*k) == cob.node) else {
            // Our own SYNC and NMT (a loop-back), other nodes' traffic.
            let ours = matches!(cob.function, Function::Sync | Function::Nmt)
                || (cob.function == Function::Heartbeat && cob.node == self.config.master_node);
            if !ours {
                self.diag.unexpected_frames += 1;
            }
            return;
        };
        let d = f.payload();
        let le16 = |i: usize| d.get(i..i + 2).and_then(|b| <[u8; 2]>::try_from(b).ok()).map(u16::from_le_bytes);
        let le32 = |i: usize| d.get(i..i + 4).and_then(|b| <[u8; 4]>::try_from(b).ok()).map(u32::from_le_bytes);
        let Some(s) = self.state.get_mut(k) else { return };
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
    }

    /// The end of the period at `now_us` (its deadline): checks the answers and TPDOs, runs the law.
    pub fn end_cycle(&mut self, now_us: u64) {
        match self.phase {
            Cia402Phase::WaitBoot { cycles } => self.end_boot(cycles),
            Cia402Phase::Configure { step } => self.end_configure(step),
            Cia402Phase::Enable { cycles } => self.end_enable(cycles),
            Cia402Phase::Operational => self.end_operational(now_us),
            Cia402Phase::SafeStop { cycles } => self.end_stop(cycles),
            Cia402Phase::Stopped | Cia402Phase::Failed => {}
        }
    }

    fn fail(&mut self, why: Cia402Stop) {
        self.stop = Some(why);
        self.phase = Cia402Phase::Failed;
    }

    fn end_boot(&mut self, cycles: u16) {
        if let Err(e) = self.velocity_gains {
            self.fail(Cia402Stop::Law(e));
            return;
        }
        if self.state.iter().all(|s| s.booted) {
            self.phase = Cia402Phase::Configure { step: 0 };
            return;
        }
        if cycles >= self.config.boot_cycles {
            let k = self.state.iter().position(|s| !s.booted).unwrap_or(0);
            self.fail(Cia402Stop::NoBoot { node: self.node(k) });
            return;
        }
        self.phase = Cia402Phase::WaitBoot { cycles: cycles + 1 };
    }

    fn end_configure(&mut self, step: u8) {
        let Some(want) = self.step(step) else { return };
        let addr = match want {
            Step::Read(obj) => a(obj.index, obj.sub),
            Step::Write(at, ..) => at,
        };
        if self.state.iter().any(|s| s.answer.is_none()) {
            self.waited = self.waited.saturating_add(1);
            if self.waited > self.config.answer_cycles {
                let k = self.state.iter().position(|s| s.answer.is_none()).unwrap_or(0);
                self.fail(Cia402Stop::NoAnswer { node: self.node(k), index: addr.index, sub: addr.sub });
            }
            return;
        }
        self.waited = 0;
        for k in 0..N {
            let node = self.node(k);
            let answer = self.state.get_mut(k).and_then(|s| {
                s.asked = false;
                s.answer.take()
            });
            let mismatch = Cia402Stop::Mismatch { node, index: addr.index, sub: addr.sub };
            match (want, answer) {
                (_, Some(SdoResponse::Abort(at, code))) if at == addr => {
                    self.fail(Cia402Stop::Abort { node, index: addr.index, sub: addr.sub, code });
                    return;
                }
                (Step::Write(..), Some(SdoResponse::Download(at))) if at == addr => {}
                (Step::Read(obj), Some(SdoResponse::Upload(at, v))) if at == addr => {
                    if !self.accept(k, obj, v.value()) {
                        self.fail(mismatch);
                        return;
                    }
                }
                _ => {
                    self.fail(mismatch);
                    return;
                }
            }
        }
        if step + 1 < self.steps() {
            self.phase = Cia402Phase::Configure { step: step + 1 };
        } else {
            self.compute_scales();
            self.queue(0x000, &NmtRepr { command: NmtCommand::Start, node: 0 }.emit());
            for s in &mut self.state {
                s.heartbeat_age = 0;
            }
            self.phase = Cia402Phase::Enable { cycles: 0 };
        }
    }

    /// Checks a value read at bring-up (and keeps the encoder's resolution).
    fn accept(&mut self, k: usize, obj: &Object, v: u32) -> bool {
        let rated = self.drives.get(k).map_or(0, |d| d.rated_torque_mnm);
        let mode = self.mode();
        let Some(s) = self.state.get_mut(k) else { return false };
        match (obj.index, obj.sub) {
            (0x1000, 0) => v & 0xFFFF == u32::from(PROFILE_402),
            (0x6502, 0) => v & supported_mode_bit(mode) != 0,
            (0x6076, 0) => v == rated && v > 0,
            (0x608F, 1) => {
                s.increments = v;
                v > 0
            }
            (0x608F, 2) => {
                s.revolutions = v;
                v > 0
            }
            (0x6061, 0) => v as u8 == mode as u8,
            _ => true,
        }
    }

    fn end_enable(&mut self, cycles: u16) {
        if let Some(why) = self.watch() {
            self.safe_stop(why);
            return;
        }
        if !self.walk {
            // The first cycle with every drive's TPDO2: the measured pose.
            if self.state.iter().all(|s| s.tpdo2.is_some()) {
                for k in 0..N {
                    self.take(k);
                }
                if let Err(why) = self.check_at_measured() {
                    self.fail(why);
                    return;
                }
                self.walk = true;
            }
            if cycles >= self.config.enable_cycles {
                self.fail(Cia402Stop::NotEnabled { node: self.node(0) });
                return;
            }
            self.phase = Cia402Phase::Enable { cycles: cycles + 1 };
            return;
        }
        let all = self
            .state
            .iter()
            .all(|s| s.tpdo1.is_some_and(|(sw, _)| State::from_statusword(sw) == Some(State::OperationEnabled)));
        if all && self.state.iter().all(|s| s.tpdo2.is_some()) {
            for k in 0..N {
                self.take(k);
            }
            self.phase = Cia402Phase::Operational;
            if self.config.hold_enabled_pose {
                let q = self.measured().q_rad;
                self.reference = Reference::hold(self.controller.model(), &mut self.data, &q);
            }
            self.command();
            return;
        }
        if cycles >= self.config.enable_cycles {
            let k = self
                .state
                .iter()
                .position(|s| State::from_statusword(s.statusword) != Some(State::OperationEnabled))
                .unwrap_or(0);
            self.safe_stop(Cia402Stop::NotEnabled { node: self.node(k) });
            return;
        }
        self.phase = Cia402Phase::Enable { cycles: cycles + 1 };
    }

    /// The gain check and one step of the law at the measured pose, before any drive is enabled.
    fn check_at_measured(&mut self) -> Result<(), Cia402Stop> {
        let how = super::EnableCheck {
            period_us: self.config.period_us,
            delayed: true,
            local_damping: self.config.damping_path,
            gain_check: self.config.gain_check,
            hold_measured_pose: self.config.hold_enabled_pose,
        };
        let (c, m) = (&self.controller, self.measured());
        super::check_before_enable(c, &mut self.data, &mut self.terms, &m, &self.reference, &how).map_err(|r| match r {
            super::Refusal::GainCheck => Cia402Stop::GainCheck,
            super::Refusal::Law(e) => Cia402Stop::Law(e),
        })
    }

    /// EMCY and heartbeats: the reason to stop, if any.
    fn watch(&self) -> Option<Cia402Stop> {
        let limit = (u32::from(self.config.heartbeat_ms) * 3000 / self.config.period_us.max(1)).max(3);
        for (k, s) in self.state.iter().enumerate() {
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

    /// The per-drive scales of the cycle, once bring-up has read the encoders.
    fn compute_scales(&mut self) {
        for k in 0..N {
            let s = self.state.get(k).copied().unwrap_or_default();
            let rated = self.drives.get(k).map_or(1, |d| d.rated_torque_mnm.max(1));
            let rad = <S as Real>::from_f64(core::f64::consts::TAU)
                * <S as Real>::from_i64(i64::from(s.revolutions.max(1)))
                / <S as Real>::from_i64(i64::from(s.increments.max(1)));
            let max = self.max_torque_permille(k);
            if let Some(slot) = self.scales.get_mut(k) {
                *slot = (
                    rad,
                    <S as Real>::from_i64(1_000_000) / <S as Real>::from_i64(i64::from(rated)),
                    <S as Real>::from_i64(i64::from(max)),
                );
            }
        }
    }

    /// Drive `k`'s TPDO2 as the joint's last valid state.
    fn take(&mut self, k: usize) {
        let r = self.rad_per_inc(k);
        let Some((p, v)) = self.state.get(k).and_then(|s| s.tpdo2) else { return };
        if let Some(s) = self.state.get_mut(k) {
            s.velocity_inc_s = v;
        }
        if let Some(slot) = self.last_valid.get_mut(k) {
            *slot = Some((<S as Real>::from_i64(i64::from(p)) * r, <S as Real>::from_i64(i64::from(v)) * r));
        }
    }

    fn end_operational(&mut self, now_us: u64) {
        if let Some(why) = self.watch() {
            self.safe_stop(why);
            return;
        }
        // The time since the last sample (a period, or more after a late cycle in real time).
        let dt_us = self
            .last_sample_us
            .map_or(u64::from(self.config.period_us), |t| now_us.saturating_sub(t))
            .max(u64::from(self.config.period_us))
            .min(1_000_000_000);
        self.last_sample_us = Some(now_us);
        let period_s = <S as Real>::from_i64(dt_us as i64) / <S as Real>::from_i64(1_000_000);
        for k in 0..N {
            let node = self.node(k);
            let s = self.state.get(k).copied().unwrap_or_default();
            match (s.tpdo1, s.tpdo2) {
                (Some((sw, _)), Some((p, _))) => {
                    if State::from_statusword(sw) != Some(State::OperationEnabled) {
                        self.safe_stop(Cia402Stop::DriveState { node, statusword: sw });
                        return;
                    }
                    // A position the joint cannot have reached since the last sample (twice its
                    // speed limit over the time since, and the hold) is not this cycle's: stop.
                    if let (Some(Some((q_last, _))), Some(j)) =
                        (self.last_valid.get(k), self.controller.model().joints.get(k))
                    {
                        let q = <S as Real>::from_i64(i64::from(p)) * self.rad_per_inc(k);
                        let most =
                            j.velocity_limit_rad_s * period_s * <S as Real>::from_i64(2 * (i64::from(s.held) + 1))
                                + <S as Real>::from_i64(1) / <S as Real>::from_i64(1000);
                        if (q - *q_last).abs() > most {
                            self.safe_stop(Cia402Stop::Implausible { node });
                            return;
                        }
                    }
                    if let Some(st) = self.state.get_mut(k) {
                        st.held = 0;
                    }
                    self.take(k);
                }
                _ => {
                    self.diag.missing_tpdos += 1;
                    let held = self.state.get_mut(k).map_or(u8::MAX, |st| {
                        st.held = st.held.saturating_add(1);
                        st.held
                    });
                    if held > self.config.hold_cycles {
                        self.safe_stop(Cia402Stop::MissingTpdo { node });
                        return;
                    }
                }
            }
        }
        self.command();
    }

    fn measured(&self) -> Measured<S, N> {
        let q =
            SVector::<S, N>::from_fn(|i, _| self.last_valid.get(i).copied().flatten().map_or_else(S::zero, |x| x.0));
        let qd =
            SVector::<S, N>::from_fn(|i, _| self.last_valid.get(i).copied().flatten().map_or_else(S::zero, |x| x.1));
        Measured::state(q, qd)
    }

    /// The law at the last valid state → the next cycle's target torques.
    fn command(&mut self) {
        let m = self.measured();
        for (j, joint) in self.controller.model().joints.iter().enumerate() {
            let (q, qd) =
                (m.q_rad.get(j).copied().unwrap_or_else(S::zero), m.qd_rad_s.get(j).copied().unwrap_or_else(S::zero));
            let (lo, hi) = joint.position_limits_rad;
            if q < lo || q > hi || qd.abs() > joint.velocity_limit_rad_s {
                self.safe_stop(Cia402Stop::Limit { joint: u8::try_from(j).unwrap_or(u8::MAX) });
                return;
            }
        }
        let c = match self.controller.step_in(&mut self.data, &mut self.terms, &m, &self.reference) {
            Ok(c) => c,
            Err(e) => {
                self.safe_stop(Cia402Stop::Law(e));
                return;
            }
        };
        let mut next = [0i16; N];
        for (k, slot) in next.iter_mut().enumerate() {
            let (_, per_nm, max) = self.scales.get(k).copied().unwrap_or((S::zero(), S::zero(), S::zero()));
            let x = c.torque_nm.get(k).copied().unwrap_or_else(S::zero) * per_nm;
            if !x.finite() {
                self.safe_stop(Cia402Stop::Law(LawError::NonFiniteOutput));
                return;
            }
            // Rounded to the nearest per mille, saturated at the drive's max torque.
            let clamped = x.max(-max).min(max);
            self.diag.saturated_torques += u32::from(clamped != x);
            *slot = clamped.round_i64().clamp(-i64::from(i16::MAX), i64::from(i16::MAX)) as i16;
        }
        self.commands = next;
        self.diag.commanded_cycles += 1;
    }

    fn safe_stop(&mut self, why: Cia402Stop) {
        if matches!(self.phase, Cia402Phase::SafeStop { .. } | Cia402Phase::Stopped | Cia402Phase::Failed) {
            return;
        }
        self.stop = Some(why);
        self.commands = [0; N];
        self.phase = Cia402Phase::SafeStop { cycles: 0 };
    }

    fn end_stop(&mut self, cycles: u16) {
        if cycles + 1 >= self.config.stop_cycles {
            for k in 0..N {
                self.rpdo1(k, armbus_protocol::canopen::cia402::command::DISABLE_VOLTAGE, 0, 0);
            }
            self.phase = Cia402Phase::Stopped;
        } else {
            self.phase = Cia402Phase::SafeStop { cycles: cycles + 1 };
        }
    }

    /// Moves queued frames to the bus controller.
    pub fn flush(&mut self, bus: &mut impl CanBus) {
        let t = super::flush_outbox(&mut self.outbox, bus);
        self.diag.tx_displaced += t.displaced;
        self.diag.tx_dropped += t.dropped;
        self.diag.tx_errors += t.errors;
    }
}
