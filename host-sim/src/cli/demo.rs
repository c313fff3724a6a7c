//! `armbus demo`: scenarios with the firmware controller, simulated drives and the arm in one
//! process; writes `<out>/<scenario>/<law>/` and the figures.

use crate::profiles::LoadScenario as _;
use std::path::PathBuf;
use std::process::ExitCode;

use super::scenario_arm;
use crate::formats::scenario::Scenario;
use crate::runs::demo::{figures, run};
use crate::Error;

/// Run scenarios in one process; with no arguments the paper's two simulations.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in scenario name (paper-sim1, paper-sim2, ...) or a TOML file; repeatable.
    #[arg(long)]
    pub scenario: Vec<String>,
    /// Output folder.
    #[arg(long, default_value = "armbus-out")]
    pub out: PathBuf,
}

impl Args {
    /// Runs every law of every scenario; exit 2 when a scenario could not be loaded, else 1 when a
    /// run failed, ended in a safe stop its scenario does not expect, or lost its figures.
    ///
    /// # Errors
    /// None of its own: each scenario's errors are reported and the others run.
    pub fn run(self) -> Result<ExitCode, Error> {
        let names =
            if self.scenario.is_empty() { vec!["paper-sim1".into(), "paper-sim2".into()] } else { self.scenario };
        let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let (mut failed, mut refused) = (false, false);
        for name in names {
            // A scenario that cannot be loaded is reported; the others still run.
            let loaded = Scenario::load(&name).map_err(Error::from).and_then(|s| Ok((scenario_arm(&s)?, s)));
            let (chain, s) = match loaded {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("armbus demo: {name}: {e}");
                    refused = true;
                    continue;
                }
            };
            if s.control.period_us <= 100 && s.name.starts_with("paper") {
                eprintln!(
                    "{}: the paper's gains (K = 200, B = 80) are stable only below a {:.0} µs period: running at {} µs (armbus gains --scenario {} explains)",
                    s.name, 141.0, s.control.period_us, s.name
                );
            }
            let (mut failed_here, mut complete) = (false, true);
            for law in &s.control.laws {
                let t0 = std::time::Instant::now();
                let n = chain.len();
                match crate::with_joints!(
                    n,
                    run(&crate::profiles::Registry, &s, &chain, law, &self.out, progress),
                    Err(Error::Joints(n))
                ) {
                    Ok(summary) => {
                        let stop = &summary["runtime"]["stop_reason"];
                        if !stop.is_null() && !s.expect_safe_stop {
                            eprintln!(
                                "armbus demo: {}/{law}: the run ended in a safe stop ({stop}) that the scenario does not expect (expect_safe_stop = true declares one)",
                                s.name
                            );
                            failed_here = true;
                        }
                        let p = &summary["final"]["tip_position"];
                        println!(
                            "{}/{}: {:.1} s simulated in {:.2} s; tip at ({:.4}, {:.4}, {:.4}) m, {} missed cycles, stop: {} -> {}",
                            s.name,
                            law,
                            s.duration_s,
                            t0.elapsed().as_secs_f64(),
                            p[0].as_f64().unwrap_or(f64::NAN),
                            p[1].as_f64().unwrap_or(f64::NAN),
                            p[2].as_f64().unwrap_or(f64::NAN),
                            summary["runtime"]["missed_cycles"],
                            summary["runtime"]["stop_reason"],
                            self.out.join(&s.name).join(law).display()
                        );
                    }
                    Err(e) => {
                        eprintln!("armbus demo: {}/{law}: {e}", s.name);
                        failed_here = true;
                        complete = false;
                    }
                }
            }
            // Figures of every scenario whose runs all finished, whatever happened to the others.
            if complete {
                if let Err(e) = figures(&self.out, &s.name, &s.control.laws) {
                    eprintln!("armbus demo: {}: figures: {e}", s.name);
                    failed_here = true;
                }
            }
            failed |= failed_here;
        }
        Ok(if refused { ExitCode::from(2) } else { super::verdict(!failed) })
    }
}
