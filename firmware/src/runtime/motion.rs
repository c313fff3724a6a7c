//! The reference generator's slot in the shared master (feature `motion`): [`Motion`], what
//! [`super::BusMaster`] holds of the generator ([`crate::motion::generator`]), and why a target is
//! not taken ([`TargetError`]). Below `master.rs`, which advances it each operational cycle
//! ([`Motion::step`]: the generator one period further, the law's [`Reference`] filled from it);
//! the master's methods that reach it are in `targets.rs`.
//!
//! Without a target the master is what it was: the generator is made at the first target, from
//! the reference the master holds then (the pose it was enabled in), so a master that never gets
//! one holds its reference as before, to the bit. Only in operation: in a stop or the hold (SS2)
//! the generator is frozen (the hold owns the reference) and targets are refused.

use nalgebra::RealField;

use crate::law::Reference;
use crate::motion::generator::{Config, Generator, Refusal, Target};

/// Why the master did not take a target (`BusMaster::set_target`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TargetError {
    /// No generator configured (`BusMaster::set_motion`).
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
    /// A slot for `config` (checked), advanced by `period_s` a cycle, with no generator yet.
    ///
    /// # Errors
    /// A configuration [`Config::check`] refuses.
    pub(crate) fn new(config: Config<S, N>, period_s: S) -> Result<Self, Refusal> {
        config.check()?;
        Ok(Self { config, period_s, generator: None, not_operational: 0 })
    }

    /// One operational cycle: the generator a period further and `reference` filled from it (no
    /// generator yet: `reference` untouched).
    #[inline]
    pub(crate) fn step(&mut self, reference: &mut Reference<S, N>) {
        if let Some(g) = self.generator.as_mut() {
            g.advance(self.period_s);
            g.fill(reference);
        }
    }

    /// A target, while the master is `operational` and holds `reference` (the generator's start,
    /// at the first).
    pub(crate) fn set_target(
        &mut self,
        target: &Target<S, N>,
        operational: bool,
        reference: &Reference<S, N>,
    ) -> Result<(), TargetError> {
        if !operational {
            self.not_operational = self.not_operational.saturating_add(1);
            return Err(TargetError::NotOperational);
        }
        let g = match self.generator.as_mut() {
            Some(g) => g,
            None => self.generator.insert(Generator::new(self.config, reference).map_err(TargetError::Refused)?),
        };
        g.set_target(target).map_err(TargetError::Refused)
    }

    /// The generator, once a target has come.
    pub fn generator(&self) -> Option<&Generator<S, N>> {
        self.generator.as_ref()
    }

    /// Targets refused because the master was not operational.
    pub fn not_operational(&self) -> u32 {
        self.not_operational
    }
}
