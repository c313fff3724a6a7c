//! The drive train of a simulated drive, shared by every drive profile: a first-order lag from
//! the commanded torque to the torque, the power stage's saturation, viscous and Coulomb friction,
//! and what the drive measures of its joint (encoder quantisation, seeded Gaussian noise).

use super::{DriveOptions, JointSense};
use crate::sim::rand::SplitMix64;

/// The physics between a drive's torque target and its joint.
#[derive(Debug, Clone)]
pub struct DriveTrain {
    /// The non-idealities.
    pub options: DriveOptions,
    applied_nm: f64,
    last_update_us: u64,
    rng: SplitMix64,
}

impl DriveTrain {
    /// A drive train at rest at `now_us`; `seed` draws its measurement noise.
    pub fn new(options: DriveOptions, seed: u64, now_us: u64) -> Self {
        Self { options, applied_nm: 0.0, last_update_us: now_us, rng: SplitMix64::new(seed) }
    }

    /// Moves the lagged torque from the last update to `now_us` toward `target_nm` (held since).
    pub fn lag_to(&mut self, now_us: u64, target_nm: f64) {
        let dt = now_us.saturating_sub(self.last_update_us) as f64 * 1e-6;
        self.last_update_us = now_us;
        let tau = self.options.torque_lag_s;
        self.applied_nm =
            if tau > 0.0 { target_nm + (self.applied_nm - target_nm) * (-dt / tau).exp() } else { target_nm };
    }

    /// The torque at the joint while it turns at `qd` (rad/s): the lagged torque, or without a lag
    /// the target now (`target_nm`, evaluated only then), saturated by the power stage, less the
    /// friction at `qd`; 0 if that is not a number (a power stage puts out a number or nothing).
    pub fn output(&self, target_nm: impl FnOnce() -> f64, qd: f64) -> f64 {
        let o = &self.options;
        let mut tau = if o.torque_lag_s > 0.0 { self.applied_nm } else { target_nm() };
        if o.torque_saturation_nm > 0.0 {
            tau = tau.clamp(-o.torque_saturation_nm, o.torque_saturation_nm);
        }
        if o.viscous_nm_s_rad > 0.0 {
            tau -= o.viscous_nm_s_rad * qd;
        }
        if o.coulomb_nm > 0.0 {
            tau -= o.coulomb_nm * (qd / 0.01).tanh();
        }
        if tau.is_finite() {
            tau
        } else {
            0.0
        }
    }

    /// The position the encoder reports, rad (quantised to its counts, exact without).
    pub fn encoder_position(&self, q_rad: f64) -> f64 {
        let n = self.options.encoder_counts_per_rev;
        if n == 0 {
            return q_rad;
        }
        let lsb = core::f64::consts::TAU / f64::from(n);
        (q_rad / lsb).round() * lsb
    }

    /// What the drive measures of its joint: the encoder's position and the speed, each with its
    /// seeded noise (rad, rad/s).
    pub fn measure(&mut self, sense: JointSense) -> (f64, f64) {
        let mut q = self.encoder_position(sense.q_rad);
        let mut qd = sense.qd_rad_s;
        if self.options.noise_position_rad > 0.0 {
            q += self.options.noise_position_rad * self.rng.normal();
        }
        if self.options.noise_velocity_rad_s > 0.0 {
            qd += self.options.noise_velocity_rad_s * self.rng.normal();
        }
        (q, qd)
    }
}

/// A shaft without an arm (a gripper's, a served drive's): a rotor of inertia `inertia_kg_m2` with
/// viscous friction, integrated at its drive's ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    /// Inertia, kg·m².
    pub inertia_kg_m2: f64,
    /// Viscous friction, N·m·s/rad.
    pub viscous_nm_s_rad: f64,
    /// The shaft.
    pub sense: JointSense,
}

impl Rotor {
    /// At rest at 0 rad.
    pub fn new(inertia_kg_m2: f64, viscous_nm_s_rad: f64) -> Self {
        Self { inertia_kg_m2, viscous_nm_s_rad, sense: JointSense { q_rad: 0.0, qd_rad_s: 0.0 } }
    }

    /// One step of `dt_s` under `torque_nm` (semi-implicit Euler).
    pub fn step(&mut self, torque_nm: f64, dt_s: f64) {
        let acc = (torque_nm - self.viscous_nm_s_rad * self.sense.qd_rad_s) / self.inertia_kg_m2.max(1e-9);
        self.sense.qd_rad_s += acc * dt_s;
        self.sense.q_rad += self.sense.qd_rad_s * dt_s;
    }
}
