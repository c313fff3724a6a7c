//! `armbus dbc`: the DBC file of the bus.

use std::process::ExitCode;

use armbus_protocol::BusKind;

use super::DriveArgs;
use crate::Error;

/// Print the DBC file of the bus.
#[derive(clap::Args)]
#[command(mut_arg("local_damping", |a| a.help(LOCAL_DAMPING_HELP)), mut_arg("profile", |a| a.help(PROFILE_HELP)))]
pub struct Args {
    /// Number of joints; the default arm's torque scales for 7, 2^-8 N·m for every joint otherwise.
    #[arg(long, default_value_t = 7)]
    pub joints: usize,
    /// The drives' protocol and the damping codes.
    #[command(flatten)]
    pub drive: DriveArgs,
}

/// `--local-damping`'s help.
const LOCAL_DAMPING_HELP: &str =
    "The cycle frames with each joint's damping code (drive-local damping, protocol §3.4), \
    as the master sets them up (2^-8 N·m on every joint); `docs/armbus-local-damping.dbc`";

/// `--profile`'s help.
const PROFILE_HELP: &str = "The drives' protocol: `damiao` prints the OpenArm arm's Damiao bus (`docs/damiao.dbc`)";

impl Args {
    /// Prints the DBC.
    ///
    /// # Errors
    /// A joint count the layout refuses.
    pub fn run(self) -> Result<ExitCode, Error> {
        if let Some(out) = self.drive.profile.dbc() {
            print!("{}", out?);
            return Ok(ExitCode::SUCCESS);
        }
        let layout = self.drive.layout(self.joints, BusKind::Fd { brs: true })?;
        print!("{}", crate::reports::dbc::generate(&layout));
        Ok(ExitCode::SUCCESS)
    }
}
