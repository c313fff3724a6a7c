//! `armbus demo`: scenarios with the firmware controller, simulated drives and the arm in one
//! process; writes `<out>/<scenario>/<law>/` and the figures.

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
    /// Runs every law of every scenario; exit 1 when a run or its figures failed.
    ///
    /// # Errors
    /// A scenario or its arm that cannot be loaded.
    pub fn run(self) -> Result<ExitCode, Error> {
        let names =
            if self.scenario.is_empty() { vec!["paper-sim1".into(), "paper-sim2".into()] } else { self.scenario };
        let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let mut failed = false;
        for name in names {
            let s = Scenario::load(&name)?;
            let chain = scenario_arm(&s)?;
            if s.control.period_us <= 100 && s.name.starts_with("paper") {
                eprintln!(
                    "{}: the paper's gains (K = 200, B = 80) are stable only below a {:.0} µs period: running at {} µs (armbus gains --scenario {} explains)",
                    s.name, 141.0, s.control.period_us, s.name
                );
            }
            for law in &s.control.laws {
                let t0 = std::time::Instant::now();
                let n = chain.len();
                match crate::with_joints!(n, run(&s, &chain, law, &self.out, progress), Err(Error::Joints(n))) {
                    Ok(summary) => {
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
                        failed = true;
                    }
                }
            }
            if !failed {
                if let Err(e) = figures(&self.out, &s.name, &s.control.laws) {
                    eprintln!("armbus demo: {}: figures: {e}", s.name);
                    failed = true;
                }
            }
        }
        Ok(super::verdict(!failed))
    }
}
