//! The 64 pseudo-random joint states every speed measurement of the control step uses (the
//! criterion bench, `profile_step`, `step_timing`): J4 (the elbow) in 1.2 ± 0.3 rad, the other
//! joints in ±1 rad, speeds in ±1 rad/s. pinocchio's side (`bench/pinocchio/pinocchio_bench.cpp`)
//! draws from the same ranges.

use nalgebra::{RealField, SVector};

/// A xorshift64 generator of uniform numbers in [−1, 1).
fn uniform() -> impl FnMut() -> f64 {
    let mut x: u64 = 0x9e3779b97f4a7c15;
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// One state `(q, q̇)` from the generator.
fn state<S: RealField + Copy>(next: &mut impl FnMut() -> f64) -> (SVector<S, 7>, SVector<S, 7>) {
    let q = SVector::<S, 7>::from_fn(|i, _| nalgebra::convert(if i == 3 { 1.2 + 0.3 * next() } else { next() }));
    let qd = SVector::<S, 7>::from_fn(|_, _| nalgebra::convert(next()));
    (q, qd)
}

/// The 64 states.
pub fn states<S: RealField + Copy>() -> Vec<(SVector<S, 7>, SVector<S, 7>)> {
    let mut next = uniform();
    (0..64).map(|_| state(&mut next)).collect()
}
