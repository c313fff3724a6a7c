//! `armbus decode`: a candump log, one readable line per frame.

use std::io::Read as _;
use std::process::ExitCode;

use super::{BusArg, DriveArgs};
use crate::Error;

/// Decode a candump log; exit 1 when a line does not decode (every line is still reported).
#[derive(clap::Args)]
#[command(mut_arg("local_damping", |a| a.help(LOCAL_DAMPING_HELP)), mut_arg("profile", |a| a.help(PROFILE_HELP)))]
pub struct Args {
    /// The log file, or `-`.
    pub file: String,
    /// Bus kind of the cyclic frames.
    #[arg(long, value_enum, default_value = "fd")]
    pub bus: BusArg,
    /// Number of joints (the default arm's torque scales for 7, 2^-8 N·m otherwise).
    #[arg(long, default_value_t = 7)]
    pub joints: usize,
    /// JSON lines with the DBC's message and signal names (for comparing with a DBC decoder).
    #[arg(long)]
    pub json: bool,
    /// The drives' protocol and the damping codes.
    #[command(flatten)]
    pub drive: DriveArgs,
}

/// `--local-damping`'s help.
const LOCAL_DAMPING_HELP: &str =
    "The cycle frames carry damping codes (drive-local damping, protocol §3.4; the torque \
    scale then 2^-8 N·m on every joint, as the master sets it)";

/// `--profile`'s help.
const PROFILE_HELP: &str = "The drives' protocol: `damiao` reads the frames of the OpenArm arm's Damiao motors (MIT \
    commands, state replies, special and register frames; `docs/damiao.md`)";

impl Args {
    /// Decodes the log.
    ///
    /// # Errors
    /// The file cannot be read, or the joint count has no layout.
    pub fn run(self) -> Result<ExitCode, Error> {
        let layout = self.drive.layout(self.joints, self.bus.kind(true))?;
        let mut text = String::new();
        if self.file == "-" {
            std::io::stdin().read_to_string(&mut text).map_err(|e| Error::io("-", e))?;
        } else {
            text = std::fs::read_to_string(&self.file).map_err(|e| Error::io(&self.file, e))?;
        }
        let (out, n, bad) = self.drive.profile.decode_log(&layout, &text, self.json)?;
        print!("{out}");
        eprintln!("armbus decode: {n} frames, {bad} malformed or unreadable lines");
        // A log with a line that does not decode is not a clean log: exit 1 (the lines are shown).
        Ok(super::verdict(bad == 0))
    }
}
