//! `armbus gains`: is the sampled loop of a scenario's laws, gains and period stable?

use std::process::ExitCode;

use super::{print_json, scenario_arm};
use crate::formats::scenario::Scenario;
use crate::reports::inspect::{gains_report, gains_text};
use crate::Error;

/// Gain check: is the sampled loop of a scenario's laws, gains and period stable?
#[derive(clap::Args)]
pub struct Args {
    /// Built-in scenario name (paper-sim1, paper-sim2) or a TOML file.
    #[arg(long)]
    pub scenario: String,
    /// Check at this control period instead of the scenario's, µs.
    #[arg(long)]
    pub period_us: Option<u32>,
    /// Command delay in periods (0: lockstep simulator, 1: bus runtime), instead of the scenario's.
    #[arg(long)]
    pub delay_periods: Option<u8>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Prints the verdict per law; exit 1 when a law is unstable.
    ///
    /// # Errors
    /// The scenario or its arm.
    pub fn run(self) -> Result<ExitCode, Error> {
        let s = Scenario::load(&self.scenario)?;
        let chain = scenario_arm(&s)?;
        let n = chain.len();
        let r = crate::with_joints!(
            n,
            gains_report(&s, &chain, self.period_us, self.delay_periods),
            Err(Error::Joints(n))
        )?;
        if self.json {
            print_json(&r);
        } else {
            print!("{}", gains_text(&r));
        }
        let stable = r["laws"].as_array().is_some_and(|l| l.iter().all(|x| x["stable"].as_bool() == Some(true)));
        Ok(super::verdict(stable))
    }
}
