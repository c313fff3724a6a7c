//! `armbus eds`: the EDS of the simulated CiA 402 drive.

use std::process::ExitCode;

use crate::Error;

/// Print the EDS (CiA 306) of the simulated CiA 402 drive.
#[derive(clap::Args)]
pub struct Args {
    /// The drive's rated torque (0x6076's default), mN·m; 1..=4 294 967 295.
    #[arg(long, default_value_t = crate::profiles::cia402::drive::Cia402Options::default().rated_torque_mnm)]
    pub rated_torque_mnm: u32,
}

impl Args {
    /// Prints the EDS.
    ///
    /// # Errors
    /// A rated torque of 0.
    pub fn run(self) -> Result<ExitCode, Error> {
        if self.rated_torque_mnm == 0 {
            return Err(Error::invalid("--rated-torque-mnm", "must be at least 1 mN·m"));
        }
        print!("{}", crate::reports::eds::generate(self.rated_torque_mnm));
        Ok(ExitCode::SUCCESS)
    }
}
