//! The reference generator: targets become smooth, jerk-limited references within limits.
//!
//! * [`profile`]: one axis, the time-optimal jerk-limited profile from any state to a target
//!   position and velocity; evaluated in closed form at any time.
//! * [`sync`]: several axes that start and arrive together (rest to rest).
//! * [`so3`]: orientation in exponential coordinates (rotation vectors), never Euler angles.
//! * [`generator`]: the tool (line and geodesic) and the posture (N joints); targets validated
//!   (refused with a [`generator::Refusal`], counted); fills the law's [`crate::law::Reference`].
//!
//! In: the current reference state, a target and limits ([`generator::Generator::set_target`], the
//! one entry point), the period ([`generator::Generator::advance`]). Out: each cycle's reference
//! ([`generator::Generator::fill`]): pose, twist, acceleration, q*, q̇*.

pub mod generator;
pub mod profile;
pub mod so3;
pub mod sync;
