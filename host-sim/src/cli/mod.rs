//! The `armbus` command line: one file per subcommand, each its arguments (a `clap::Args` struct)
//! next to its `run`. `main.rs` parses [`Cli`] and calls [`Command::run`].
//!
//! A subcommand's `run` returns its exit code (0, or 1 for a negative verdict: unstable gains, a
//! failed rule, a configuration that does not fit) or an [`Error`], which is printed as
//! `armbus <command>: <error>` with exit code 2.

use std::process::ExitCode;

use armbus_protocol::BusKind;
use clap::{Parser, Subcommand, ValueEnum};
use serde::Serialize;

use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::sim::assemble::arm;
use crate::Error;

pub mod budget;
pub mod conformance;
pub mod control;
pub mod dbc;
pub mod decode;
pub mod demo;
pub mod dynamics;
pub mod faults;
pub mod fuzz;
pub mod gains;
pub mod sim;
pub mod soak;

/// The command line.
#[derive(Parser)]
#[command(name = "armbus", version, about = "armbus: multi-priority impedance control of a 7-joint arm over CAN")]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Bus budget: each frame's bits and duration, load, worst-case response times, verdict.
    Budget(budget::Args),
    /// Run scenarios with the firmware controller, simulated drives and the arm in one process;
    /// with no arguments the paper's two simulations. Writes `<out>/<scenario>/<law>/`.
    Demo(demo::Args),
    /// The simulated drives and the arm on a SocketCAN interface (`vcan0`, `can0`), serving
    /// `armbus control` (or your own master). Writes `<out>/<scenario>/<law>/{trajectory.csv,sim.json}`.
    Sim(sim::Args),
    /// The firmware bus master on a SocketCAN interface, against `armbus sim` or real drives.
    Control(control::Args),
    /// The fault campaign: every fault class injected into a bus-rate run; prints the table of
    /// docs/faults.md (detection, state reached, largest torque, non-finite torques, recovery).
    Faults(faults::Args),
    /// Random frames (seeded) into every decoder and into a running master and drives; counts
    /// panics, re-encode mismatches and bad torques on the bus.
    Fuzz(fuzz::Args),
    /// A long run at bus rate (bus-fd-1khz) under random wrench disturbances: divergence,
    /// spurious faults, energy, wall time.
    Soak(soak::Args),
    /// Protocol conformance of a drive or a master: pass/fail per rule with the section of
    /// docs/protocol.md it checks (exit 1 on a failure). `--serve` instead puts the simulated drive
    /// on the bus (optionally broken by `--quirk`, to see the suite fail).
    Conformance(conformance::Args),
    /// Decode a candump log (`candump -L`, or a demo's bus.log; `-` for standard input).
    Decode(decode::Args),
    /// Kinematics and dynamics of an arm at one state: tip pose, M, C q̇, g, J, J̇q̇, Λ.
    Dynamics(dynamics::Args),
    /// Gain check: is the sampled loop of a scenario's laws, gains and period stable?
    Gains(gains::Args),
    /// Print the DBC file of the bus (the committed docs/armbus.dbc is its output for the default arm).
    Dbc(dbc::Args),
}

impl Command {
    /// The subcommand's name, as typed.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::Budget(_) => "budget",
            Self::Demo(_) => "demo",
            Self::Sim(_) => "sim",
            Self::Control(_) => "control",
            Self::Faults(_) => "faults",
            Self::Fuzz(_) => "fuzz",
            Self::Soak(_) => "soak",
            Self::Conformance(_) => "conformance",
            Self::Decode(_) => "decode",
            Self::Dynamics(_) => "dynamics",
            Self::Gains(_) => "gains",
            Self::Dbc(_) => "dbc",
        }
    }

    /// Runs the subcommand: its exit code, or its error printed with exit code 2.
    pub fn run(self) -> ExitCode {
        let name = self.name();
        let r = match self {
            Self::Budget(a) => a.run(),
            Self::Demo(a) => a.run(),
            Self::Sim(a) => a.run(),
            Self::Control(a) => a.run(),
            Self::Faults(a) => a.run(),
            Self::Fuzz(a) => a.run(),
            Self::Soak(a) => a.run(),
            Self::Conformance(a) => a.run(),
            Self::Decode(a) => a.run(),
            Self::Dynamics(a) => a.run(),
            Self::Gains(a) => a.run(),
            Self::Dbc(a) => a.run(),
        };
        r.unwrap_or_else(|e| {
            eprintln!("armbus {name}: {e}");
            ExitCode::from(2)
        })
    }
}

/// A bus kind on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BusArg {
    /// Classic CAN, 8-byte frames.
    Classic,
    /// CAN FD.
    Fd,
}

impl BusArg {
    /// The protocol's bus kind (CAN FD with or without the bit-rate switch).
    pub const fn kind(self, brs: bool) -> BusKind {
        match self {
            Self::Classic => BusKind::Classic,
            Self::Fd => BusKind::Fd { brs },
        }
    }
}

/// Exit code 0 when `ok`, else 1 (a negative verdict, not an error).
pub fn verdict(ok: bool) -> ExitCode {
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// Prints `v` as pretty JSON on standard output.
pub fn print_json(v: &impl Serialize) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

/// The arm of a scenario.
///
/// # Errors
/// The URDF, in the context "arm".
pub fn scenario_arm(s: &Scenario) -> Result<Chain, Error> {
    arm(s.arm.urdf.as_deref(), s.arm.tip.as_deref(), &s.arm.fix).map_err(|e| Error::from(e).context("arm"))
}
