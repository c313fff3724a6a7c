//! # armbus-sim
//!
//! Host-side tools of armbus: the `armbus` command-line tool's subcommands as library functions,
//! so that tests call exactly what users run.
//!
//! * [`budget`]: the bus budget report (`armbus budget`).
//! * [`dbc`]: the DBC file (`armbus dbc`).

pub mod budget;
pub mod buserrors;
pub mod campaign;
pub mod conformance;
pub mod dbc;
pub mod decode;
pub mod demo;
pub mod drive;
pub mod faults;
pub mod fixedfmt;
pub mod fuzz;
pub mod inproc;
pub mod inspect;
pub mod lockstep;
pub mod plant;
pub mod plot;
pub mod rig;
pub mod scenario;
pub mod sim;
pub mod soak;
pub mod transport;
pub mod twoproc;
pub mod urdf;
