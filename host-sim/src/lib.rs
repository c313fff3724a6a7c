//! # armbus-sim
//!
//! The host side of armbus: the `armbus` command-line tool, the simulated arm and drives, the
//! buses and transports, and the runs built from them. Every subcommand is a library function, so
//! that tests call exactly what users run.
//!
//! The wings, and what flows between them:
//!
//! * [`cli`]: one file per subcommand (its arguments and its `run`); `main.rs` only parses and
//!   dispatches. Reads flags, calls the wings below, prints, returns the exit code.
//! * [`formats`]: what is read and written: scenario files (and the built-in scenarios), URDF,
//!   candump logs, the CSV's fixed-point text, figures. Text in, typed values out.
//! * [`sim`]: the simulated side: the plant, the drives, the simulator node, the in-process rig,
//!   and [`sim::assemble`], where a scenario becomes a rig.
//! * [`bus`]: how frames travel: the in-process bus with fault injection, the transports
//!   (in-process pair, SocketCAN), lockstep and real time, `armbus sim` / `armbus control`.
//! * [`conformance`]: the drive and master checks against `docs/protocol.md`; the broken test
//!   doubles live in [`conformance::doubles`], which nothing on a production path imports.
//! * [`runs`]: the demo, the fault campaigns, fuzz and soak: they assemble rigs and report.
//! * [`reports`]: budget, DBC, dynamics and gains: computed before anything moves.
//! * [`error`]: the crate's one error type, [`Error`].
//!
//! The firmware crate (`armbus-firmware`) provides the master and the laws; the protocol crate
//! (`armbus-protocol`) the wire format and the bus timing. Nothing here changes what they do.

pub mod bus;
pub mod cli;
pub mod conformance;
pub mod error;
pub mod formats;
pub mod reports;
pub mod runs;
pub mod sim;

pub use error::Error;
