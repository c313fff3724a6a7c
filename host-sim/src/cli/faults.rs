//! `armbus faults`: the fault campaign (in process), or error frames and bus-off on a SocketCAN
//! interface.

use std::path::PathBuf;
use std::process::ExitCode;

use super::print_json;
use crate::runs::{buserrors, campaign, gravity};
use crate::Error;

/// The fault campaign: every fault class injected into a bus-rate run.
#[derive(clap::Args)]
pub struct Args {
    /// Write the Markdown table into this file too.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Instead: error frames and bus-off on this SocketCAN interface (classic; the whole system
    /// in real time on it, an injector writing the controller's error frames), the table of
    /// docs/faults-socketcan.md.
    #[arg(long)]
    pub socketcan: Option<String>,
    /// The drives' protocol: `armbus` (the native campaign, `docs/faults.md`), `cia402` (the
    /// same fault classes on `cia402-classic`, `docs/faults-cia402.md`) or `damiao` (on
    /// `openarm-fd`, `docs/faults-damiao.md`).
    #[arg(long, value_enum, default_value = "armbus")]
    pub profile: super::ProfileArg,
}

impl Args {
    /// Runs the campaign, then the same under gravity, and prints their tables (or the first
    /// one's JSON, as before the campaign under gravity).
    ///
    /// # Errors
    /// A case that could not run on the interface, or the table could not be written.
    pub fn run(self) -> Result<ExitCode, Error> {
        let t0 = std::time::Instant::now();
        let mut gravity_table = String::new();
        let table = match &self.socketcan {
            Some(_) if self.profile != super::ProfileArg::default() => {
                return Err(Error::invalid("--socketcan", "the bus-error campaign runs on the armbus profile"));
            }
            Some(iface) => {
                let rows = buserrors::run_all(crate::profiles::Registry, iface)?;
                let table = buserrors::table(iface, &rows);
                if self.json {
                    print_json(&rows);
                }
                eprintln!("armbus faults: {} cases on {iface} in {:.1} s", rows.len(), t0.elapsed().as_secs_f64());
                table
            }
            None => {
                let (cases, outs) = self.profile.run_campaign();
                let table = campaign::table(&outs, &cases);
                if self.json {
                    let v: Vec<serde_json::Value> = outs
                        .iter()
                        .map(|o| match o {
                            Ok(o) => serde_json::json!(o),
                            Err(e) => serde_json::json!({ "error": e.to_string() }),
                        })
                        .collect();
                    print_json(&v);
                }
                let (g_cases, g_outs) = self.profile.run_campaign_under_gravity();
                gravity_table = gravity::table(&g_outs, &g_cases);
                eprintln!(
                    "armbus faults: {} cases and {} under gravity in {:.1} s",
                    cases.len(),
                    g_cases.len(),
                    t0.elapsed().as_secs_f64()
                );
                table
            }
        };
        if !self.json {
            print!("{table}");
            if !gravity_table.is_empty() {
                print!("\nUnder gravity:\n\n{gravity_table}");
            }
        }
        if let Some(p) = &self.out {
            match &self.socketcan {
                Some(_) => std::fs::write(p, &table).map_err(|e| Error::io(p, e))?,
                None => self.profile.write_campaign_doc(p, &table, &gravity_table)?,
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}
