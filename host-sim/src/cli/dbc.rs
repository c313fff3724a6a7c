//! `armbus dbc`: the DBC file of the bus.

use std::process::ExitCode;

use armbus_protocol::BusKind;

use crate::rig::assemble::layout_for_kind;
use crate::Error;

/// Print the DBC file of the bus.
#[derive(clap::Args)]
pub struct Args {
    /// Number of joints; the default arm's torque scales for 7, 2^-8 N·m for every joint otherwise.
    #[arg(long, default_value_t = 7)]
    pub joints: usize,
}

impl Args {
    /// Prints the DBC.
    ///
    /// # Errors
    /// A joint count the layout refuses.
    pub fn run(self) -> Result<ExitCode, Error> {
        let layout = layout_for_kind(self.joints, BusKind::Fd { brs: true })?;
        print!("{}", crate::reports::dbc::generate(&layout));
        Ok(ExitCode::SUCCESS)
    }
}
