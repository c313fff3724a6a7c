//! `armbus sim`: the simulated drives and the arm on a SocketCAN interface, serving
//! `armbus control` (or another master). Also the preparation both two-program sides share.

use crate::profiles::LoadScenario as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use super::scenario_arm;
use crate::bus::transport::SocketCanBus;
use crate::formats::scenario::{law, Scenario};
use crate::formats::urdf::Chain;
use crate::rig::twoproc::{simulate, Pace, SimOptions};
use crate::Error;

/// The simulated drives and the arm on a SocketCAN interface.
#[derive(clap::Args)]
pub struct Args {
    /// The interface, scenario, law and pace.
    #[command(flatten)]
    pub run: TwoProgramArgs,
    /// Output folder.
    #[arg(long, default_value = "armbus-out")]
    pub out: PathBuf,
    /// Largest RK4 step of the arm, µs (a real-time run on a slow machine may need more).
    #[arg(long, default_value_t = 100)]
    pub substep_us: u32,
}

/// The arguments both programs of a two-program run take.
#[derive(clap::Args)]
pub struct TwoProgramArgs {
    /// SocketCAN interface.
    #[arg(long)]
    pub bus: String,
    /// Open a CAN FD socket (the interface needs MTU 72; FD scenarios need it).
    #[arg(long)]
    pub fd: bool,
    /// Built-in scenario name or a TOML file.
    #[arg(long, default_value = "paper-sim2")]
    pub scenario: String,
    /// Law (default: the scenario's first).
    #[arg(long)]
    pub law: Option<String>,
    /// Real time: the controller's cycle paced by the wall clock, the simulator SYNC-driven
    /// (default: lockstep between `armbus sim` and `armbus control`).
    #[arg(long)]
    pub realtime: bool,
    /// Run length, s: simulated time to record, or the real-time run's length (default: the
    /// scenario's duration).
    #[arg(long)]
    pub duration_s: Option<f64>,
}

/// What both sides of a two-program run prepare: the scenario (with its duration), the law, the
/// arm, the pace and the open interface.
pub(super) struct TwoProgram {
    pub scenario: Scenario,
    pub law: String,
    pub chain: Chain,
    pub pace: Pace,
    pub bus: SocketCanBus,
}

impl TwoProgram {
    /// Loads and checks everything before the interface is opened.
    pub fn prepare(a: &TwoProgramArgs) -> Result<Self, Error> {
        let (iface, fd, realtime, duration_s) = (a.bus.as_str(), a.fd, a.realtime, a.duration_s);
        let (scenario, law_name) = (a.scenario.as_str(), a.law.clone());
        let mut s = Scenario::load(scenario)?;
        if let Some(d) = duration_s {
            let max_s = crate::formats::scenario::limits::MAX_DURATION_S;
            if !(d.is_finite() && d > 0.0 && d <= max_s) {
                return Err(Error::invalid("--duration-s", format!("{d}: a number of seconds in (0, {max_s}]")));
            }
            s.duration_s = d;
        }
        let law_name = law_name.unwrap_or_else(|| s.control.laws.first().cloned().unwrap_or_default());
        if !s.control.laws.contains(&law_name) && law::<7>(&law_name).is_none() {
            return Err(Error::invalid("--law", format!("unknown law `{law_name}`")));
        }
        if s.bus.kind == "fd" && !fd {
            return Err(Error::invalid(
                "--fd",
                format!("scenario {} uses CAN FD frames: add --fd (and an FD interface, MTU 72)", s.name),
            ));
        }
        let chain = scenario_arm(&s)?;
        let pace = if realtime {
            Pace::Realtime(std::time::Duration::from_secs_f64(duration_s.unwrap_or(s.duration_s).max(0.0)))
        } else {
            Pace::Lockstep
        };
        let bus = SocketCanBus::open(iface, fd).map_err(|e| {
            Error::from(e).context(format!("{iface} (does the interface exist and is it up? see docs/runtime.md)"))
        })?;
        Ok(Self { scenario: s, law: law_name, chain, pace, bus })
    }
}

impl Args {
    /// Serves the run until the controller says bye (lockstep) or the duration passes.
    ///
    /// # Errors
    /// The scenario, the interface, the lockstep or the output files.
    pub fn run(self) -> Result<ExitCode, Error> {
        let TwoProgram { scenario, law, chain, pace, mut bus } = TwoProgram::prepare(&self.run)?;
        let t0 = Instant::now();
        let o = SimOptions { max_step_s: f64::from(self.substep_us.max(1)) * 1e-6 };
        let n = chain.len();
        crate::with_joints!(
            n,
            simulate::<_>(&crate::profiles::Registry, &mut bus, &scenario, &chain, &law, &self.out, pace, o),
            Err(Error::Joints(n))
        )?;
        eprintln!(
            "armbus sim: {}/{law} on {} done in {:.2} s",
            scenario.name,
            self.run.bus,
            t0.elapsed().as_secs_f64()
        );
        Ok(ExitCode::SUCCESS)
    }
}
