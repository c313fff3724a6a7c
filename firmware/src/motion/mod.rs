//! The reference generator: targets become smooth, jerk-limited references within limits.
//!
//! * [`profile`]: one axis, the time-optimal jerk-limited profile from any state to a target
//!   position and velocity; evaluated in closed form at any time.
//! * [`sync`]: several axes that start and arrive together (rest to rest).
//!
//! In: the current reference state, a target and limits. Out: the profile, sampled each cycle.

pub mod profile;
pub mod sync;
