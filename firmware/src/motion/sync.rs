//! Several axes moved together: each planned on its own ([`plan`]), the move lasts as long as its
//! slowest axis, and rest to rest every other axis is stretched in time to exactly that duration
//! ([`Profile::stretched`]: same path, velocity, acceleration and jerk scaled down), so all arrive
//! together. From a moving state the axes keep their own time-optimal profiles (each arrives when
//! it can; stretching would change the start's velocity).

use nalgebra::RealField;

use super::profile::{plan, Limits, PlanError, Profile, State};

/// One axis's target: position and velocity (zero acceleration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisTarget<S> {
    /// Position.
    pub position: S,
    /// Velocity, per s.
    pub velocity: S,
}

impl<S: RealField + Copy> AxisTarget<S> {
    /// At rest at `position`.
    pub fn rest(position: S) -> Self {
        Self { position, velocity: S::zero() }
    }
}

/// Why a synchronised move cannot be planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SyncError {
    /// The slices differ in length.
    Lengths,
    /// An axis's profile cannot be planned.
    Axis {
        /// The axis, from 0.
        axis: usize,
        /// Why.
        error: PlanError,
    },
}

/// Plans every axis from `starts` to `targets` within `limits` into `out` (all four of one
/// length); returns the move's duration, s. Rest to rest (every start at rest, every target
/// velocity zero) every axis lasts exactly that duration.
///
/// # Errors
/// Slices of different lengths, or the first axis that cannot be planned; `out` is then partly
/// written (plan into a scratch copy to keep a previous plan).
pub fn plan_synchronised<S: RealField + Copy>(
    starts: &[State<S>],
    targets: &[AxisTarget<S>],
    limits: &[Limits<S>],
    out: &mut [Profile<S>],
) -> Result<S, SyncError> {
    let n = out.len();
    if starts.len() != n || targets.len() != n || limits.len() != n {
        return Err(SyncError::Lengths);
    }
    let mut duration = S::zero();
    for (axis, (((s, t), l), o)) in starts.iter().zip(targets).zip(limits).zip(out.iter_mut()).enumerate() {
        *o = plan(*s, t.position, t.velocity, l).map_err(|error| SyncError::Axis { axis, error })?;
        duration = duration.max(o.duration_s());
    }
    synchronise(out, duration);
    Ok(duration)
}

/// Stretches every rest-to-rest profile of `profiles` to `duration_s` (those that are not, or
/// are longer, stay as they are).
pub fn synchronise<S: RealField + Copy>(profiles: &mut [Profile<S>], duration_s: S) {
    for p in profiles.iter_mut() {
        if let Some(q) = p.stretched(duration_s) {
            *p = q;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_to_rest_axes_arrive_together_within_their_limits() {
        let l = [
            Limits { velocity: 1.0, acceleration: 2.0, jerk: 10.0 },
            Limits { velocity: 0.5, acceleration: 1.0, jerk: 5.0 },
            Limits { velocity: 2.0, acceleration: 4.0, jerk: 40.0 },
        ];
        let starts = [State::rest(0.0), State::rest(1.0), State::rest(-1.0)];
        let targets = [AxisTarget::rest(0.2), AxisTarget::rest(2.0), AxisTarget::rest(-1.0)];
        let mut out = [Profile::rest(0.0); 3];
        let d: f64 = plan_synchronised(&starts, &targets, &l, &mut out).unwrap();
        let slowest = plan(starts[1], 2.0, 0.0, &l[1]).unwrap().duration_s();
        assert_eq!(d, slowest);
        for (p, (lim, t)) in out.iter().zip(l.iter().zip(targets.iter())) {
            assert!((p.duration_s() - d).abs() <= 1e-12 * d || p.duration_s() == 0.0);
            for i in 0..=500 {
                let s = p.at(d * i as f64 / 500.0);
                assert!(s.velocity.abs() <= lim.velocity * (1.0 + 1e-9));
                assert!(s.acceleration.abs() <= lim.acceleration * (1.0 + 1e-9));
                assert!(s.jerk.abs() <= lim.jerk * (1.0 + 1e-9));
            }
            assert!((p.at(d).position - t.position).abs() < 1e-12);
        }
    }

    #[test]
    fn errors_name_the_axis() {
        let l = [Limits { velocity: 1.0, acceleration: 2.0, jerk: 10.0 }; 2];
        let mut out = [Profile::rest(5.0); 2];
        let e = plan_synchronised(
            &[State::rest(0.0), State::rest(0.0)],
            &[AxisTarget::rest(1.0), AxisTarget::rest(f64::NAN)],
            &l,
            &mut out,
        );
        assert_eq!(e, Err(SyncError::Axis { axis: 1, error: PlanError::NotFinite }));
        assert_eq!(plan_synchronised(&[State::rest(0.0)], &[], &l[..1], &mut out[..1]), Err(SyncError::Lengths));
    }
}
