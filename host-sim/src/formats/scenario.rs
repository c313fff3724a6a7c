//! Scenario files (TOML): the arm, the laws and gains, the control period, the start pose, the
//! external forces and the duration. The bus, drive and fault sections come with the simulator.
//!
//! ```toml
//! name = "paper-sim2"
//! duration_s = 5.0
//!
//! [arm]                  # built-in "r2" (default) or a URDF
//! builtin = "r2"         # or "openarm" (the OpenArm v1.0 arm); or: urdf = "path/arm.urdf", tip = "tool0", fix = ["finger_joint1"]
//! gravity = [0.0, 0.0, 0.0]
//! end_stops = true       # the simulated joints' end stops past their limits (default); false: none
//! end_stop_frequency_rad_s = 500.0   # their stiffness, as a natural frequency (default 500)
//!
//! [control]
//! period_us = 100
//! laws = ["min-accel", "gauss"]
//! delay_periods = 0      # 1: the command takes effect one period after its sample (bus runtime)
//! command_timing = 0     # drives apply a command on receipt (0) or at the next SYNC (1)
//!
//! [gains]                # scalar = multiple of I, list = diagonal, list of lists = full matrix
//! K = 200.0
//! B = 80.0
//! Kj = [0.0, 0.0, 200.0, 0.0, 0.0, 0.0, 0.0]
//! Bj = [1.0, 1.0, 26.0, 1.0, 1.0, 1.0, 1.0]
//!
//! [start]
//! q = [0.0, 0.0, 0.0, 1.5707963267948966, 0.0, 0.0, 0.0]
//!
//! [[force]]              # at the tool, world axes: step, ramp, sine, impulse
//! kind = "step"
//! t_s = 0.3
//! wrench = [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]
//!
//! [wall]                 # optional: the tool can make and break contact
//! normal = [0.0, 0.0, 1.0]
//! offset_m = 0.05
//! stiffness_n_m = 5000.0
//! damping_n_s_m = 20.0
//! ```
//!
//! Law names: `min-accel` (Eq 19, W = I), `gauss` (Eq 20, W = M), `eq17-identity`, `eq17-inertia`
//! (Eq 17 through the general W path), `inverse-dynamics`, `khatib`, `impedance` (Eq 3, Ω = I),
//! `hogan` (Ω = I). Unknown fields are errors that name the field.

use std::path::{Path, PathBuf};

use armbus_firmware::law::{Gains, Law, Weighting};
use nalgebra::{Matrix6, SMatrix, SVector};
use serde::Deserialize;

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, used for output folders.
    pub name: String,
    /// Simulated time, s.
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// The run is meant to end in the master's safe stop (a fault scenario); otherwise a safe stop
    /// makes `armbus demo` exit 1.
    #[serde(default)]
    pub expect_safe_stop: bool,
    /// The arm.
    #[serde(default)]
    pub arm: ArmSpec,
    /// Control period and laws.
    pub control: ControlSpec,
    /// Gains of both priorities.
    pub gains: GainSpec,
    /// Start configuration (also the joint reference and, through its tool pose, the Cartesian one).
    pub start: StartSpec,
    /// External wrenches at the tool.
    #[serde(default, rename = "force")]
    pub forces: Vec<ForceSpec>,
    /// A wall the tool can make and break contact with.
    pub wall: Option<WallSpec>,
    /// The bus.
    #[serde(default)]
    pub bus: BusSpec,
    /// Extra configurations for the gain check (the start is always included).
    #[serde(default)]
    pub gain_check: GainCheckSpec,
    /// Non-idealities of every simulated drive (all off by default).
    #[serde(default)]
    pub drive: DriveSpec,
    /// Faults injected on the in-process bus and in the drives.
    #[serde(default, rename = "fault")]
    pub faults: Vec<crate::formats::faults::FaultSpec>,
    /// `[stop]`: the stop category per fault class (default SS1 for every class).
    #[serde(default)]
    pub stop: StopSpec,
    /// `[motion]`: the reference generator's limits and the tool's box ([`crate::formats::motion`]).
    pub motion: Option<crate::formats::motion::MotionSpec>,
    /// `[[target]]`: poses and postures sent to the master at their times.
    #[serde(default, rename = "target")]
    pub targets: Vec<crate::formats::motion::TargetSpec>,
}

/// `[stop]`: which stop category (IEC 60204-1 / IEC 61800-5-2) the master runs for each class of
/// fault, each `"SS1"` (the profile's stop, then torque off: the default), `"SS2"` (stop, then
/// hold the arm where it stopped, gravity compensated: for a brakeless arm) or `"STO"` (torque off;
/// run as SS1 for now). `docs/runtime.md`, "Stop categories and the hold".
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct StopSpec {
    /// A drive's reply missing beyond the hold (a silent or lost drive).
    pub missing_reply: Option<String>,
    /// A joint outside its limits, or a reply at the end of its range (nonsense read).
    pub limit: Option<String>,
    /// The law produced no torque.
    pub law: Option<String>,
    /// A stop the profile found itself (a drive's fault, its bus's watchdogs, a bus-off).
    pub drive_fault: Option<String>,
    /// The operator's stop.
    pub requested: Option<String>,
    /// The board's emergency-stop input (an emergency stop is category 0 or 1: `"SS2"` is refused).
    pub emergency_stop_input: Option<String>,
}

/// A stop category by its name in `[stop]`.
fn stop_category(name: &str) -> Option<armbus_firmware::runtime::StopCategory> {
    use armbus_firmware::runtime::StopCategory;
    match name {
        "STO" => Some(StopCategory::TorqueOff),
        "SS1" => Some(StopCategory::StopThenTorqueOff),
        "SS2" => Some(StopCategory::StopThenHold),
        _ => None,
    }
}

/// A stop category's name in `[stop]` (and in `summary.json`'s `stop_category`).
pub fn stop_category_name(c: armbus_firmware::runtime::StopCategory) -> &'static str {
    use armbus_firmware::runtime::StopCategory;
    match c {
        StopCategory::TorqueOff => "STO",
        StopCategory::StopThenTorqueOff => "SS1",
        StopCategory::StopThenHold => "SS2",
    }
}

impl StopSpec {
    /// `category` (`"SS1"`, `"SS2"`, `"STO"`) named for every class.
    pub fn all(category: &str) -> Self {
        let c = Some(category.to_string());
        Self {
            missing_reply: c.clone(),
            limit: c.clone(),
            law: c.clone(),
            drive_fault: c.clone(),
            requested: c.clone(),
            emergency_stop_input: c,
        }
    }

    /// The fields, by their names in `[stop]`.
    fn fields(&self) -> [(&'static str, &Option<String>); 6] {
        [
            ("missing_reply", &self.missing_reply),
            ("limit", &self.limit),
            ("law", &self.law),
            ("drive_fault", &self.drive_fault),
            ("requested", &self.requested),
            ("emergency_stop_input", &self.emergency_stop_input),
        ]
    }

    /// The master's stop policy (every class not named: SS1, as before `[stop]` existed).
    pub fn policy(&self) -> armbus_firmware::runtime::StopPolicy {
        self.over(armbus_firmware::runtime::StopPolicy::default())
    }

    /// The master's stop policy for an arm with holding brakes (`brakes`: every class not named
    /// SS1, the stop then the brakes) or without (every class not named as
    /// `StopPolicy::brakeless_arm`: SS2 for a lost, faulted or nonsense-reading drive).
    pub fn policy_for_arm(&self, brakes: bool) -> armbus_firmware::runtime::StopPolicy {
        use armbus_firmware::runtime::StopPolicy;
        self.over(if brakes { StopPolicy::default() } else { StopPolicy::brakeless_arm() })
    }

    /// The classes named here over `default`.
    fn over(&self, default: armbus_firmware::runtime::StopPolicy) -> armbus_firmware::runtime::StopPolicy {
        let get = |v: &Option<String>, d| v.as_deref().and_then(stop_category).unwrap_or(d);
        armbus_firmware::runtime::StopPolicy {
            missing_reply: get(&self.missing_reply, default.missing_reply),
            limit: get(&self.limit, default.limit),
            law: get(&self.law, default.law),
            drive_fault: get(&self.drive_fault, default.drive_fault),
            requested: get(&self.requested, default.requested),
            emergency_stop_input: get(&self.emergency_stop_input, default.emergency_stop_input),
        }
    }
}

/// `[drive]`: non-idealities of every simulated drive, all off by default (an ideal torque
/// source: only the protocol's own quantisation differs from the continuous model).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSpec {
    /// Time constant of a first-order lag from command to torque, s.
    #[serde(default)]
    pub torque_lag_s: f64,
    /// Peak torque the power stage can give, N·m (absent: no saturation beyond `torque_limit`).
    pub torque_saturation_nm: Option<f64>,
    /// Encoder counts per revolution (0: exact).
    #[serde(default)]
    pub encoder_counts_per_rev: u32,
    /// Viscous friction of the drive train, N·m·s/rad.
    #[serde(default)]
    pub viscous_nm_s_rad: f64,
    /// Coulomb friction of the drive train, N·m.
    #[serde(default)]
    pub coulomb_nm: f64,
    /// Standard deviation of the position measurement noise, rad.
    #[serde(default)]
    pub noise_position_rad: f64,
    /// Standard deviation of the velocity measurement noise, rad/s.
    #[serde(default)]
    pub noise_velocity_rad_s: f64,
    /// Seed of the measurement noise (each drive derives its own stream from it).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Drive-local damping (`docs/protocol.md` §3.4): the cycle frames carry each joint's damping
    /// and the drives run `τ = τ_ff − d q̇` at `local_loop_hz`.
    #[serde(default)]
    pub local_damping: bool,
    /// Rate of the drives' local damping loops, Hz (default 20 000).
    #[serde(default = "default_local_loop_hz")]
    pub local_loop_hz: u32,
    /// Fraction of each joint's velocity-gain diagonal handed to its drive, 0..=1 (default 1).
    #[serde(default = "default_damping_fraction")]
    pub damping_fraction: f64,
    /// The drives' `damping_max`, N·m·s/rad (absent: the protocol default).
    pub damping_max_nm_s_rad: Option<f64>,
    /// Cut-off of the drives' first-order velocity filter, Hz (0: none).
    #[serde(default)]
    pub velocity_filter_hz: f64,
    /// On drives that take a rated torque (0x6076): each joint's drive's, N·m, joint order
    /// (absent: 10 N·m each). Target torques go over the bus in per mille of it.
    #[serde(default)]
    pub rated_torque_nm: Vec<f64>,
}

fn default_local_loop_hz() -> u32 {
    20_000
}

fn default_damping_fraction() -> f64 {
    1.0
}

/// A scenario without `[drive]` gets the same defaults as an empty `[drive]`.
impl Default for DriveSpec {
    fn default() -> Self {
        Self {
            torque_lag_s: 0.0,
            torque_saturation_nm: None,
            encoder_counts_per_rev: 0,
            viscous_nm_s_rad: 0.0,
            coulomb_nm: 0.0,
            noise_position_rad: 0.0,
            noise_velocity_rad_s: 0.0,
            seed: default_seed(),
            local_damping: false,
            local_loop_hz: default_local_loop_hz(),
            damping_fraction: default_damping_fraction(),
            damping_max_nm_s_rad: None,
            velocity_filter_hz: 0.0,
            rated_torque_nm: Vec::new(),
        }
    }
}

fn default_seed() -> u64 {
    1
}

fn default_duration() -> f64 {
    5.0
}

/// `[arm]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    /// `"r2"`, the default arm, or `"openarm"`, the OpenArm v1.0 arm.
    pub builtin: Option<String>,
    /// A URDF file (relative to the scenario file).
    pub urdf: Option<PathBuf>,
    /// Tip frame of the URDF.
    pub tip: Option<String>,
    /// URDF joints to freeze.
    #[serde(default)]
    pub fix: Vec<String>,
    /// Gravity, m/s² (default 0, 0, −9.81).
    pub gravity: Option<[f64; 3]>,
    /// The simulated joints' mechanical end stops past their position limits (default `true`;
    /// `docs/control.md`, "The simulated joints' end stops").
    pub end_stops: Option<bool>,
    /// The end stops' natural frequency for each joint's own inertia, rad/s (default 500; at most
    /// [`limits::MAX_END_STOP_FREQUENCY_RAD_S`], which the plant's 0.1 ms steps integrate).
    pub end_stop_frequency_rad_s: Option<f64>,
}

/// `[control]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    /// Control period, µs.
    pub period_us: u32,
    /// Laws to run, by name.
    pub laws: Vec<String>,
    /// Periods between the state sample and the command taking effect, as the gain check models
    /// it: 0 (the lockstep simulator collapses the delay) or 1 (the bus runtime, protocol §3.3).
    /// Default: 0 on the ideal bus, 1 on `fd` and `classic`.
    pub delay_periods: Option<u8>,
    /// When the drives apply a command (parameter `command_timing`, protocol §3.3): 0 on receipt
    /// (default), 1 at the next SYNC.
    #[serde(default)]
    pub command_timing: u8,
}

/// A gain: scalar (× I), diagonal, or full matrix.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum GainValue {
    /// Multiple of the identity.
    Scalar(f64),
    /// Diagonal.
    Diagonal(Vec<f64>),
    /// Full matrix, row-major.
    Matrix(Vec<Vec<f64>>),
}

/// `[gains]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainSpec {
    /// Cartesian stiffness.
    #[serde(rename = "K")]
    pub k: GainValue,
    /// Cartesian damping.
    #[serde(rename = "B")]
    pub b: GainValue,
    /// Joint stiffness.
    #[serde(rename = "Kj", default = "zero_gain")]
    pub kj: GainValue,
    /// Joint damping.
    #[serde(rename = "Bj")]
    pub bj: GainValue,
}

fn zero_gain() -> GainValue {
    GainValue::Scalar(0.0)
}

/// `[start]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Joint positions, rad.
    pub q: Vec<f64>,
}

/// `[[force]]`: a wrench at the tool over time.
///
/// * `step`: `wrench` from `t_s` on;
/// * `ramp`: from 0 at `t_s` to `wrench` at `t_s + duration_s`, then held;
/// * `sine`: `wrench · sin(2π frequency_hz (t − t_s))` from `t_s` (for `duration_s` if given);
/// * `impulse`: `wrench` from `t_s` for `duration_s` (a rectangular pulse).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceSpec {
    /// `"step"`, `"ramp"`, `"sine"` or `"impulse"`.
    pub kind: String,
    /// Start time, s.
    pub t_s: f64,
    /// Wrench (N, N·m), world axes: the final value, amplitude or pulse height.
    pub wrench: [f64; 6],
    /// Ramp time, pulse length, or how long a sine lasts, s.
    pub duration_s: Option<f64>,
    /// Sine frequency, Hz.
    pub frequency_hz: Option<f64>,
}

impl ForceSpec {
    /// The scale of `wrench` at time `t` (s).
    pub fn factor(&self, t: f64) -> f64 {
        let dt = t - self.t_s;
        if dt < -1e-12 {
            return 0.0;
        }
        let d = self.duration_s.unwrap_or(f64::INFINITY);
        match self.kind.as_str() {
            "step" => 1.0,
            "ramp" => (dt / d).clamp(0.0, 1.0),
            "sine" if dt <= d => (std::f64::consts::TAU * self.frequency_hz.unwrap_or(0.0) * dt).sin(),
            "impulse" if dt < d => 1.0,
            _ => 0.0,
        }
    }
}

/// `[bus]`: which bus the run uses.
///
/// * `ideal` (default): the in-process bus with the command delay collapsed (drives reply with the
///   state at the end of the period), as the paper's continuous-time results need;
/// * `fd`, `classic`: the in-process bus with the protocol's real timing (replies latched at SYNC,
///   a command takes effect one period after the state it was computed from) and that bus kind's
///   frames; the bus load reported is the timing model's (`armbus budget`) for these bit rates.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSpec {
    /// `ideal`, `fd` or `classic`.
    pub kind: String,
    /// Nominal bit rate, bit/s.
    #[serde(default = "default_nominal")]
    pub nominal_bps: u32,
    /// CAN FD data bit rate, bit/s.
    #[serde(default = "default_data")]
    pub data_bps: u32,
    /// The drives' protocol: one of the caller's [`Catalog`] (default `armbus`,
    /// `docs/protocol.md`); what the format checks of each is its [`ProfileRules`], the rest is the
    /// profile's own (`docs/profiles.md`).
    #[serde(default = "default_profile")]
    pub profile: String,
    /// On a profile that carries one ([`ProfileRules::gripper`]): one more motor after the joints',
    /// the gripper's, brought up with the others and holding its position with its own PD.
    #[serde(default)]
    pub gripper: bool,
    /// The rules of `profile`, looked up in the caller's [`Catalog`] when the scenario is loaded.
    #[serde(skip, default = "unlooked")]
    rules: &'static ProfileRules,
}

fn unlooked() -> &'static ProfileRules {
    &ProfileRules::UNLOOKED
}

fn default_profile() -> String {
    "armbus".into()
}

/// What the scenario format, and the wings below the profiles' registry, know of a drive profile:
/// its name, its bus budget and the checks of its `[bus]` and `[drive]`. Each profile's row is in
/// its folder (`crate::profiles`); the format takes them from its caller, in a [`Catalog`].
#[derive(Debug, Clone, Copy)]
pub struct ProfileRules {
    /// The name of `[bus] profile`.
    pub name: &'static str,
    /// The timing model's profile (`bus_load` of a run, `armbus budget`).
    pub budget: armbus_protocol::timing::budget::Profile,
    /// `[bus] gripper` may add a motor.
    pub gripper: bool,
    /// Only on classic CAN: what a `[bus] kind` other than `classic` is told.
    pub classic_only: Option<&'static str>,
    /// How the drives damp (the gain check's drive loop, the `[drive]` checks).
    pub drive: DriveRule,
}

/// Two rows are the same when they name the same profile (a catalog has one row per name).
impl PartialEq for ProfileRules {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl ProfileRules {
    /// The rules of a bus before loading has looked its profile up in the caller's [`Catalog`]
    /// (a [`BusSpec::default`]): the default profile's name, nothing checked beyond the format's own.
    pub const UNLOOKED: Self = Self {
        name: "armbus",
        budget: armbus_protocol::timing::budget::Profile::Armbus,
        gripper: false,
        classic_only: None,
        drive: DriveRule::Written,
    };
}

/// How a profile's drives damp: what the gain check models and which `[drive]` settings apply.
#[derive(Debug, Clone, Copy)]
pub enum DriveRule {
    /// As `[drive]` says (drive-local damping on `local_damping`).
    Written,
    /// The motors' own `kd` is the drive-local damping, always on, clamped at `kd_max()` N·m·s/rad,
    /// their loop at [`Scenario::motor_loop_hz`]; the commands always act a period after the
    /// replies they use. `[drive] local_damping` is refused with `refusal`.
    MotorKd {
        /// The smallest `kd` limit of the motors, N·m·s/rad.
        kd_max: fn() -> f64,
        /// What a `[drive] local_damping` is told.
        refusal: &'static str,
    },
    /// The drives' velocity gain is set at bring-up from the law's diagonal at the start pose
    /// (an UNSIGNED32 in µN·m·s/rad), their loop at [`Scenario::motor_loop_hz`], the exact speed.
    GainAtBringUp {
        /// The drives' mode that damps so, as `armbus gains` names it.
        mode: &'static str,
    },
}

/// What the scenario format is told of the drive profiles by its caller (the registry,
/// `crate::profiles::CATALOG`): each profile's [`ProfileRules`], and the built-in scenarios
/// (`host-sim/scenarios/<name>.toml`, each profile's in its folder), by name and text.
#[derive(Debug, Clone, Copy)]
pub struct Catalog {
    /// The profiles' rules, in the order of the command line's help.
    pub profiles: &'static [ProfileRules],
    /// The built-in scenarios: name, TOML text.
    pub scenarios: &'static [(&'static str, &'static str)],
}

impl Catalog {
    /// The rules of the profile named `name`.
    pub fn rules(&self, name: &str) -> Option<&'static ProfileRules> {
        self.profiles.iter().find(|r| r.name == name)
    }

    /// The names of `[bus] profile`.
    pub fn profile_names(&self) -> Vec<&'static str> {
        self.profiles.iter().map(|r| r.name).collect()
    }

    /// The names of the built-in scenarios.
    pub fn scenario_names(&self) -> Vec<&'static str> {
        self.scenarios.iter().map(|(n, _)| *n).collect()
    }

    /// The text of a built-in scenario.
    pub fn scenario_text(&self, name: &str) -> Option<&'static str> {
        self.scenarios.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
    }
}

fn default_nominal() -> u32 {
    1_000_000
}

fn default_data() -> u32 {
    5_000_000
}

impl Default for BusSpec {
    fn default() -> Self {
        Self {
            kind: "ideal".into(),
            nominal_bps: default_nominal(),
            data_bps: default_data(),
            profile: default_profile(),
            gripper: false,
            rules: unlooked(),
        }
    }
}

impl BusSpec {
    /// `true` for the real timing (one period of command delay).
    pub fn real_timing(&self) -> bool {
        self.kind != "ideal"
    }

    /// The rules of the profile this bus names, as loading found them in the caller's [`Catalog`]
    /// ([`ProfileRules::UNLOOKED`] on a bus that was not loaded).
    pub fn rules(&self) -> &'static ProfileRules {
        self.rules
    }

    /// The motors on this bus for `joints` joints: one more with a gripper, on a profile that
    /// carries one.
    pub fn motors(&self, joints: usize) -> usize {
        joints + usize::from(self.gripper && self.rules().gripper)
    }
}

/// `[wall]`: a spring-damper wall the tool can touch (the half-space `normal · p > offset_m`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// Outward normal of the solid side (normalised on use).
    pub normal: [f64; 3],
    /// Plane offset along the normal, m.
    pub offset_m: f64,
    /// Stiffness, N/m.
    pub stiffness_n_m: f64,
    /// Damping, N·s/m.
    pub damping_n_s_m: f64,
}

/// `[gain_check]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GainCheckSpec {
    /// More joint configurations to check, rad.
    #[serde(default)]
    pub configurations: Vec<Vec<f64>>,
    /// On a profile whose motors' `kd` is the damping ([`DriveRule::MotorKd`]), where `armbus demo`
    /// checks every law at the bus rate before it runs (the exact discrete-time model with the
    /// motors' `kd` at their loop rate, the rest over the bus): a law the check finds unstable runs with every gain scaled by 0.9 × the largest
    /// stable scale; off (default), its run is refused.
    #[serde(default)]
    pub fit: bool,
}

use crate::formats::field::err;
pub use crate::formats::field::{limits, ScenarioError};

impl Scenario {
    /// Parses TOML text, its profile one of `catalog`'s; `base` resolves a relative URDF path.
    pub fn parse_with(text: &str, base: Option<&Path>, catalog: &Catalog) -> Result<Self, ScenarioError> {
        let mut s: Scenario = toml::from_str(text).map_err(|e| {
            let field = e.span().map(|sp| locate(text, sp.start)).unwrap_or_else(|| "scenario".into());
            err(&field, e.message().to_string())
        })?;
        if let (Some(base), Some(u)) = (base, s.arm.urdf.as_ref()) {
            if u.is_relative() {
                s.arm.urdf = Some(base.join(u));
            }
        }
        s.validate(catalog)?;
        Ok(s)
    }

    /// A built-in scenario of `catalog` by name, or a file.
    pub fn load_with(name_or_path: &str, catalog: &Catalog) -> Result<Self, ScenarioError> {
        match catalog.scenario_text(name_or_path) {
            Some(text) => Self::parse_with(text, None, catalog),
            None => {
                let path = name_or_path;
                let p = Path::new(path);
                let text = std::fs::read_to_string(p).map_err(|e| {
                    let names = catalog.scenario_names().join(", ");
                    err(path, format!("cannot read ({e}); built-in scenarios are {names}"))
                })?;
                Self::parse_with(&text, p.parent(), catalog)
            }
        }
    }

    fn validate(&mut self, catalog: &Catalog) -> Result<(), ScenarioError> {
        use limits::*;
        if !is_identifier(&self.name) {
            return Err(err(
                "name",
                format!(
                    "`{}` is not a name: 1..={NAME_MAX_LEN} letters, digits, `-` or `_` (it names the output folder)",
                    self.name
                ),
            ));
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= MAX_DURATION_S) {
            return Err(err("duration_s", format!("must be a number of seconds in (0, {MAX_DURATION_S}]")));
        }
        for (key, value) in self.stop.fields() {
            if let Some(v) = value {
                if stop_category(v).is_none() {
                    return Err(err(
                        &format!("stop.{key}"),
                        format!("`{v}` is not a stop category: \"SS1\", \"SS2\" or \"STO\""),
                    ));
                }
            }
        }
        if self.stop.emergency_stop_input.as_deref() == Some("SS2") {
            return Err(err(
                "stop.emergency_stop_input",
                "an emergency stop is category 0 or 1 (IEC 60204-1): \"SS1\" or \"STO\"",
            ));
        }
        if let Some(w) = self.arm.end_stop_frequency_rad_s {
            if !(w.is_finite() && w > 0.0 && w <= MAX_END_STOP_FREQUENCY_RAD_S) {
                return Err(err(
                    "arm.end_stop_frequency_rad_s",
                    format!("must be a frequency in (0, {MAX_END_STOP_FREQUENCY_RAD_S}] rad/s"),
                ));
            }
            if self.arm.end_stops == Some(false) {
                return Err(err("arm.end_stop_frequency_rad_s", "the end stops are off (end_stops = false)"));
            }
        }
        let (lo, hi) = period_range_us();
        if !(lo..=hi).contains(&self.control.period_us) {
            return Err(err(
                "control.period_us",
                format!("{} µs: a drive accepts {lo}..={hi} µs (parameter control_period)", self.control.period_us),
            ));
        }
        if let Some(g) = self.arm.gravity {
            if g.iter().any(|x| !(x.is_finite() && x.abs() <= MAX_GRAVITY_M_S2)) {
                return Err(err(
                    "arm.gravity",
                    format!("must be finite, each component within ±{MAX_GRAVITY_M_S2} m/s²"),
                ));
            }
        }
        if self.bus.real_timing() {
            if !(MIN_BIT_RATE_BPS..=MAX_NOMINAL_BPS).contains(&self.bus.nominal_bps) {
                return Err(err("bus.nominal_bps", format!("must be {MIN_BIT_RATE_BPS}..={MAX_NOMINAL_BPS} bit/s")));
            }
            if self.bus.kind == "fd" && !(self.bus.nominal_bps..=MAX_DATA_BPS).contains(&self.bus.data_bps) {
                return Err(err("bus.data_bps", format!("must be from the nominal rate to {MAX_DATA_BPS} bit/s")));
            }
        }
        self.validate_gains()?;
        if !["ideal", "fd", "classic"].contains(&self.bus.kind.as_str()) {
            return Err(err("bus.kind", format!("unknown bus `{}`; known: ideal, fd, classic", self.bus.kind)));
        }
        let Some(rules) = catalog.rules(&self.bus.profile) else {
            return Err(err(
                "bus.profile",
                format!("unknown profile `{}`; known: {}", self.bus.profile, catalog.profile_names().join(", ")),
            ));
        };
        self.bus.rules = rules;
        if self.bus.gripper && !rules.gripper {
            let with: Vec<&str> = catalog.profiles.iter().filter(|r| r.gripper).map(|r| r.name).collect();
            return Err(err("bus.gripper", format!("a gripper motor needs profile = \"{}\"", with.join("\" or \""))));
        }
        if let Some(why) = rules.classic_only.filter(|_| self.bus.kind != "classic") {
            return Err(err("bus.kind", why));
        }
        for (j, r) in self.drive.rated_torque_nm.iter().enumerate() {
            // Per mille of it goes in an INTEGER16 and 0x6076 holds mN·m in an UNSIGNED32.
            if !(r.is_finite() && *r >= 0.001 && *r <= 1.0e6) {
                return Err(err(&format!("drive.rated_torque_nm[{j}]"), "must be a number in [0.001, 1000000] N·m"));
            }
        }
        if self.control.command_timing > 1 {
            return Err(err("control.command_timing", "must be 0 (on receipt) or 1 (at the next SYNC)"));
        }
        if self.control.delay_periods.is_some_and(|d| d > 1) {
            return Err(err("control.delay_periods", "must be 0 or 1"));
        }
        if self.control.laws.is_empty() {
            return Err(err("control.laws", "name at least one law"));
        }
        for (i, l) in self.control.laws.iter().enumerate() {
            if !LAW_NAMES.contains(&l.as_str()) {
                return Err(err(
                    &format!("control.laws[{i}]"),
                    format!("unknown law `{l}`; known: {}", LAW_NAMES.join(", ")),
                ));
            }
        }
        match (&self.arm.builtin, &self.arm.urdf) {
            (Some(_), Some(_)) => return Err(err("arm", "give either builtin or urdf, not both")),
            (Some(b), None) if !crate::formats::urdf::BUILT_IN_ARMS.contains(&b.as_str()) => {
                return Err(err(
                    "arm.builtin",
                    format!("unknown arm `{b}`; built-in: {}", crate::formats::urdf::BUILT_IN_ARMS.join(", ")),
                ))
            }
            _ => {}
        }
        if self.start.q.iter().any(|x| !x.is_finite()) {
            return Err(err("start.q", "must be finite numbers"));
        }
        for (i, f) in self.forces.iter().enumerate() {
            let field = |k: &str| format!("force[{i}].{k}");
            if !["step", "ramp", "sine", "impulse"].contains(&f.kind.as_str()) {
                return Err(err(
                    &field("kind"),
                    format!("unknown kind `{}`; known: step, ramp, sine, impulse", f.kind),
                ));
            }
            if !(f.t_s.is_finite() && (0.0..=limits::MAX_DURATION_S).contains(&f.t_s)) {
                return Err(err(&field("t_s"), format!("must be a time in [0, {}] s", limits::MAX_DURATION_S)));
            }
            if f.wrench.iter().any(|x| !(x.is_finite() && x.abs() <= limits::MAX_WRENCH)) {
                return Err(err(
                    &field("wrench"),
                    format!("must be finite, each component within ±{} N or N·m", limits::MAX_WRENCH),
                ));
            }
            let positive = |v: Option<f64>| v.is_some_and(|x| x.is_finite() && x > 0.0 && x <= limits::MAX_DURATION_S);
            if matches!(f.kind.as_str(), "ramp" | "impulse") && !positive(f.duration_s) {
                return Err(err(
                    &field("duration_s"),
                    format!("a {} needs a positive duration_s, at most {} s", f.kind, limits::MAX_DURATION_S),
                ));
            }
            if f.kind == "sine"
                && !f.frequency_hz.is_some_and(|x| x.is_finite() && x > 0.0 && x <= limits::MAX_FREQUENCY_HZ)
            {
                return Err(err(
                    &field("frequency_hz"),
                    format!("a sine needs a frequency_hz in (0, {}]", limits::MAX_FREQUENCY_HZ),
                ));
            }
        }
        let d = &self.drive;
        let bounded = [
            ("drive.torque_lag_s", d.torque_lag_s, limits::MAX_TORQUE_LAG_S),
            ("drive.viscous_nm_s_rad", d.viscous_nm_s_rad, limits::MAX_DRIVE_NM),
            ("drive.coulomb_nm", d.coulomb_nm, limits::MAX_DRIVE_NM),
            ("drive.noise_position_rad", d.noise_position_rad, limits::MAX_NOISE),
            ("drive.noise_velocity_rad_s", d.noise_velocity_rad_s, limits::MAX_NOISE),
            ("drive.torque_saturation_nm", d.torque_saturation_nm.unwrap_or(0.0), limits::MAX_DRIVE_NM),
        ];
        for (field, v, max) in bounded {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(err(field, format!("must be a number in [0, {max}]")));
            }
        }
        if !(d.damping_fraction.is_finite() && (0.0..=1.0).contains(&d.damping_fraction)) {
            return Err(err("drive.damping_fraction", "must be a number in [0, 1]"));
        }
        if !(d.velocity_filter_hz.is_finite() && (0.0..=limits::MAX_FILTER_HZ).contains(&d.velocity_filter_hz)) {
            return Err(err("drive.velocity_filter_hz", format!("must be a number in [0, {}]", limits::MAX_FILTER_HZ)));
        }
        if let Some(m) = d.damping_max_nm_s_rad {
            if !(m.is_finite() && m > 0.0 && m <= 1.0e4) {
                return Err(err("drive.damping_max_nm_s_rad", "must be a number in (0, 10000]"));
            }
        }
        if let DriveRule::MotorKd { refusal, .. } = self.bus.rules().drive {
            if d.local_damping {
                return Err(err("drive.local_damping", refusal));
            }
            if d.local_loop_hz != 0 && !(1_000..=100_000).contains(&d.local_loop_hz) {
                return Err(err("drive.local_loop_hz", "must be in 1000..=100000 (the motors' MIT loop rate)"));
            }
        }
        if d.local_damping {
            if !(1_000..=100_000).contains(&d.local_loop_hz) {
                return Err(err("drive.local_loop_hz", "must be in 1000..=100000 (the parameter's range)"));
            }
            let ticks = u64::from(self.control.period_us) * u64::from(d.local_loop_hz);
            if ticks % 1_000_000 != 0 || ticks < 1_000_000 {
                return Err(err(
                    "drive.local_loop_hz",
                    "must tick a whole number of times (at least once) per control period",
                ));
            }
        }
        crate::formats::motion::validate(self.motion.as_ref(), &self.targets, self.duration_s)?;
        for (i, f) in self.faults.iter().enumerate() {
            f.validate().map_err(|e| err(&format!("fault[{i}].{}", e.field), e.reason))?;
        }
        if let Some(w) = &self.wall {
            let n = (w.normal[0] * w.normal[0] + w.normal[1] * w.normal[1] + w.normal[2] * w.normal[2]).sqrt();
            if !(n.is_finite() && n > 1e-9) {
                return Err(err("wall.normal", "must be a non-zero vector"));
            }
            let ok = w.offset_m.is_finite()
                && w.offset_m.abs() <= limits::MAX_WALL_OFFSET_M
                && (0.0..=limits::MAX_WALL_STIFFNESS_N_M).contains(&w.stiffness_n_m)
                && (0.0..=limits::MAX_WALL_DAMPING_N_S_M).contains(&w.damping_n_s_m);
            if !ok {
                return Err(err(
                    "wall",
                    format!(
                        "offset within ±{} m, stiffness in [0, {}] N/m, damping in [0, {}] N·s/m",
                        limits::MAX_WALL_OFFSET_M,
                        limits::MAX_WALL_STIFFNESS_N_M,
                        limits::MAX_WALL_DAMPING_N_S_M
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Every gain value finite and within [`limits::MAX_GAIN`] (definiteness is checked where the
    /// joint count is known, [`Scenario::gains`]).
    fn validate_gains(&self) -> Result<(), ScenarioError> {
        for (field, g) in [
            ("gains.K", &self.gains.k),
            ("gains.B", &self.gains.b),
            ("gains.Kj", &self.gains.kj),
            ("gains.Bj", &self.gains.bj),
        ] {
            let values: Vec<f64> = match g {
                GainValue::Scalar(s) => vec![*s],
                GainValue::Diagonal(d) => d.clone(),
                GainValue::Matrix(m) => m.iter().flatten().copied().collect(),
            };
            if values.iter().any(|x| !(x.is_finite() && x.abs() <= limits::MAX_GAIN)) {
                return Err(err(field, format!("must be finite numbers within ±{}", limits::MAX_GAIN)));
            }
        }
        Ok(())
    }

    /// The command delay the gain check assumes, periods.
    pub fn delay_periods(&self) -> u8 {
        // A motor-kd profile's master's commands always act a period after the replies they use.
        let motor_kd = matches!(self.bus.rules().drive, DriveRule::MotorKd { .. });
        self.control.delay_periods.unwrap_or(u8::from(self.bus.real_timing() || motor_kd))
    }

    /// The drives' own loop rate, Hz (`[drive] local_loop_hz`, default 20 kHz).
    pub fn motor_loop_hz(&self) -> u32 {
        if self.drive.local_loop_hz > 0 {
            self.drive.local_loop_hz
        } else {
            default_local_loop_hz()
        }
    }

    /// Gravity of the arm, m/s² (`arm.gravity`, default 9.81 m/s² down the world z axis).
    pub fn gravity_m_s2(&self) -> nalgebra::Vector3<f64> {
        self.arm.gravity.map(nalgebra::Vector3::from).unwrap_or(nalgebra::Vector3::new(0.0, 0.0, -9.81))
    }

    /// The control period.
    pub fn period(&self) -> armbus_firmware::period::Period {
        armbus_firmware::period::Period::from_us(self.control.period_us)
    }

    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        self.period().seconds_f64()
    }

    /// The gains for N joints.
    pub fn gains<const N: usize>(&self) -> Result<Gains<f64, N>, ScenarioError> {
        Ok(Gains {
            stiffness: matrix::<6>(&self.gains.k, "gains.K")?,
            damping: matrix::<6>(&self.gains.b, "gains.B")?,
            joint_stiffness: matrix::<N>(&self.gains.kj, "gains.Kj")?,
            joint_damping: matrix::<N>(&self.gains.bj, "gains.Bj")?,
        })
    }

    /// Start configuration for N joints.
    pub fn start<const N: usize>(&self) -> Result<SVector<f64, N>, ScenarioError> {
        vector::<N>(&self.start.q, "start.q")
    }

    /// Start plus the extra gain-check configurations.
    pub fn configurations<const N: usize>(&self) -> Result<Vec<SVector<f64, N>>, ScenarioError> {
        let mut v = vec![self.start::<N>()?];
        for (i, c) in self.gain_check.configurations.iter().enumerate() {
            v.push(vector::<N>(c, &format!("gain_check.configurations[{i}]"))?);
        }
        Ok(v)
    }
}

/// The law names a scenario may use.
pub const LAW_NAMES: [&str; 8] =
    ["min-accel", "gauss", "eq17-identity", "eq17-inertia", "inverse-dynamics", "khatib", "impedance", "hogan"];

/// The law of a name (see [`LAW_NAMES`]).
pub fn law<const N: usize>(name: &str) -> Option<Law<f64, N>> {
    Some(match name {
        "min-accel" => Law::MinAcceleration,
        "gauss" => Law::Gauss,
        "eq17-identity" => Law::LoadSensorFree { weighting: Weighting::Identity },
        "eq17-inertia" => Law::LoadSensorFree { weighting: Weighting::Inertia },
        "inverse-dynamics" => Law::inverse_dynamics(),
        "khatib" => Law::khatib(),
        "impedance" => Law::impedance(Matrix6::identity()),
        "hogan" => Law::hogan(Matrix6::identity()),
        _ => return None,
    })
}

fn vector<const N: usize>(v: &[f64], field: &str) -> Result<SVector<f64, N>, ScenarioError> {
    if v.len() != N {
        return Err(err(field, format!("has {} values, the arm has {N} joints", v.len())));
    }
    Ok(SVector::from_column_slice(v))
}

fn matrix<const D: usize>(g: &GainValue, field: &str) -> Result<SMatrix<f64, D, D>, ScenarioError> {
    let m = match g {
        GainValue::Scalar(s) => SMatrix::<f64, D, D>::identity() * *s,
        GainValue::Diagonal(d) => {
            if d.len() != D {
                return Err(err(field, format!("diagonal has {} values, {D} expected", d.len())));
            }
            SMatrix::<f64, D, D>::from_diagonal(&SVector::from_column_slice(d))
        }
        GainValue::Matrix(rows) => {
            if rows.len() != D || rows.iter().any(|r| r.len() != D) {
                return Err(err(field, format!("matrix must be {D}×{D}")));
            }
            SMatrix::<f64, D, D>::from_fn(|i, j| rows[i][j])
        }
    };
    if m.iter().any(|x| !x.is_finite()) {
        return Err(err(field, "must be finite"));
    }
    if (m - m.transpose()).amax() > 1e-12 * m.amax().max(1.0) {
        return Err(err(field, "must be symmetric"));
    }
    if armbus_firmware::linalg::symmetric_eigen(&m, 40).0.iter().any(|&e| e < -1e-12 * m.amax().max(1.0)) {
        return Err(err(field, "must be positive semi-definite"));
    }
    Ok(m)
}

/// The dotted key path at a byte offset of the TOML text (best effort: the table header and key).
fn locate(text: &str, offset: usize) -> String {
    let upto = &text[..offset.min(text.len())];
    let mut table = String::new();
    for line in upto.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            table = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        }
    }
    let line = upto.lines().last().unwrap_or("");
    let key = line.split('=').next().unwrap_or("").trim();
    match (table.is_empty(), key.is_empty() || key.starts_with('[')) {
        (true, true) => "scenario".into(),
        (true, false) => key.into(),
        (false, true) => table,
        (false, false) => format!("{table}.{key}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER_SIM2: &str = include_str!("../../scenarios/paper-sim2.toml");

    /// The format's own catalog for its tests: one profile, checked by the format alone, and the
    /// papers' two scenarios (the registry's catalog is tested in `crate::profiles`).
    const CATALOG: Catalog = Catalog {
        profiles: &[ProfileRules::UNLOOKED],
        scenarios: &[("paper-sim1", include_str!("../../scenarios/paper-sim1.toml")), ("paper-sim2", PAPER_SIM2)],
    };

    impl Scenario {
        fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
            Self::load_with(name_or_path, &CATALOG)
        }
        fn parse(text: &str, base: Option<&Path>) -> Result<Self, ScenarioError> {
            Self::parse_with(text, base, &CATALOG)
        }
    }

    #[test]
    fn built_ins_parse_and_carry_the_papers_gains() {
        let s = Scenario::load("paper-sim2").unwrap();
        let g = s.gains::<7>().unwrap();
        assert_eq!(g, Gains::paper_sim2());
        assert_eq!(Scenario::load("paper-sim1").unwrap().gains::<7>().unwrap(), Gains::paper_sim1());
        assert!((s.period_s() - 1e-4).abs() < 1e-18);
        assert_eq!(s.configurations::<7>().unwrap().len(), 1);
    }

    #[test]
    fn force_profiles() {
        let f = |kind: &str, d: Option<f64>, hz: Option<f64>| ForceSpec {
            kind: kind.into(),
            t_s: 1.0,
            wrench: [0.0; 6],
            duration_s: d,
            frequency_hz: hz,
        };
        assert_eq!((f("step", None, None).factor(0.99), f("step", None, None).factor(1.0)), (0.0, 1.0));
        assert_eq!(f("ramp", Some(2.0), None).factor(2.0), 0.5);
        assert_eq!(f("ramp", Some(2.0), None).factor(9.0), 1.0);
        assert!((f("sine", None, Some(0.25)).factor(2.0) - 1.0).abs() < 1e-12);
        assert_eq!(f("sine", Some(0.5), Some(1.0)).factor(2.0), 0.0);
        assert_eq!(
            (f("impulse", Some(0.01), None).factor(1.005), f("impulse", Some(0.01), None).factor(1.02)),
            (1.0, 0.0)
        );
    }

    /// `[arm] end_stops` and `end_stop_frequency_rad_s` reach the plant; absurd ones are refused
    /// with the field named.
    #[test]
    fn end_stops_are_set_and_checked() {
        use crate::rig::assemble::set_end_stops;
        use crate::sim::plant::{EndStops, Plant};
        let with = |extra: &str| PAPER_SIM2.replacen("[arm]", &format!("[arm]\n{extra}"), 1);
        let q0 = nalgebra::SVector::<f64, 7>::from_column_slice(&[0.0, 0.5, 0.0, 1.0, 0.0, 0.5, 0.0]);
        let model = armbus_firmware::model::Model::<f64, 7>::r2();
        let plant_for = |text: &str| {
            let s = Scenario::parse(text, None).unwrap();
            let mut p = Plant::new(model, q0);
            set_end_stops(&mut p, &s, &q0);
            p.end_stops
        };
        assert_eq!(plant_for(PAPER_SIM2), Some(EndStops::sized_for(&model, &q0)), "on by default");
        assert_eq!(plant_for(&with("end_stops = false")), None);
        let soft = plant_for(&with("end_stop_frequency_rad_s = 100.0")).unwrap();
        let default = EndStops::sized_for(&model, &q0);
        assert!(
            (soft.stiffness_nm_rad[1] * 25.0 - default.stiffness_nm_rad[1]).abs() < 1e-6 * default.stiffness_nm_rad[1]
        );
        for bad in
            ["end_stop_frequency_rad_s = 0.0", "end_stop_frequency_rad_s = 1e9", "end_stop_frequency_rad_s = nan"]
        {
            let e = Scenario::parse(&with(bad), None).unwrap_err();
            assert!(e.to_string().contains("arm.end_stop_frequency_rad_s"), "{bad}: {e}");
        }
        let e = Scenario::parse(&with("end_stops = false\nend_stop_frequency_rad_s = 100.0"), None).unwrap_err();
        assert!(e.to_string().contains("end stops are off"), "{e}");
    }

    #[test]
    fn errors_name_the_field() {
        let bad = PAPER_SIM2.replace("period_us = 100", "period_us = \"fast\"");
        let e = Scenario::parse(&bad, None).unwrap_err();
        assert_eq!(e.field, "control.period_us", "{e}");
        let bad = PAPER_SIM2.replace("laws = [\"min-accel\", \"gauss\"]", "laws = [\"pid\"]");
        let e = Scenario::parse(&bad, None).unwrap_err();
        assert_eq!(e.field, "control.laws[0]");
        assert!(e.reason.contains("unknown law `pid`"));
        let bad = PAPER_SIM2.replace("B = 80.0", "B = 80.0\nBogus = 1");
        let e = Scenario::parse(&bad, None).unwrap_err();
        assert!(e.reason.contains("unknown field `Bogus`"), "{e}");
        let s =
            Scenario::parse(&PAPER_SIM2.replace("Kj = [0.0, 0.0, 200.0, 0.0, 0.0, 0.0, 0.0]", "Kj = [1.0, 2.0]"), None)
                .unwrap();
        let e = s.gains::<7>().unwrap_err();
        assert_eq!(e.field, "gains.Kj");
        let s = Scenario::parse(&PAPER_SIM2.replace("K = 200.0", "K = -1.0"), None).unwrap();
        assert!(s.gains::<7>().unwrap_err().reason.contains("semi-definite"));
        assert!(Scenario::load("/no/such/file.toml").unwrap_err().reason.contains("built-in scenarios"));
        let bad = PAPER_SIM2.replace("kind = \"step\"", "kind = \"ramp\"");
        assert_eq!(Scenario::parse(&bad, None).unwrap_err().field, "force[0].duration_s");
        let bad = format!("{PAPER_SIM2}\n[wall]\nnormal = [0.0, 0.0, 0.0]\noffset_m = 0.1\nstiffness_n_m = 1.0\ndamping_n_s_m = 0.0\n");
        assert_eq!(Scenario::parse(&bad, None).unwrap_err().field, "wall.normal");
        let bad = PAPER_SIM2.replace("period_us = 100", "period_us = 100\ncommand_timing = 2");
        assert_eq!(Scenario::parse(&bad, None).unwrap_err().field, "control.command_timing");
        let bad = format!("{PAPER_SIM2}\n[drive]\ncoulomb_nm = -1.0\n");
        assert_eq!(Scenario::parse(&bad, None).unwrap_err().field, "drive.coulomb_nm");
        let bad = format!("{PAPER_SIM2}\n[[fault]]\nkind = \"drop\"\n");
        assert_eq!(Scenario::parse(&bad, None).unwrap_err().field, "fault[0].rate");
        let bad = format!("{PAPER_SIM2}\n[[fault]]\nkind = \"meteor\"\n");
        let e = Scenario::parse(&bad, None).unwrap_err();
        assert!(e.field == "fault[0].kind" && e.reason.contains("known: drop"), "{e}");
        let ok = format!("{PAPER_SIM2}\n[drive]\ntorque_lag_s = 0.001\nnoise_position_rad = 1e-5\nseed = 4\n[[fault]]\nkind = \"silent\"\nnode = 2\nt_s = 1.0\n");
        let s = Scenario::parse(&ok, None).unwrap();
        assert_eq!((s.drive.seed, s.faults.len(), s.faults[0].node), (4, 1, Some(2)));
    }
}
