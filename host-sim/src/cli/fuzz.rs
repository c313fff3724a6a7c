//! `armbus fuzz`: random frames into every decoder and into a running system.

use std::process::ExitCode;

use super::print_json;
use crate::Error;

/// Random frames (seeded) into every decoder and into a running master and drives.
#[derive(clap::Args)]
pub struct Args {
    /// Frames into the decoders, and as many into the running system.
    #[arg(long, default_value_t = 10_000_000)]
    pub frames: u64,
    /// Seed.
    #[arg(long, default_value_t = 20261213)]
    pub seed: u64,
    /// Inputs into the scenario and URDF loaders (random bytes and mutations of valid files).
    #[arg(long, default_value_t = 100_000)]
    pub loader_inputs: u64,
}

impl Args {
    /// Prints the report; exit 1 on a panic (decoders, system or loaders), a re-encode mismatch or
    /// a bad torque.
    ///
    /// # Errors
    /// None today; the signature is the subcommands' own.
    pub fn run(self) -> Result<ExitCode, Error> {
        let t0 = std::time::Instant::now();
        let r =
            crate::runs::fuzz::run_all(&crate::profiles::FUZZ, self.seed, self.frames, self.frames, self.loader_inputs);
        print_json(&r);
        eprintln!(
            "armbus fuzz: {} + {} frames and {} loader inputs in {:.1} s",
            r.decoder_frames,
            r.system_frames,
            r.loader_inputs,
            t0.elapsed().as_secs_f64()
        );
        let clean = r.panics == 0 && r.reencode_mismatches == 0 && r.bad_torques == 0 && r.loader_panics == 0;
        Ok(super::verdict(clean))
    }
}
