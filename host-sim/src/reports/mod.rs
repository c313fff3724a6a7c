//! What the tools tell before anything moves: the bus budget, the DBC, the dynamics and gains.
//!
//! * [`budget`]: `armbus budget` as text or JSON.
//! * [`dbc`]: `armbus dbc`.
//! * [`inspect`]: `armbus dynamics` and `armbus gains`.

pub mod budget;
pub mod dbc;
pub mod discrete;
pub mod inspect;
