//! # armbus-firmware
//!
//! The `no_std` controller of the armbus arm, generic over the scalar (`f32` on the MCU, `f64` on the
//! host) and the number of joints `N`.
//!
//! * [`model`]: the immutable arm model (pinocchio's `Model`), with the default arm as constants.
//! * [`kinematics`]: the workspace [`kinematics::Data`], forward kinematics, Jacobian, J̇q̇.
//! * [`dynamics`]: RNEA (`C q̇`, `g`), CRBA (`M`), friction, forward dynamics, Λ.
//! * [`linalg`]: Cholesky factorisation that reports a matrix that is not positive definite.
//! * [`pose`]: pose error in exponential coordinates.
//! * [`law`]: the multi-priority impedance laws (Eq 12, 17, 19, 20 and the presets of Sec III-C).
//! * [`motion`]: the reference generator: jerk-limited, time-synchronised moves of the tool and the
//!   posture to targets, re-targetable in any cycle; it fills the law's reference.
//! * [`stability`]: the discrete-time gain check.
//! * [`trig`]: `sin` and `cos` of all joint angles at once; `atan2` in the upper half plane.
//! * [`bus`]: the hardware boundary (CAN / CAN FD controller, clock) as small traits.
//! * [`runtime`]: the bus master: bring-up, cycle, anomaly handling, safe stop. The parts every
//!   drive profile shares are written once in `runtime/` (phases, the law step and its checks,
//!   holds, the stop's sequence, the safety pins, the transmit path); what a profile does on its
//!   bus (bring-up steps, command encoding, reply decoding, how a stop is commanded) is in its
//!   folder `runtime/profiles/<name>/` (native, Damiao MIT, CiA 402).
#![no_std]
// `!(x > y)` is used on purpose: unlike `x <= y` it is true when x is NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

/// The runtime's log lines: through defmt (feature `defmt`, the MCU), the `log` facade (feature
/// `log`, the host), or nowhere. Two format strings, because defmt's `{}` takes `defmt::Format`
/// and log's `{:?}` takes `Debug`. The log target is named (`target: "…"` after the crate's
/// name): it reaches the host's outputs, so it stays what it was when the runtime was one folder.
macro_rules! rt_log {
    (target: $target:literal, $level:ident, $defmt:literal, $log:literal $(, $arg:expr)* $(,)?) => {{
        #[cfg(feature = "defmt")]
        defmt::$level!($defmt $(, $arg)*);
        #[cfg(feature = "log")]
        log::$level!(target: concat!("armbus_firmware::", $target), $log $(, $arg)*);
        #[cfg(not(any(feature = "defmt", feature = "log")))]
        {
            $(let _ = &$arg;)*
        }
    }};
}

/// `for $i in 0..$n $body`, written out for the first 16 values of `$i` so that every copy sees
/// `$i` as a constant: loops inside the body whose length depends on `$i` (the triangles of a
/// factorisation) get constant trip counts and the compiler unrolls them, instead of running
/// short loops of varying length with their counter, compare and branch each time. Values from
/// 16 on run as a plain loop. The body must not `break` or `continue` the copies.
macro_rules! unrolled_for {
    ($i:ident in 0..$n:expr => $body:block) => {{
        unrolled_for!(@each $i, $n, $body, 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
        #[allow(clippy::reversed_empty_ranges)]
        for $i in 16..$n $body
    }};
    ($i:ident in (0..$n:expr).rev() => $body:block) => {{
        #[allow(clippy::reversed_empty_ranges)]
        for $i in (16..$n).rev() $body
        unrolled_for!(@each $i, $n, $body, 15 14 13 12 11 10 9 8 7 6 5 4 3 2 1 0);
    }};
    (@each $i:ident, $n:expr, $body:block, $($k:literal)*) => {
        $(
            // The last copy may assign a carried value that no later copy reads.
            #[allow(clippy::absurd_extreme_comparisons, unused_assignments)]
            if $k < $n {
                let $i: usize = $k;
                $body
            }
        )*
    };
}

pub mod bus;
pub mod dynamics;
pub mod kinematics;
pub mod law;
pub mod linalg;
pub mod model;
pub mod motion;
pub mod period;
pub mod pose;
pub mod runtime;
pub mod stability;
pub mod trig;

pub use armbus_protocol as protocol;

/// The bus layout of the default 7-joint arm on CAN FD with bit-rate switch.
pub fn default_layout() -> protocol::Layout {
    protocol::Layout::r2(protocol::BusKind::Fd { brs: true })
}

#[cfg(test)]
mod tests {
    #[test]
    fn default_layout_is_the_r2_arm() {
        let l = super::default_layout();
        assert_eq!(l.joints(), 7);
        assert_eq!(l.cycle_frames(), 1);
    }
}
