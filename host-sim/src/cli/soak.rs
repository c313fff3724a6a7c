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
}

impl Args {
    /// Prints the report; exit 1 when the arm left operational or an anomaly was counted.
    ///
    /// # Errors
    /// The run could not be set up or the arm's dynamics failed.
    pub fn run(self) -> Result<ExitCode, Error> {
        let r = crate::runs::soak::run(self.seconds, self.seed)?;
        print_json(&r);
        Ok(super::verdict(r.operational && r.anomalies == 0))
    }
}
