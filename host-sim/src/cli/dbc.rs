//! `armbus dbc`: the DBC file of the bus.

use std::process::ExitCode;

use armbus_protocol::BusKind;

use super::ProfileArg;
use crate::rig::assemble::layout_for_kind;
use crate::Error;

/// Print the DBC file of the bus.
#[derive(clap::Args)]
pub struct Args {
    /// Number of joints; the default arm's torque scales for 7, 2^-8 N·m for every joint otherwise.
    #[arg(long, default_value_t = 7)]
    pub joints: usize,
    /// The cycle frames with each joint's damping code (drive-local damping, protocol §3.4), as the
    /// master sets them up (2^-8 N·m on every joint); `docs/armbus-local-damping.dbc`.
    #[arg(long)]
    pub local_damping: bool,
    /// The drives' protocol: `damiao` prints the OpenArm arm's Damiao bus (`docs/damiao.dbc`).
    #[arg(long, value_enum, default_value = "armbus")]
    pub profile: ProfileArg,
}

impl Args {
    /// Prints the DBC.
    ///
    /// # Errors
    /// A joint count the layout refuses.
    pub fn run(self) -> Result<ExitCode, Error> {
        if let Some(out) = self.profile.dbc() {
            print!("{}", out?);
            return Ok(ExitCode::SUCCESS);
        }
        let kind = BusKind::Fd { brs: true };
        let layout = if self.local_damping {
            crate::rig::assemble::damped_layout_for_kind(self.joints, kind)?
        } else {
            layout_for_kind(self.joints, kind)?
        };
        print!("{}", crate::reports::dbc::generate(&layout));
        Ok(ExitCode::SUCCESS)
    }
}
