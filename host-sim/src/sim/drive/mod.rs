//! Simulated joint drives: frames in, frames and a joint torque out.
//!
//! A simulated drive is a state machine over time that speaks one protocol; each profile's drive
//! lives in its folder (`crate::profiles`: armbus' own, `docs/protocol.md`, in `profiles/native`).
//! What every profile shares is in this module and in [`train`]: the options ([`DriveOptions`]),
//! what the drive senses of its joint ([`JointSense`]), the drive train's physics
//! ([`train::DriveTrain`]: torque lag, power-stage saturation, friction, encoder quantisation,
//! seeded measurement noise) and a free shaft ([`train::Rotor`]). By default a drive is an ideal
//! torque source.

pub mod train;

/// Optional non-idealities, all off by default.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveOptions {
    /// Time constant of a first-order lag between command and torque, s (0: none).
    pub torque_lag_s: f64,
    /// Encoder counts per revolution (0: the position is exact before the bus quantises it).
    pub encoder_counts_per_rev: u32,
    /// Time from power-on (or reset) to the boot heartbeat, µs.
    pub boot_us: u64,
    /// When the state answering a SYNC is sampled.
    pub latch: Latch,
    /// Peak torque of the power stage, N·m (0: none beyond the `torque_limit` parameter).
    pub torque_saturation_nm: f64,
    /// Viscous friction of the drive train, N·m·s/rad: the joint gets `τ − b q̇`.
    pub viscous_nm_s_rad: f64,
    /// Coulomb friction of the drive train, N·m: the joint gets `τ − c tanh(q̇ / 0.01 rad/s)`.
    pub coulomb_nm: f64,
    /// Standard deviation of the noise on the position the drive reports, rad.
    pub noise_position_rad: f64,
    /// Standard deviation of the noise on the velocity the drive reports, rad/s.
    pub noise_velocity_rad_s: f64,
    /// Seed of the noise (mixed with the node id, so drives are independent).
    pub seed: u64,
    /// Cut-off of the first-order filter on the drive's own velocity estimate, Hz (0: none). With
    /// encoder counts the estimate is the encoder's difference over one local tick, filtered.
    pub velocity_filter_hz: f64,
    /// The drive's stored `local_loop_hz` (0: the protocol default, 20 kHz).
    pub local_loop_hz: u32,
    /// The drive's stored `damping_max`, N·m·s/rad (0: the protocol default).
    pub damping_max_nm_s_rad: f64,
}

/// When a drive samples the state it sends in reply to a SYNC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Latch {
    /// At the SYNC, as the protocol says (§3.3): the command computed from it takes effect one
    /// period later.
    #[default]
    OnSync,
    /// At the end of the period (the native drive's `SimDrive::reply_deferred`): the lockstep simulator's collapsed
    /// delay, so that the command computed from a state acts at once, as in a continuous-time loop.
    EndOfPeriod,
}

/// What the drive measures of its joint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointSense {
    /// Position, rad.
    pub q_rad: f64,
    /// Speed, rad/s.
    pub qd_rad_s: f64,
}
