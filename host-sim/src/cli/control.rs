//! `armbus control`: the firmware bus master on a SocketCAN interface, against `armbus sim` or
//! real drives.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use super::print_json;
use super::sim::{TwoProgram, TwoProgramArgs};
use crate::profiles::native::conformance::MasterQuirk;
use crate::rig::twoproc::{control, ControlOptions};
use crate::Error;

/// The firmware bus master on a SocketCAN interface.
#[derive(clap::Args)]
pub struct Args {
    /// The interface, scenario, law and pace.
    #[command(flatten)]
    pub run: TwoProgramArgs,
    /// Output folder for control.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the real-time cycle statistics (JSON) here.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Cycles a missing reply is bridged by the last valid state before the safe stop.
    #[arg(long, default_value_t = 1)]
    pub hold_cycles: u8,
    /// Break the master, to see the master conformance suite fail (real time only).
    #[arg(long, value_enum, default_value = "none")]
    pub quirk: MasterQuirk,
    /// Damiao and CiA 402 profiles: hold the pose the arm is in when its drives are enabled, not
    /// the scenario's start pose (for a real arm; docs/damiao.md §13, docs/cia402.md §14).
    #[arg(long)]
    pub hold_enabled_pose: bool,
}

impl Args {
    /// Runs the master; prints `control.json`'s content.
    ///
    /// # Errors
    /// The scenario, the interface, the lockstep or the output files.
    pub fn run(self) -> Result<ExitCode, Error> {
        let TwoProgram { scenario, law, chain, pace, mut bus } = TwoProgram::prepare(&self.run)?;
        let t0 = Instant::now();
        let o = ControlOptions {
            stats: self.stats,
            fd: self.run.fd,
            hold_cycles: self.hold_cycles,
            tamper: self.quirk.tamper(),
            hold_enabled_pose: self.hold_enabled_pose,
        };
        let n = chain.len();
        let v = crate::with_joints!(
            n,
            control::<_>(&crate::profiles::Registry, &mut bus, &scenario, &chain, &law, self.out.as_deref(), pace, &o),
            Err(Error::Joints(n))
        )?;
        eprintln!(
            "armbus control: {}/{law} on {} done in {:.2} s",
            scenario.name,
            self.run.bus,
            t0.elapsed().as_secs_f64()
        );
        print_json(&v);
        Ok(ExitCode::SUCCESS)
    }
}
