//! Targets on every profile's master, written once (feature `motion`): the methods of the shared
//! [`BusMaster`] that reach its reference generator ([`super::motion::Motion`]). In: the
//! generator's configuration ([`BusMaster::set_motion`], once, before or after bring-up) and
//! targets ([`BusMaster::set_target`], the one entry point the scenario runner and a command
//! channel call); out: the generator's state and counters, the law's reference. Above `master.rs`.

use armbus_protocol::fixed::Real;
use nalgebra::RealField;

use crate::law::Reference;
use crate::motion::generator::{Config, Generator, Refusal, Target};

use super::master::BusMaster;
use super::motion::{Motion, TargetError};
use super::profile::Profile;
use super::vocabulary::Stage;

impl<P: Profile<S, N>, S: RealField + Copy + Real, const N: usize> BusMaster<P, S, N> {
    /// Configures the reference generator: its limits, box and joint bounds (`config`), advanced
    /// by `period_us` each operational cycle. Replaces any generator there was (its move too).
    ///
    /// # Errors
    /// A configuration [`Config::check`] refuses (nothing changes).
    pub fn set_motion(&mut self, config: Config<S, N>, period_us: u32) -> Result<(), Refusal> {
        let period_s = <S as Real>::from_i64(i64::from(period_us)) / <S as Real>::from_i64(1_000_000);
        self.motion = Some(Motion::new(config, period_s)?);
        Ok(())
    }

    /// The one entry point: a new target for the tool or the posture, planned from the current
    /// reference (at the first, the generator starts at rest at the reference the master holds).
    ///
    /// # Errors
    /// No generator configured, the master not operational (counted), or the generator's
    /// refusal (counted by the generator, the reference kept).
    pub fn set_target(&mut self, target: &Target<S, N>) -> Result<(), TargetError> {
        let operational = self.core.stage == Stage::Operational;
        let reference = self.core.reference;
        self.motion.as_mut().ok_or(TargetError::NotConfigured)?.set_target(target, operational, &reference)
    }

    /// The reference generator, once a target has come (its state and counters).
    pub fn generator(&self) -> Option<&Generator<S, N>> {
        self.motion.as_ref().and_then(Motion::generator)
    }

    /// Targets refused because the master was not operational.
    pub fn targets_not_operational(&self) -> u32 {
        self.motion.as_ref().map_or(0, Motion::not_operational)
    }

    /// The law's reference as of the last operational cycle (on every profile).
    pub fn law_reference(&self) -> &Reference<S, N> {
        &self.core.reference
    }
}
