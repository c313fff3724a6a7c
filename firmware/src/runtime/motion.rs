//! Targets on every profile's master, written once (feature `motion`): the reference generator
//! ([`crate::motion::generator`]) in the shared [`BusMaster`]. In: the generator's configuration
//! ([`BusMaster::set_motion`], once, before or after bring-up) and targets
//! ([`BusMaster::set_target`], the one entry point the scenario runner and a command channel call);
//! out: each operational cycle, the generator one period further and the law's
//! [`Reference`] filled from it, before the law step.
//!
//! Without a target the master is what it was: the generator is made at the first accepted
//! target, from the reference the master holds then (the pose it was enabled in), so a master that
//! never gets one holds its reference as before, to the bit. Only in operation: in a stop or the
//! hold (SS2) the generator is frozen (the hold owns the reference) and targets are refused.

use armbus_protocol::fixed::Real;
use nalgebra::RealField;

use crate::law::Reference;
use crate::motion::generator::{Config, Generator, Refusal, Target};

use super::master::BusMaster;
use super::profile::Profile;
use super::vocabulary::Stage;

/// Why the master did not take a target ([`BusMaster::set_target`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TargetError {
    /// No generator configured ([`BusMaster::set_motion`]).
    NotConfigured,
    /// The master is not operational (bring-up, a stop, the hold): the reference is not its.
    NotOperational,
    /// The generator refused it (counted there, with its reason).
    Refused(Refusal),
}

/// The generator's slot in the master: its configuration, the period it advances by each
/// operational cycle, and the generator once a target has come.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion<S: RealField + Copy, const N: usize> {
    config: Config<S, N>,
    period_s: S,
    generator: Option<Generator<S, N>>,
    not_operational: u32,
}

impl<S: RealField + Copy, const N: usize> Motion<S, N> {
    /// One operational cycle: the generator a period further and `reference` filled from it (no
    /// generator yet: `reference` untouched).
    #[inline]
    pub(crate) fn step(&mut self, reference: &mut Reference<S, N>) {
        if let Some(g) = self.generator.as_mut() {
            g.advance(self.period_s);
            g.fill(reference);
        }
    }
}

impl<P: Profile<S, N>, S: RealField + Copy + Real, const N: usize> BusMaster<P, S, N> {
    /// Configures the reference generator: its limits, box and joint bounds (`config`), advanced
    /// by `period_us` each operational cycle. Replaces any generator there was (its move too).
    ///
    /// # Errors
    /// A configuration [`Config::check`] refuses (nothing changes).
    pub fn set_motion(&mut self, config: Config<S, N>, period_us: u32) -> Result<(), Refusal> {
        config.check()?;
        let period_s = <S as Real>::from_i64(i64::from(period_us)) / <S as Real>::from_i64(1_000_000);
        self.motion = Some(Motion { config, period_s, generator: None, not_operational: 0 });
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
        let m = self.motion.as_mut().ok_or(TargetError::NotConfigured)?;
        if !operational {
            m.not_operational = m.not_operational.saturating_add(1);
            return Err(TargetError::NotOperational);
        }
        let g = match m.generator.as_mut() {
            Some(g) => g,
            None => m.generator.insert(Generator::new(m.config, &reference).map_err(TargetError::Refused)?),
        };
        g.set_target(target).map_err(TargetError::Refused)
    }

    /// The reference generator, once a target has come (its state and counters).
    pub fn generator(&self) -> Option<&Generator<S, N>> {
        self.motion.as_ref().and_then(|m| m.generator.as_ref())
    }

    /// Targets refused because the master was not operational.
    pub fn targets_not_operational(&self) -> u32 {
        self.motion.as_ref().map_or(0, |m| m.not_operational)
    }

    /// The law's reference as of the last operational cycle (on every profile).
    pub fn law_reference(&self) -> &Reference<S, N> {
        &self.core.reference
    }
}
