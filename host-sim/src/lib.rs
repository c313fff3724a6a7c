//! # armbus-sim
//!
//! The host side of armbus: the `armbus` command-line tool, the simulated arm and drives, the
//! buses and transports, and the runs built from them. Every subcommand is a library function, so
//! that tests call exactly what users run.
//!
//! The wings, from the top down (a wing imports only wings below it), and what flows between them:
//!
//! * [`cli`]: one file per subcommand (its arguments and its `run`); `main.rs` only parses and
//!   dispatches. Reads flags, calls the wings below, prints, returns the exit code.
//! * [`profiles`]: the registry of the drive profiles ([`profiles::Profile`], the CLI's
//!   `--profile` values, [`profiles::Registry`], the scenario format's [`profiles::CATALOG`]) and
//!   one folder per profile with all that is its own: its simulated drive or motor and node, its
//!   master as the loops drive it, its rig glue (the native one: [`profiles::native::rig::Rig`]
//!   and its period order), its campaign cases, its conformance rules, served drives and broken
//!   doubles, its file formats, its rules in the scenario format and its built-in scenarios, its
//!   fuzz inputs (and the native soak). Built on the wings below, which name no profile and
//!   import nothing above them: the registry hands its parts down (a `Catalog`, a `Profiles`, a
//!   fuzz table).
//! * [`runs`]: the demo, the fault campaign runner, bus errors and fuzz: they assemble rigs and
//!   report.
//! * [`reports`]: budget, DBC, dynamics and gains: computed before anything moves.
//! * [`rig`]: the whole system: [`rig::assemble`] (scenario → rig), the in-process rig of every
//!   profile ([`rig::played::ProfileRig`] over [`rig::profile::HostProfile`], the master's port
//!   [`rig::MasterPort`]), and `armbus sim` / `armbus control` ([`rig::twoproc`]).
//! * [`conformance`]: the conformance framework, written once for every profile: the rules and their
//!   report, the served drives, the virtual clock, the sessions of a master, the broken doubles.
//! * [`bus`]: how frames travel: the in-process bus, the transports (in-process pair, SocketCAN),
//!   one lockstep and one real-time loop over a transport, the master's side of them
//!   ([`bus::master::HostMaster`]), the cycle statistics.
//! * [`sim`]: the simulated side: the plant (with the joints' end stops), what every drive shares,
//!   the simulator's side of a bus ([`sim::node::SimulatedNode`], [`sim::ticked::TickedNode`]),
//!   the fault injection, the seeded generator.
//! * [`formats`]: what is read and written: scenario files (over the profiles' rules and built-in
//!   scenarios their caller gives, [`formats::scenario::Catalog`]), fault tables, URDF, candump
//!   logs, the lockstep markers, the CSV's fixed-point text, figures. Text in, typed values out.
//! * [`error`]: the crate's one error type, [`Error`].
//!
//! The firmware crate (`armbus-firmware`) provides the master and the laws; the protocol crate
//! (`armbus-protocol`) the wire format and the bus timing. Nothing here changes what they do.

pub mod bus;
pub mod cli;
pub mod conformance;
pub mod error;
pub mod formats;
pub mod profiles;
pub mod reports;
pub mod rig;
pub mod runs;
pub mod sim;

pub use error::Error;

/// Largest joint count the command-line tools dispatch to (the model is a const generic).
pub const MAX_JOINTS: usize = 12;

/// Calls `$f::<N>($args)` for the runtime joint count `$n` in 1..=12 (`$f::<_>(...)`: `$f::<_, N>`,
/// for a function generic over its transport first).
#[macro_export]
macro_rules! with_joints {
    ($n:expr, $f:ident :: <_> $args:tt, $otherwise:expr) => {
        $crate::with_joints!(@arms $n, $otherwise, [1 2 3 4 5 6 7 8 9 10 11 12], $f, [_], $args)
    };
    ($n:expr, $f:ident $args:tt, $otherwise:expr) => {
        $crate::with_joints!(@arms $n, $otherwise, [1 2 3 4 5 6 7 8 9 10 11 12], $f, [], $args)
    };
    (@arms $n:expr, $otherwise:expr, [$($k:literal)+], $f:ident, $g:tt, $args:tt) => {
        match $n {
            $($k => $crate::with_joints!(@call $k, $f, $g, $args),)+
            _ => $otherwise,
        }
    };
    (@call $k:literal, $f:ident, [_], ($($args:expr),*)) => { $f::<_, $k>($($args),*) };
    (@call $k:literal, $f:ident, [], ($($args:expr),*)) => { $f::<$k>($($args),*) };
}
