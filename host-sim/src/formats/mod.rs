//! File and text formats the tools read and write; no simulation in here.
//!
//! * [`scenario`]: scenario files (TOML), and the built-in scenarios (`host-sim/scenarios/`).
//! * [`urdf`]: URDF → a serial chain of the firmware's model.
//! * [`faults`]: the `[[fault]]` tables.
//! * [`motion`]: `[motion]` (the reference generator's limits, the tool's box) and `[[target]]`.
//! * [`field`]: a field that cannot be used ([`field::ScenarioError`]), and the limits of the values.
//! * [`marker`]: the lockstep marker frames of two-program runs.
//! * [`candump`]: candump logs, read (`armbus decode`) and written (`bus.log`).
//! * [`fixedfmt`]: fast fixed-point decimal text for the CSV recorder.
//! * [`plot`]: the demo's figures (PNG, SVG).

pub mod candump;
pub mod faults;
pub mod field;
pub mod fixedfmt;
pub mod marker;
pub mod motion;
pub mod plot;
pub mod scenario;
pub mod urdf;
