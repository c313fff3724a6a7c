//! The `armbus` command line: one file per subcommand, each its arguments (a `clap::Args` struct)
//! next to its `run`. `main.rs` parses [`Cli`] and calls [`Command::run`].
//!
//! A subcommand's `run` returns its exit code (0, or 1 for a negative verdict: unstable gains, a
//! failed rule, a configuration that does not fit) or an [`Error`](crate::Error), which is printed as
//! `armbus <command>: <error>` with exit code 2.

use std::process::ExitCode;

use armbus_protocol::BusKind;
use clap::{Parser, Subcommand, ValueEnum};
use serde::Serialize;

pub mod budget;
pub mod conformance;
pub mod control;
pub mod dbc;
pub mod decode;
pub mod demo;
pub mod dynamics;
pub mod eds;
pub mod faults;
pub mod fuzz;
pub mod gains;
pub mod motion;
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

/// The subcommands: `Variant(module)` runs `module::Args::run`, named `module` on the command line.
macro_rules! subcommands {
    ($( $(#[$doc:meta])* $variant:ident($module:ident), )+) => {
        /// The subcommands.
        #[derive(Subcommand)]
        pub enum Command {
            $( $(#[$doc])* $variant($module::Args), )+
        }

        impl Command {
            /// The subcommand's name, as typed.
            pub const fn name(&self) -> &'static str {
                match self {
                    $( Self::$variant(_) => stringify!($module), )+
                }
            }

            /// Runs the subcommand: its exit code, or its error printed with exit code 2.
            pub fn run(self) -> ExitCode {
                let name = self.name();
                let r = match self {
                    $( Self::$variant(a) => a.run(), )+
                };
                r.unwrap_or_else(|e| {
                    eprintln!("armbus {name}: {e}");
                    ExitCode::from(2)
                })
            }
        }
    };
}

subcommands! {
    /// Bus budget: each frame's bits and duration, load, worst-case response times, verdict.
    Budget(budget),
    /// Run scenarios with the firmware controller, simulated drives and the arm in one process;
    /// with no arguments the paper's two simulations. Writes `<out>/<scenario>/<law>/`.
    Demo(demo),
    /// The simulated drives and the arm on a SocketCAN interface (`vcan0`, `can0`), serving
    /// `armbus control` (or your own master). Writes `<out>/<scenario>/<law>/{trajectory.csv,sim.json}`.
    Sim(sim),
    /// The firmware bus master on a SocketCAN interface, against `armbus sim` or real drives.
    Control(control),
    /// The fault campaign: every fault class injected into a bus-rate run; prints the table of
    /// docs/faults.md (detection, state reached, largest torque, non-finite torques, recovery).
    Faults(faults),
    /// Random frames (seeded) into every decoder and into a running master and drives; counts
    /// panics, re-encode mismatches and bad torques on the bus.
    Fuzz(fuzz),
    /// A long run at bus rate (bus-fd-1khz) under random wrench disturbances: divergence,
    /// spurious faults, energy, wall time.
    Soak(soak),
    /// Protocol conformance of a drive or a master: pass/fail per rule with the section of
    /// docs/protocol.md it checks (exit 1 on a failure). `--serve` instead puts the simulated drive
    /// on the bus (optionally broken by `--quirk`, to see the suite fail).
    Conformance(conformance),
    /// Decode a candump log (`candump -L`, or a demo's bus.log; `-` for standard input).
    Decode(decode),
    /// Kinematics and dynamics of an arm at one state: tip pose, M, C q̇, g, J, J̇q̇, Λ.
    Dynamics(dynamics),
    /// Gain check: is the sampled loop of a scenario's laws, gains and period stable?
    Gains(gains),
    /// Plan one jerk-limited move with the firmware's reference generator: duration and phases;
    /// `--csv` samples it, `--json` both (docs/motion.md).
    Motion(motion),
    /// Print the DBC file of the bus (the committed docs/armbus.dbc is its output for the default arm).
    Dbc(dbc),
    /// Print the EDS (CiA 306) of the simulated CiA 402 drive (the committed docs/armbus-cia402.eds
    /// is its output), for a CANopen tool to load.
    Eds(eds),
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

/// A drive profile on the command line: the registry's [`crate::profiles::Profile`].
pub use crate::profiles::Profile as ProfileArg;

/// The drive flags `budget`, `dbc` and `decode` share: the drives' protocol (`--profile`) and
/// whether the cycle frames carry each joint's damping code (`--local-damping`). Flattened into each
/// command's arguments, after its own; each command words their help for itself
/// (`#[command(mut_arg(..))]`).
#[derive(clap::Args)]
pub struct DriveArgs {
    /// The cycle frames with each joint's damping code (drive-local damping, protocol §3.4).
    #[arg(long)]
    pub local_damping: bool,
    /// The drives' protocol.
    #[arg(long, value_enum, default_value = "armbus")]
    pub profile: ProfileArg,
}

impl DriveArgs {
    /// The native layout of `joints` joints on `kind`: with each joint's damping code under
    /// `--local-damping`.
    ///
    /// # Errors
    /// A joint count the layout refuses.
    pub fn layout(&self, joints: usize, kind: BusKind) -> Result<armbus_protocol::Layout, crate::Error> {
        if self.local_damping {
            crate::rig::assemble::damped_layout_for_kind(joints, kind)
        } else {
            crate::rig::assemble::layout_for_kind(joints, kind)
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

pub use crate::runs::scenario_arm;
