//! `armbus gains`: is the sampled loop of a scenario's laws, gains and period stable?

use crate::profiles::LoadScenario as _;
use std::process::ExitCode;

use super::{print_json, scenario_arm};
use crate::formats::scenario::Scenario;
use crate::reports::inspect::{gains_report_with, gains_text, GainOverrides};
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
    /// Command delay in periods (0: lockstep simulator, 1: bus runtime; up to 3 in the exact
    /// model, the modal check counts one), instead of the scenario's.
    #[arg(long)]
    pub delay_periods: Option<u8>,
    /// Delay beyond the whole periods from a sample to its command taking effect, µs (what a
    /// real-time loop adds: the drive's sample at the SYNC's arrival, the command's release, the
    /// threads' scheduling; `--stats` of `armbus control --realtime` measures it), in the exact
    /// discrete-time model.
    #[arg(long)]
    pub extra_delay_us: Option<f64>,
    /// Drive-local damping on or off, instead of the scenario's `[drive] local_damping`.
    #[arg(long, value_parser = ["on", "off"])]
    pub local_damping: Option<String>,
    /// Rate of the drives' local damping loops, Hz (1000..=100000), instead of the scenario's.
    #[arg(long)]
    pub local_loop_hz: Option<u32>,
    /// Fraction of the law's velocity-gain diagonal handed to the drives (0..=1).
    #[arg(long)]
    pub damping_fraction: Option<f64>,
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
        if let Some(hz) = self.local_loop_hz {
            if !(1_000..=100_000).contains(&hz) {
                return Err(Error::invalid("--local-loop-hz", format!("{hz} Hz: a drive takes 1000..=100000")));
            }
        }
        if let Some(f) = self.damping_fraction {
            if !(f.is_finite() && (0.0..=1.0).contains(&f)) {
                return Err(Error::invalid("--damping-fraction", "must be a number in [0, 1]"));
            }
        }
        let overrides = GainOverrides {
            local_damping: self.local_damping.as_deref().map(|v| v == "on"),
            local_loop_hz: self.local_loop_hz,
            damping_fraction: self.damping_fraction,
            extra_delay_us: self.extra_delay_us,
        };
        let s = Scenario::load(&self.scenario)?;
        let chain = scenario_arm(&s)?;
        let n = chain.len();
        let r = crate::with_joints!(
            n,
            gains_report_with(&s, &chain, self.period_us, self.delay_periods, &overrides),
            Err(Error::Joints(n))
        )?;
        if self.json {
            print_json(&r);
        } else {
            print!("{}", gains_text(&r, &s));
        }
        let stable = r["laws"].as_array().is_some_and(|l| l.iter().all(|x| x["stable"].as_bool() == Some(true)));
        Ok(super::verdict(stable))
    }
}
