//! `armbus soak`: a long run at bus rate under random wrench disturbances.

use std::process::ExitCode;

use super::print_json;
use crate::Error;

/// A long run at bus rate (bus-fd-1khz) under random wrench disturbances.
#[derive(clap::Args)]
pub struct Args {
    /// Simulated time, s.
    #[arg(long, default_value_t = 3600.0, allow_negative_numbers = true)]
    pub seconds: f64,
    /// Seed of the disturbances.
    #[arg(long, default_value_t = 20261213)]
    pub seed: u64,
    /// The scenario soaked (its arm, gains, bus and drives; its forces replaced).
    #[arg(long, default_value = "bus-fd-1khz")]
    pub scenario: String,
    /// Largest force of a step, N.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub max_force_n: f64,
    /// Largest force of an impulse (0.05 s) on top of the step, N.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub max_impulse_n: f64,
}

impl Args {
    /// Prints the report; exit 1 when the arm left operational or an anomaly was counted.
    ///
    /// # Errors
    /// The run could not be set up or the arm's dynamics failed.
    pub fn run(self) -> Result<ExitCode, Error> {
        let r = crate::profiles::native::soak::run_on(
            self.seconds,
            self.seed,
            &self.scenario,
            self.max_force_n,
            self.max_impulse_n,
        )?;
        print_json(&r);
        Ok(super::verdict(r.operational && r.anomalies == 0))
    }
}
