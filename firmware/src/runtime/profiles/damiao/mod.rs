//! The bus master on the Damiao profile (`docs/damiao.md` §14): the same controller and law as
//! [`crate::runtime::Master`], over Damiao motors in MIT mode instead of armbus drives. A new state machine,
//! not branches through the native one; sans I/O like it (frames in with
//! [`DamiaoMaster::handle_frame`], out with [`DamiaoMaster::flush`]).
//!
//! ```text
//! Configure (per motor: disable, clear error, read CTRL_MODE, PMAX, VMAX, TMAX; write TIMEOUT)
//!    ──► Enable (per motor: enable, answered enabled) ──► Operational ──anomaly──► SafeStop ──► Stopped
//!    └── mismatch / no answer ──► Failed (nothing enabled)
//! ```
//!
//! One request per motor per cycle in bring-up. Each operational cycle: one MIT command per motor
//! (`kp` = 0, `kd` = the law's velocity-gain diagonal clamped at `KD_MAX`, `τ_ff` = the law's torque
//! plus `kd · q̇` minus `kd · v_des` of the code sent, so that at the sample the motor applies what
//! the law computed), one reply each. The reply has no counter: the first reply of a motor in a
//! cycle window is taken, a second one is counted as a duplicate. A reply missing beyond
//! `hold_cycles`, a fault status, a motor no longer enabled, a temperature at the limit, a joint
//! outside its limits or a law error stops: damping-only commands for `stop_cycles`, then disable.
//!
//! In the hold (SS2, `docs/runtime.md`): the healthy motors take the hold's torque with its damper
//! as their `kd`; the affected motor, which may have stopped answering but still listen, gets an
//! MIT position hold at its latched position (`kp`, `kd` the hold's, within its ranges) with its
//! gravity as `τ_ff`; one without a reading (its reply at the end of its range) is disabled.

use armbus_protocol::damiao::feedback::{FeedbackRepr, MotorStatus};
use armbus_protocol::damiao::message::{DamiaoMessage, Expect, MotorIds};
use armbus_protocol::damiao::mit::{MitCommand, MitCommandRepr};
use armbus_protocol::damiao::motor::MitScale;
use armbus_protocol::damiao::register::{RegisterRequestRepr, RegisterValue, Rid, CONTROL_MODE_MIT, REQUEST_ID};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::Motor;
use armbus_protocol::{fixed::Real, RawFrame};
use nalgebra::{RealField, SVector};

use crate::law::{Command, Controller, LawError, Measured, Reference};
use crate::runtime::check::EnableCheck;
use crate::runtime::hold::{AffectedDrive, AffectedHold, HoldGains};
use crate::runtime::master::BusMaster;
use crate::runtime::profile::Profile;
use crate::runtime::shared::{Core, FrameQueue, Sequence};
use crate::runtime::vocabulary::{bit, Anomaly, BringUp, Reply, Stage, StopCategory, StopClass};

/// Settings of the Damiao master.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DamiaoConfig {
    /// Control period, µs.
    pub period_us: u32,
    /// Cycles a motor's last reply may stand in for a missing one.
    pub hold_cycles: u8,
    /// The `TIMEOUT` written to every motor, 50 µs units (the motor's watchdog; default 20 ms),
    /// when the stop policy does not hold (SS1 for a missing reply).
    pub timeout_units: u32,
    /// The `TIMEOUT` written when the stop policy holds (SS2 for a missing reply: a brakeless
    /// arm), 50 µs units (default 1 200 000 = 60 s): a motor whose master is gone keeps
    /// executing its last MIT command, which then holds its joint ([`MASTER_GONE_HOLD_RAD_S`]),
    /// for this long, and then disables itself (status D, torque off: the arm falls).
    pub hold_timeout_units: u32,
    /// Cycles a bring-up request may wait for its answer.
    pub answer_cycles: u8,
    /// Fraction of the velocity-gain diagonal the motors take into their `kd`, thousandths.
    pub damping_fraction_permille: u16,
    /// Temperature (MOS or rotor) at which the master stops, °C.
    pub temperature_limit_c: u8,
    /// Cycles of damping-only commands after a stop, before the motors are disabled.
    pub stop_cycles: u16,
    /// The damping of the stop, thousandths of `KD_MAX`.
    pub stop_kd_permille: u16,
    /// Send CAN FD frames with the bit-rate switch (the OpenArm bus); off: classic frames.
    pub fd_brs: bool,
    /// Hold the pose the arm is in when every motor is enabled (the reference becomes that pose
    /// and joint posture), instead of the configured reference: what a real arm, which is where it
    /// is and not at a scenario's start pose, needs.
    pub hold_enabled_pose: bool,
    /// Before the first enable, check the gains at the pose the motors' disable replies give
    /// (the modes of the loop must exist there: the motors' `kd` is drive-local damping, which the
    /// host's exact check judges) and run the law once there; refuse to enable otherwise
    /// ([`DamiaoStop::GainCheck`], [`DamiaoStop::Law`]).
    pub gain_check: bool,
}

impl Default for DamiaoConfig {
    fn default() -> Self {
        Self {
            period_us: 2000,
            hold_cycles: 1,
            timeout_units: 400,
            hold_timeout_units: 1_200_000,
            answer_cycles: 5,
            damping_fraction_permille: 1000,
            temperature_limit_c: 80,
            stop_cycles: 250,
            stop_kd_permille: 400,
            fd_brs: false,
            hold_enabled_pose: false,
            gain_check: true,
        }
    }
}

/// Where the master is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DamiaoPhase {
    /// Configuring motor `motor`, step `step` of [`CONFIG_STEPS`].
    Configure {
        /// Motor index.
        motor: u8,
        /// Step.
        step: u8,
    },
    /// Enabling motor `motor`.
    Enable {
        /// Motor index.
        motor: u8,
    },
    /// The law commands the motors.
    Operational,
    /// Damping-only commands, this many cycles in.
    SafeStop {
        /// Cycles since the stop.
        cycles: u16,
    },
    /// Every motor disabled after a stop; nothing more is sent.
    Stopped,
    /// Bring-up failed; nothing was enabled.
    Failed,
}

/// Why the master stopped (or failed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DamiaoStop {
    /// A bring-up request got no answer in time.
    NoAnswer {
        /// Motor index.
        motor: u8,
        /// The register (or 0xFF for a special frame).
        rid: u8,
    },
    /// A register did not hold the expected value (a wrong scale, mode or timeout).
    Mismatch {
        /// Motor index.
        motor: u8,
        /// The register.
        rid: u8,
    },
    /// A motor did not answer enable with status enabled.
    NotEnabled {
        /// Motor index.
        motor: u8,
    },
    /// A motor's reply was missing beyond `hold_cycles`.
    MissingReply {
        /// Motor index.
        motor: u8,
    },
    /// A motor reported a fault or an unassigned status, or left enabled.
    MotorFault {
        /// Motor index.
        motor: u8,
        /// The raw status nibble.
        status: u8,
    },
    /// A motor's temperature reached the limit.
    Temperature {
        /// Motor index.
        motor: u8,
    },
    /// A joint left its position or velocity limits.
    Limit {
        /// Joint index.
        joint: u8,
    },
    /// The law produced no torque.
    Law(LawError),
    /// The gain check failed at the measured pose before enabling (nothing was enabled).
    GainCheck,
    /// [`DamiaoMaster::request_stop`].
    Requested,
}

/// What the master counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DamiaoDiagnostics {
    /// Cycles started.
    pub cycles: u32,
    /// Operational cycles in which the law ran.
    pub commanded_cycles: u32,
    /// Replies missing at a cycle's end.
    pub missing_replies: u32,
    /// Second replies of a motor within one cycle window (dropped).
    pub duplicate_replies: u32,
    /// Frames that are no reply of ours (other identifiers, unparsable).
    pub unexpected_frames: u32,
    /// Commands whose `kd` was clamped at `KD_MAX`.
    pub saturated_kd: u32,
    /// Commands whose torque was clamped at `T_MAX`.
    pub saturated_torques: u32,
    /// Frames lost because the queue was full.
    pub tx_dropped: u32,
    /// Frames the controller displaced to send ours (queued again).
    pub tx_displaced: u32,
    /// Frames the controller refused.
    pub tx_errors: u32,
}

/// Bring-up steps per motor: disable, clear error, read CTRL_MODE, PMAX, VMAX, TMAX, write TIMEOUT.
pub const CONFIG_STEPS: u8 = 7;

/// The natural frequency the operational commands' position hold is sized for when the stop
/// policy holds, rad/s: each motor's `kp` is `ω² M_jj` at the pose where the law takes over
/// (within `KP_MAX`), around the position the command was computed from, so that a motor whose
/// master is gone (its last command kept until `TIMEOUT`) holds its joint with gravity as its
/// `τ_ff`. Lower than the master's hold (60 rad/s): the motor's own `kd` (the law's) damps it.
pub const MASTER_GONE_HOLD_RAD_S: f64 = 30.0;

/// A motor outside the law that holds its position with its own PD (a gripper): brought up,
/// watched and stopped with the joints' motors, as motor index N.
#[derive(Debug, Clone, Copy)]
struct Held<S> {
    motor: Motor,
    scale: MitScale,
    kp_nm_rad: S,
    kd_nm_s_rad: S,
    reply: Option<FeedbackRepr>,
    held: u8,
    command: MitCommandRepr,
}

/// The Damiao profile's part of the master ([`DamiaoMaster`]): the motors and their scales, the
/// bring-up position, this cycle's replies and answers, the next MIT commands, the gripper.
#[derive(Debug)]
pub struct Damiao<S: RealField + Copy + Real, const N: usize> {
    config: DamiaoConfig,
    motors: [Motor; N],
    scales: [MitScale; N],
    /// Each motor's `v_des` as the code of 0 in its scale gives it (the same every cycle:
    /// decoded once, when the law takes over).
    v_des: [S; N],
    /// Where bring-up is (`Configure` or `Enable`).
    bring: DamiaoPhase,
    /// This cycle's replies.
    reply: [Option<FeedbackRepr>; N],
    /// This cycle's register answer (bring-up).
    answer: Option<RegisterValue>,
    special_answer: Option<FeedbackRepr>,
    waited: u8,
    /// The next cycle's commands.
    commands: [MitCommandRepr; N],
    gripper: Option<Held<S>>,
    /// Motors whose last reply was at an end of the frame's position or velocity range (bit k:
    /// motor k): no reading. After a stop they are disabled at once, not damped: their own loop
    /// would damp the bad reading.
    unreadable: u32,
    /// Motors whose last reply would have stopped the master (a fault status, a temperature at
    /// the limit, a reading outside its joint's limits) and was taken as missing instead: a reply
    /// has no CRC of its own, so a bit flipped past the CAN CRC stops only when the next reply
    /// says the same (bit k: motor k).
    suspect: u32,
    /// Motors whose last reply was at an end of the frame's range (bit k: motor k): their next
    /// command carries no gains (`kp` = `kd` = 0, the law's torque as `τ_ff`), since their own
    /// loop would act on the bad reading (a `kd` times −1e6 rad/s is `T_MAX`).
    at_end: u32,
    /// Each motor's `kp` in the operational commands, N·m/rad (zero unless the stop policy
    /// holds: [`MASTER_GONE_HOLD_RAD_S`]).
    kp_nm_rad: [S; N],
    /// The profile's own counters (the shared ones are the core's).
    diag: Own,
}

/// The Damiao profile's own counters ([`DamiaoDiagnostics`] without the shared ones).
#[derive(Debug, Clone, Copy, Default)]
struct Own {
    cycles: u32,
    duplicate_replies: u32,
    unexpected_frames: u32,
    saturated_kd: u32,
    saturated_torques: u32,
}

/// The Damiao master for N motors (one per joint), and optionally a gripper's.
pub type DamiaoMaster<S, const N: usize> = BusMaster<Damiao<S, N>, S, N>;

/// The Damiao master's frame queue.
type Queue = FrameQueue<32>;

impl<S: RealField + Copy + Real, const N: usize> BusMaster<Damiao<S, N>, S, N> {
    /// A master for `motors` (motor `j` drives joint `j`), not yet started.
    pub fn new(
        controller: Controller<S, N>,
        reference: Reference<S, N>,
        config: DamiaoConfig,
        motors: [Motor; N],
    ) -> Self {
        let scales = motors.map(|m| MitScale::of(m.kind));
        let profile = Damiao {
            config,
            motors,
            scales,
            v_des: [S::zero(); N],
            bring: DamiaoPhase::Configure { motor: 0, step: 0 },
            reply: [None; N],
            answer: None,
            special_answer: None,
            waited: 0,
            commands: [MitCommandRepr::default(); N],
            gripper: None,
            unreadable: 0,
            suspect: 0,
            at_end: 0,
            kp_nm_rad: [S::zero(); N],
            diag: Own::default(),
        };
        let sequence = Sequence { hold_cycles: config.hold_cycles, stop_cycles: Some(config.stop_cycles) };
        Self::with_profile(controller, reference, profile, Queue::new(), sequence)
    }

    /// With a gripper's motor (index N): brought up with the others, then held where it was at
    /// enable by the motor's own PD (`kp`, `kd`; τ_ff 0); stopped like the others.
    #[must_use]
    pub fn with_gripper(mut self, motor: Motor, kp_nm_rad: S, kd_nm_s_rad: S) -> Self {
        self.profile.gripper = Some(Held {
            motor,
            scale: MitScale::of(motor.kind),
            kp_nm_rad,
            kd_nm_s_rad,
            reply: None,
            held: 0,
            command: MitCommandRepr::default(),
        });
        self
    }

    /// The last valid position and speed of each joint.
    pub fn last_valid(&self) -> &[Option<(S, S)>; N] {
        &self.core.last_valid
    }
}

impl<S: RealField + Copy + Real, const N: usize> Damiao<S, N> {
    /// Motors brought up: N, and the gripper's.
    fn count(&self) -> usize {
        N + usize::from(self.gripper.is_some())
    }

    fn motor(&self, k: usize) -> Option<Motor> {
        self.motors.get(k).copied().or_else(|| self.gripper.filter(|_| k == N).map(|g| g.motor))
    }

    fn queue(&self, core: &mut Core<S, N, Queue>, id: u16, payload: &[u8]) {
        let fd = self.config.fd_brs;
        if let Some(f) = RawFrame::new_standard(id, payload, fd, fd) {
            core.push(f);
        }
    }

    fn ids(&self, k: usize) -> MotorIds {
        self.motor(k).map_or(MotorIds { send: 0, reply: 0 }, |m| m.ids)
    }

    /// The register request of bring-up step `step` (2..=6).
    fn config_request(&self, core: &Core<S, N, Queue>, send: u16, step: u8) -> Option<RegisterRequestRepr> {
        Some(match step {
            2 => RegisterRequestRepr::read(send, Rid::ControlMode as u8),
            3 => RegisterRequestRepr::read(send, Rid::PMax as u8),
            4 => RegisterRequestRepr::read(send, Rid::VMax as u8),
            5 => RegisterRequestRepr::read(send, Rid::TMax as u8),
            6 => RegisterRequestRepr::write(send, Rid::Timeout as u8, RegisterValue::U32(self.timeout_units(core))),
            _ => return None,
        })
    }

    /// What bring-up step `step` of motor `k` must read back.
    fn expected(&self, core: &Core<S, N, Queue>, k: usize, step: u8) -> Option<(u8, RegisterValue)> {
        let r = self.motor(k)?.kind.ranges();
        Some(match step {
            2 => (Rid::ControlMode as u8, RegisterValue::U32(CONTROL_MODE_MIT)),
            3 => (Rid::PMax as u8, RegisterValue::F32(r.p_max_rad as f32)),
            4 => (Rid::VMax as u8, RegisterValue::F32(r.v_max_rad_s as f32)),
            5 => (Rid::TMax as u8, RegisterValue::F32(r.t_max_nm as f32)),
            6 => (Rid::Timeout as u8, RegisterValue::U32(self.timeout_units(core))),
            _ => return None,
        })
    }

    /// Whether the stop policy holds the arm (SS2 for a missing reply).
    fn holds(core: &Core<S, N, Queue>) -> bool {
        core.stop_policy.category_for(StopClass::MissingReply) == StopCategory::StopThenHold
    }

    /// The `TIMEOUT` the motors get: [`DamiaoConfig::hold_timeout_units`] when the policy holds,
    /// else [`DamiaoConfig::timeout_units`].
    fn timeout_units(&self, core: &Core<S, N, Queue>) -> u32 {
        if Self::holds(core) {
            self.config.hold_timeout_units
        } else {
            self.config.timeout_units
        }
    }

    /// When the policy holds: each motor's `kp` for the operational commands, sized at the pose
    /// of the enable replies ([`MASTER_GONE_HOLD_RAD_S`]), within `KP_MAX`; else zero.
    #[inline(never)]
    fn size_kp(&mut self, core: &mut Core<S, N, Queue>) {
        self.kp_nm_rad = [S::zero(); N];
        if !Self::holds(core) {
            return;
        }
        let q = core.measured().q_rad;
        let w = <S as Real>::from_f64(MASTER_GONE_HOLD_RAD_S);
        let c = &mut *core;
        let Ok(g) = HoldGains::sized_for(c.controller.model(), &mut c.data, &q, w, S::one()) else { return };
        for ((kp, k), scale) in self.kp_nm_rad.iter_mut().zip(g.stiffness_nm_rad.iter()).zip(self.scales.iter()) {
            *kp = k.max(S::zero()).min(<S as Real>::from_f64(scale.kp.max));
        }
    }

    fn waited_too_long(&mut self) -> bool {
        self.waited = self.waited.saturating_add(1);
        self.waited > self.config.answer_cycles
    }

    fn end_configure(&mut self, core: &mut Core<S, N, Queue>, motor: u8, step: u8) -> BringUp<DamiaoStop> {
        let k = usize::from(motor);
        let done = match step {
            // Disable is answered by a state reply; clear error by nothing.
            0 => self.special_answer.is_some(),
            1 => true,
            _ => self.answer.is_some(),
        };
        if !done {
            if self.waited_too_long() {
                let rid = self.expected(core, k, step).map_or(0xFF, |e| e.0);
                return BringUp::Fail(DamiaoStop::NoAnswer { motor, rid });
            }
            return BringUp::Stay;
        }
        self.waited = 0;
        if let (Some((rid, want)), Some(got)) = (self.expected(core, k, step), self.answer) {
            if got != want {
                return BringUp::Fail(DamiaoStop::Mismatch { motor, rid });
            }
        }
        if let (0, Some(r)) = (step, self.special_answer) {
            // The disable reply: where the joint is before anything is enabled.
            self.take(core, k, &r);
        }
        self.bring = if step + 1 < CONFIG_STEPS {
            DamiaoPhase::Configure { motor, step: step + 1 }
        } else if k + 1 < self.count() {
            DamiaoPhase::Configure { motor: motor + 1, step: 0 }
        } else {
            // The checks before the first enable at the pose of the disable replies
            // ([`DamiaoConfig::gain_check`]).
            let how = EnableCheck {
                period_us: self.config.period_us,
                delayed: true,
                local_damping: true,
                gain_check: self.config.gain_check,
                hold_measured_pose: self.config.hold_enabled_pose,
            };
            if let Err(a) = core.check_at_measured(&how) {
                return BringUp::Fail(self.stop_for(a));
            }
            DamiaoPhase::Enable { motor: 0 }
        };
        BringUp::Stay
    }

    fn end_enable(&mut self, core: &mut Core<S, N, Queue>, motor: u8) -> BringUp<DamiaoStop> {
        let Some(r) = self.special_answer else {
            if self.waited_too_long() {
                return BringUp::Fail(DamiaoStop::NoAnswer { motor, rid: 0xFF });
            }
            return BringUp::Stay;
        };
        self.waited = 0;
        if r.status() != Some(MotorStatus::Enabled) {
            // Some motors may be enabled already: stop them as after an anomaly.
            return BringUp::Stop(DamiaoStop::NotEnabled { motor });
        }
        let k = usize::from(motor);
        self.take(core, k, &r);
        if let Some(g) = self.gripper.as_mut().filter(|_| k == N) {
            // The gripper's enable reply: hold it there.
            let p: S = r.decode::<S>(&g.scale).position_rad;
            let hold = MitCommand {
                position_rad: p,
                velocity_rad_s: S::zero(),
                kp_nm_rad: g.kp_nm_rad,
                kd_nm_s_rad: g.kd_nm_s_rad,
                torque_nm: S::zero(),
            };
            g.command = MitCommandRepr::encode(&g.scale, &hold).map_or_else(|_| MitCommandRepr::default(), |x| x.0);
        }
        if k + 1 < self.count() {
            self.bring = DamiaoPhase::Enable { motor: motor + 1 };
            BringUp::Stay
        } else {
            self.decode_v_des();
            self.size_kp(core);
            // The first operational cycle commands what the law gives at the enable replies.
            BringUp::Operational { hold_pose: self.config.hold_enabled_pose, check_replies: false }
        }
    }

    /// Each motor's `v_des` from the code of 0 (out of line: not on the stack of bring-up's checks).
    #[inline(never)]
    fn decode_v_des(&mut self) {
        for (v, scale) in self.v_des.iter_mut().zip(self.scales.iter()) {
            *v = scale.velocity.decode(scale.velocity.encode(S::zero(), "v").map_or(0, |x| x.0));
        }
    }

    /// Motor `k`'s reply as its joint's state (the motor truncates: the middle of each code's
    /// step is the unbiased reading).
    #[inline(always)]
    fn decode(&self, k: usize, r: &FeedbackRepr) -> Option<(S, S)> {
        let v = r.decode_midpoint::<S>(self.scales.get(k)?);
        Some((v.position_rad, v.velocity_rad_s))
    }

    /// A bring-up reply's position and speed as the joint's last valid state.
    fn take(&self, core: &mut Core<S, N, Queue>, k: usize, r: &FeedbackRepr) {
        if let (Some(v), Some(slot)) = (self.decode(k, r), core.last_valid.get_mut(k)) {
            *slot = Some(v);
        }
    }

    /// The checks of motor `k`'s operational reply: a fault, the temperature.
    #[inline(always)]
    fn check_reply(&self, k: usize, r: &FeedbackRepr) -> Result<(), DamiaoStop> {
        let motor = u8::try_from(k).unwrap_or(u8::MAX);
        if r.status() != Some(MotorStatus::Enabled) {
            return Err(DamiaoStop::MotorFault { motor, status: r.status_raw });
        }
        if r.t_mos_c >= self.config.temperature_limit_c || r.t_rotor_c >= self.config.temperature_limit_c {
            return Err(DamiaoStop::Temperature { motor });
        }
        Ok(())
    }

    /// Whether motor `k`'s suspicion (bit k of `suspect`) confirms an alarm now (`alarm`: this
    /// reply would stop), and the suspicion for the next reply.
    fn confirm(&mut self, k: usize, alarm: bool) -> bool {
        let confirmed = self.suspect & bit(k) != 0;
        if alarm {
            self.suspect |= bit(k);
        } else {
            self.suspect &= !bit(k);
        }
        confirmed
    }

    /// Whether joint `j`'s reading `(q, q̇)` cannot be its joint's: outside its position or
    /// velocity limits, or farther from its last valid position than its speed limit allows in
    /// the periods since (twice, and a millirad for the codes).
    #[inline(always)]
    fn implausible(&self, core: &Core<S, N, Queue>, j: usize, q: S, qd: S) -> bool {
        let Some(joint) = core.controller.model().joints.get(j) else { return true };
        let (lo, hi) = joint.position_limits_rad;
        if q < lo || q > hi || qd.abs() > joint.velocity_limit_rad_s {
            return true;
        }
        let Some(Some((last, _))) = core.last_valid.get(j) else { return false };
        let periods = S::one() + <S as Real>::from_i64(i64::from(core.held.get(j).copied().unwrap_or(0)));
        let period_s = <S as Real>::from_i64(i64::from(self.config.period_us)) / <S as Real>::from_i64(1_000_000);
        let two = S::one() + S::one();
        (q - *last).abs() > two * joint.velocity_limit_rad_s * period_s * periods + <S as Real>::from_f64(1e-3)
    }

    /// A damping-only command for motor `k` (kp 0, τ 0, kd = `stop_kd_permille` of its `KD_MAX`).
    fn damping_only(&self, k: usize) -> MitCommandRepr {
        let Some(scale) = self.motor(k).map(|m| MitScale::of(m.kind)) else { return MitCommandRepr::default() };
        let kd: S = <S as Real>::from_f64(scale.kd.max)
            * <S as Real>::from_i64(i64::from(self.config.stop_kd_permille.min(1000)))
            / <S as Real>::from_i64(1000);
        let cmd = MitCommand {
            position_rad: S::zero(),
            velocity_rad_s: S::zero(),
            kp_nm_rad: S::zero(),
            kd_nm_s_rad: kd,
            torque_nm: S::zero(),
        };
        MitCommandRepr::encode(&scale, &cmd).map_or_else(|_| MitCommandRepr::default(), |x| x.0)
    }

    /// Every motor's command (in a stop, a motor without a reading is disabled instead).
    fn send(&self, core: &mut Core<S, N, Queue>, stopping: bool) {
        for k in 0..self.count() {
            let send = self.ids(k).send;
            if stopping && self.unreadable & bit(k) != 0 {
                self.queue(core, send, &SpecialCommand::Disable.emit());
                continue;
            }
            let c = self.commands.get(k).copied().or(self.gripper.map(|g| g.command)).unwrap_or_default();
            if let Ok(bytes) = c.emit(send) {
                self.queue(core, send, &bytes);
            }
        }
    }
}

impl<S: RealField + Copy + Real, const N: usize> Profile<S, N> for Damiao<S, N> {
    type Queue = Queue;
    type Phase = DamiaoPhase;
    type Stop = DamiaoStop;
    type Diagnostics = DamiaoDiagnostics;

    fn phase_of(&self, stage: Stage) -> DamiaoPhase {
        match stage {
            Stage::BringUp => self.bring,
            Stage::Operational => DamiaoPhase::Operational,
            Stage::Stopping { cycles } => DamiaoPhase::SafeStop { cycles },
            Stage::Holding { .. } => DamiaoPhase::SafeStop { cycles: 0 },
            Stage::Stopped => DamiaoPhase::Stopped,
            Stage::Failed => DamiaoPhase::Failed,
        }
    }

    fn stop_for(&self, anomaly: Anomaly) -> DamiaoStop {
        match anomaly {
            Anomaly::MissingReply { joint } => DamiaoStop::MissingReply { motor: joint },
            Anomaly::Limit { joint } => DamiaoStop::Limit { joint },
            Anomaly::Law(e) => DamiaoStop::Law(e),
            Anomaly::GainCheck => DamiaoStop::GainCheck,
            Anomaly::Requested | Anomaly::EmergencyStopInput => DamiaoStop::Requested,
        }
    }

    fn joint_of(&self, why: &DamiaoStop) -> Option<u8> {
        match *why {
            DamiaoStop::MissingReply { motor }
            | DamiaoStop::MotorFault { motor, .. }
            | DamiaoStop::Temperature { motor } => (usize::from(motor) < N).then_some(motor),
            DamiaoStop::Limit { joint } => Some(joint),
            _ => None,
        }
    }

    /// The affected motor's own position hold: an MIT command at its latched position with the
    /// hold's stiffness and damping (within the motor's `kp` and `kd` ranges) and its gravity as
    /// `τ_ff`. A motor whose replies had no reading (at the end of the frame's range) gets the
    /// feedforward alone (`kp` = `kd` = 0): its own loop would act on the bad reading, and
    /// disabled its joint carries the arm's weight on nothing; the torque its current loop still
    /// makes is bounded by that feedforward (reported as [`AffectedDrive::PositionHold`], with
    /// `kp` 0).
    fn hold_affected(&mut self, _core: &mut Core<S, N, Queue>, h: &AffectedHold<S>) -> AffectedDrive {
        let k = h.joint;
        let Some(scale) = self.scales.get(k) else { return AffectedDrive::Nothing };
        let clamp = |x: S, max: f64| x.max(S::zero()).min(<S as Real>::from_f64(max));
        let readable = self.unreadable & bit(k) == 0;
        let gain = |x: S, max: f64| if readable { clamp(x, max) } else { S::zero() };
        let hold = MitCommand {
            position_rad: if readable { h.q_hold_rad } else { S::zero() },
            velocity_rad_s: S::zero(),
            kp_nm_rad: gain(h.stiffness_nm_rad, scale.kp.max),
            kd_nm_s_rad: gain(h.damping_nm_s_rad, scale.kd.max),
            torque_nm: h.feedforward_nm,
        };
        match (MitCommandRepr::encode(scale, &hold), self.commands.get_mut(k)) {
            (Ok((c, _)), Some(slot)) => {
                *slot = c;
                AffectedDrive::PositionHold
            }
            _ => AffectedDrive::Nothing,
        }
    }

    fn diagnostics(&self, core: &Core<S, N, Queue>) -> DamiaoDiagnostics {
        let (c, d) = (core.counts, self.diag);
        DamiaoDiagnostics {
            cycles: d.cycles,
            commanded_cycles: c.commanded_cycles as u32,
            missing_replies: c.missing_replies as u32,
            duplicate_replies: d.duplicate_replies,
            unexpected_frames: d.unexpected_frames,
            saturated_kd: d.saturated_kd,
            saturated_torques: d.saturated_torques,
            tx_dropped: c.tx_dropped as u32,
            tx_displaced: c.tx_displaced as u32,
            tx_errors: c.tx_errors as u32,
        }
    }

    fn damping_fraction(&self) -> Option<S> {
        Some(
            <S as Real>::from_i64(i64::from(self.config.damping_fraction_permille.min(1000)))
                / <S as Real>::from_i64(1000),
        )
    }

    fn handle_frame(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64, f: &RawFrame) -> Option<DamiaoStop> {
        if f.is_extended() {
            self.diag.unexpected_frames += 1;
            return None;
        }
        let id = f.raw_id() as u16;
        let Some(k) = (0..self.count()).find(|k| self.ids(*k).reply == id) else {
            // Our own commands echoed by a loop-back, other nodes' traffic.
            if !(id == REQUEST_ID || (0..self.count()).any(|k| self.ids(k).send == id)) {
                self.diag.unexpected_frames += 1;
            }
            return None;
        };
        let phase = self.phase_of(core.stage);
        let configuring_register = matches!(phase, DamiaoPhase::Configure { step: 2..=6, .. });
        let expect = if configuring_register { Expect::Register } else { Expect::Feedback };
        let ids = [self.ids(k)];
        match DamiaoMessage::parse(&ids, id, f.payload(), expect) {
            Ok(DamiaoMessage::RegisterReply { repr, .. }) => {
                if matches!(phase, DamiaoPhase::Configure { motor, .. } if usize::from(motor) == k) {
                    self.answer = Some(repr.value);
                } else {
                    self.diag.unexpected_frames += 1;
                }
            }
            Ok(DamiaoMessage::Feedback { repr, .. }) => match phase {
                // Only the motor being brought up answers for its step (the others' replies to
                // their damping-only commands are not its answer).
                DamiaoPhase::Configure { motor, .. } | DamiaoPhase::Enable { motor } => {
                    if usize::from(motor) == k {
                        self.special_answer = Some(repr);
                    }
                }
                _ => {
                    let slot = match self.reply.get_mut(k) {
                        Some(slot) => Some(slot),
                        None => self.gripper.as_mut().map(|g| &mut g.reply),
                    };
                    match slot {
                        Some(slot @ None) => *slot = Some(repr),
                        Some(Some(_)) => self.diag.duplicate_replies += 1,
                        None => {}
                    }
                }
            },
            _ => self.diag.unexpected_frames += 1,
        }
        None
    }

    fn begin_cycle(&mut self, _core: &mut Core<S, N, Queue>, _now_us: u64) -> Result<bool, DamiaoStop> {
        self.diag.cycles += 1;
        self.reply = [None; N];
        if let Some(g) = self.gripper.as_mut() {
            g.reply = None;
        }
        self.answer = None;
        self.special_answer = None;
        Ok(true)
    }

    fn bringup_start(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64) {
        match self.bring {
            DamiaoPhase::Configure { motor, step } => {
                let send = self.ids(usize::from(motor)).send;
                match step {
                    0 => self.queue(core, send, &SpecialCommand::Disable.emit()),
                    1 => self.queue(core, send, &SpecialCommand::ClearError.emit()),
                    _ => {
                        if let Some(req) = self.config_request(core, send, step) {
                            self.queue(core, REQUEST_ID, &req.emit());
                        }
                    }
                }
            }
            DamiaoPhase::Enable { motor } => {
                // The motors enabled before this one are kept fed (their watchdog runs from their
                // enable) with damping-only commands until the law takes over.
                for k in 0..usize::from(motor) {
                    let send = self.ids(k).send;
                    if let Ok(bytes) = self.damping_only(k).emit(send) {
                        self.queue(core, send, &bytes);
                    }
                }
                let send = self.ids(usize::from(motor)).send;
                self.queue(core, send, &SpecialCommand::Enable.emit());
            }
            _ => {}
        }
    }

    fn bringup_end(&mut self, core: &mut Core<S, N, Queue>, _now_us: u64) -> BringUp<DamiaoStop> {
        match self.bring {
            DamiaoPhase::Configure { motor, step } => self.end_configure(core, motor, step),
            DamiaoPhase::Enable { motor } => self.end_enable(core, motor),
            _ => BringUp::Stay,
        }
    }

    fn send_commands(&mut self, core: &mut Core<S, N, Queue>) {
        self.send(core, false);
    }

    fn send_stop(&mut self, core: &mut Core<S, N, Queue>) {
        self.send(core, true);
    }

    /// Motor `j`'s reply. One that would stop the master (a fault status, a temperature at the
    /// limit, a reading outside its joint's limits or farther than its speed allows) is taken as
    /// missing, its last valid state held, and stops only when the next reply says the same (a
    /// reply has no CRC of its own: one bit flipped past the CAN CRC is one reply). A reading at
    /// an end of the frame's range (±PMAX, ±VMAX) is no reading: always missing; two in a row
    /// mark the motor as without a reading.
    #[inline(always)]
    fn joint_reply(&mut self, core: &mut Core<S, N, Queue>, j: usize) -> Reply<S, DamiaoStop> {
        let Some(r) = self.reply.get(j).copied().flatten() else { return Reply::Missing };
        let checked = self.check_reply(j, &r);
        let at_end = matches!(r.position, 0 | 0xFFFF) || matches!(r.velocity, 0 | 0xFFF);
        let state = self.decode(j, &r).filter(|_| !at_end);
        let alarm = checked.is_err() || state.is_none_or(|(q, qd)| self.implausible(core, j, q, qd));
        let confirmed = self.confirm(j, alarm);
        if at_end {
            self.at_end |= bit(j);
        } else {
            self.at_end &= !bit(j);
        }
        if at_end {
            if confirmed {
                self.unreadable |= bit(j);
            }
            return Reply::Missing;
        }
        if !matches!(core.stage, Stage::Holding { joint } if usize::from(joint) == j) {
            self.unreadable &= !bit(j);
        }
        if alarm && !confirmed {
            return Reply::Missing;
        }
        match (checked, state) {
            (Err(why), _) => Reply::Stop(why),
            (Ok(()), Some((q, qd))) => Reply::State(q, qd),
            (Ok(()), None) => Reply::Missing,
        }
    }

    /// The gripper's reply, watched and held like a joint's.
    fn check_replies_after(&mut self, core: &mut Core<S, N, Queue>) -> Result<(), DamiaoStop> {
        let Some(reply) = self.gripper.as_ref().map(|g| g.reply) else { return Ok(()) };
        // A reply that would stop is taken as missing once, as a joint's is.
        let reply = match reply.map(|r| self.check_reply(N, &r)) {
            Some(Err(why)) if self.confirm(N, true) => return Err(why),
            Some(Err(_)) => None,
            Some(Ok(())) => {
                self.confirm(N, false);
                Some(())
            }
            None => None,
        };
        match reply {
            Some(()) => {
                if let Some(g) = self.gripper.as_mut() {
                    g.held = 0;
                }
                Ok(())
            }
            None => {
                let h = self.gripper.as_mut().map_or(u8::MAX, |g| {
                    g.held = g.held.saturating_add(1);
                    g.held
                });
                core.counts.missing_replies += 1;
                if h > self.config.hold_cycles {
                    return Err(DamiaoStop::MissingReply { motor: u8::try_from(N).unwrap_or(u8::MAX) });
                }
                Ok(())
            }
        }
    }

    /// The motors whose reply had no reading (at an end of the frame's range).
    fn at_range_end(&self) -> u32 {
        self.unreadable
    }

    fn encode(
        &mut self,
        core: &mut Core<S, N, Queue>,
        c: &Command<S, N>,
        local: Option<&SVector<S, N>>,
        m: &Measured<S, N>,
    ) -> Result<(), DamiaoStop> {
        let Some(d) = local else { return Err(DamiaoStop::Law(LawError::NonFiniteOutput)) };
        let mut next = [MitCommandRepr::default(); N];
        for (k, slot) in next.iter_mut().enumerate() {
            let Some(scale) = self.scales.get(k) else { continue };
            let kd_max = <S as Real>::from_f64(scale.kd.max);
            // No gains for a motor whose last reply had no reading.
            let blind = self.at_end & bit(k) != 0;
            let want = d.get(k).copied().filter(|_| !blind).unwrap_or_else(S::zero);
            let kd = if want > kd_max {
                self.diag.saturated_kd += 1;
                kd_max
            } else {
                want
            };
            // kd's code first: τ_ff compensates what that code and v_des's code give at the sample.
            let Ok((kd_code, _)) = scale.kd.encode(kd, "kd") else {
                return Err(DamiaoStop::Law(LawError::NonFiniteOutput));
            };
            let kd_sent: S = scale.kd.decode(kd_code);
            let (v_code, p_code) = (
                scale.velocity.encode(S::zero(), "v").map_or(0, |x| x.0),
                scale.position.encode(S::zero(), "p").map_or(0, |x| x.0),
            );
            let v_des = self.v_des.get(k).copied().unwrap_or_else(S::zero);
            let qd = m.qd_rad_s.get(k).copied().unwrap_or_else(S::zero);
            // The law's torque here is the commanded one (after the joint's saturation).
            let tau_law = c.torque_nm.get(k).copied().unwrap_or_else(S::zero);
            // When the policy holds, in operation: a position hold around the position the law
            // used (kp, p_des = q), compensated at the sample as kd is; what a motor whose master
            // is gone keeps executing.
            let kp = self
                .kp_nm_rad
                .get(k)
                .copied()
                .filter(|_| core.stage == Stage::Operational && !blind)
                .unwrap_or_else(S::zero);
            let q = m.q_rad.get(k).copied().unwrap_or_else(S::zero);
            let (p_code, kp_code, spring) = if kp > S::zero() {
                let (Ok((p_code, _)), Ok((kp_code, _))) = (scale.position.encode(q, "p"), scale.kp.encode(kp, "kp"))
                else {
                    return Err(DamiaoStop::Law(LawError::NonFiniteOutput));
                };
                let (p_sent, kp_sent): (S, S) = (scale.position.decode(p_code), scale.kp.decode(kp_code));
                (p_code, kp_code, kp_sent * (p_sent - q))
            } else {
                (p_code, 0, S::zero())
            };
            let tau_ff = tau_law + kd_sent * qd - kd_sent * v_des - spring;
            // Rounded, not truncated: truncation would add −½ LSB to every joint, a constant
            // torque the weakly stiff null space drifts under.
            let Ok((t_code, sat)) = scale.torque.encode_nearest(tau_ff, "torque") else {
                return Err(DamiaoStop::Law(LawError::NonFiniteOutput));
            };
            self.diag.saturated_torques += u32::from(sat);
            *slot = MitCommandRepr { position: p_code, velocity: v_code, kp: kp_code, kd: kd_code, torque: t_code };
        }
        self.commands = next;
        Ok(())
    }

    fn enter_stop(&mut self, _core: &mut Core<S, N, Queue>, _why: &DamiaoStop) -> bool {
        // Damping only: kp 0, τ 0, kd a fraction of KD_MAX.
        let next: [MitCommandRepr; N] = core::array::from_fn(|k| self.damping_only(k));
        self.commands = next;
        let grip = self.damping_only(N);
        if let Some(g) = self.gripper.as_mut() {
            g.command = grip;
        }
        true
    }

    fn send_final(&mut self, core: &mut Core<S, N, Queue>) {
        for k in 0..self.count() {
            let send = self.ids(k).send;
            self.queue(core, send, &SpecialCommand::Disable.emit());
        }
    }
}
