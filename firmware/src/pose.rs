//! Pose error in exponential coordinates.
//!
//! `x̃ = [p − p*, log(R R*ᵀ)]`: the position error and the rotation vector (axis · angle) of the
//! orientation error `R R*ᵀ`, in world axes. This equals `R* log(R*ᵀ R)` (the body-frame error
//! carried to the world).
//!
//! [`rotation_log`] is accurate over the whole range `0 ≤ θ ≤ π`:
//!
//! * small and medium angles (`cos θ ≥ 0`): `ω = θ / sin θ · vee(R − Rᵀ)/2`, with the Taylor series
//!   `θ/sin θ ≈ 1 + θ²/6 + 7θ⁴/360` near 0;
//! * large angles (`cos θ < 0`): the axis from the symmetric part
//!   `(R + Rᵀ)/2 − cos θ · I = (1 − cos θ) a aᵀ` (largest diagonal first), its sign from
//!   `vee(R − Rᵀ)/2 = sin θ · a`; at exactly π either sign is a valid logarithm.

use nalgebra::{Matrix3, RealField, Vector3, Vector6};

use crate::trig::angle_upper_half;

/// The rotation vector `θ a` of `r` (a rotation matrix), `0 ≤ θ ≤ π`.
pub fn rotation_log<S: RealField + Copy>(r: &Matrix3<S>) -> Vector3<S> {
    let half: S = nalgebra::convert(0.5);
    let one = S::one();
    // sin θ · a
    let v = Vector3::new(r.m32 - r.m23, r.m13 - r.m31, r.m21 - r.m12) * half;
    let cos = ((r.m11 + r.m22 + r.m33 - one) * half).clamp(-one, one);
    let sin = v.norm();
    let theta = angle_upper_half(sin, cos);
    if cos >= S::zero() {
        let t2 = theta * theta;
        let factor = if theta < nalgebra::convert(1e-3) {
            one + t2 / nalgebra::convert(6.0) + t2 * t2 * nalgebra::convert(7.0 / 360.0)
        } else {
            theta / sin
        };
        return v * factor;
    }
    // Large angle: a aᵀ = (sym(R) − cos θ I) / (1 − cos θ).
    let denom = one - cos; // ≥ 1 here
    let b = |i: usize, j: usize| -> S {
        let sym = (r[(i, j)] + r[(j, i)]) * half;
        let diag = if i == j { cos } else { S::zero() };
        (sym - diag) / denom
    };
    let d = [b(0, 0), b(1, 1), b(2, 2)];
    let k = if d[0] >= d[1] && d[0] >= d[2] {
        0
    } else if d[1] >= d[2] {
        1
    } else {
        2
    };
    let dk = match k {
        0 => d[0],
        1 => d[1],
        _ => d[2],
    };
    let ak = dk.max(S::zero()).sqrt();
    if ak <= S::zero() {
        return Vector3::zeros();
    }
    let mut a = Vector3::new(b(0, k) / ak, b(1, k) / ak, b(2, k) / ak);
    // b(k, k) / ak = ak exactly; keep the computed value for symmetry with the others.
    a /= a.norm();
    if a.dot(&v) < S::zero() {
        a = -a;
    }
    a * theta
}

/// `x̃ = [p − p*, log(R R*ᵀ)]` (world axes).
pub fn pose_error<S: RealField + Copy>(
    position_m: &Vector3<S>,
    rotation: &Matrix3<S>,
    ref_position_m: &Vector3<S>,
    ref_rotation: &Matrix3<S>,
) -> Vector6<S> {
    let dp = position_m - ref_position_m;
    let w = rotation_log(&(rotation * ref_rotation.transpose()));
    Vector6::new(dp.x, dp.y, dp.z, w.x, w.y, w.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::axis_angle;
    use core::f64::consts::PI;

    fn check(axis: Vector3<f64>, angle: f64, tol: f64) {
        let a = axis.normalize();
        let r = axis_angle(&a, angle);
        let w = rotation_log(&r);
        assert!((axis_angle(&w.normalize(), w.norm()) - r).norm() < tol || w.norm() < 1e-300, "{axis:?} {angle}");
        if angle < PI - 1e-9 {
            assert!((w - a * angle).norm() < tol, "{axis:?} {angle}: {w:?}");
        } else {
            assert!((w.norm() - angle).abs() < tol, "{axis:?} {angle}: |w| = {}", w.norm());
        }
    }

    #[test]
    fn log_over_the_whole_range() {
        let axes = [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, -2.0, 0.5),
            Vector3::new(-0.3, 0.2, -0.9),
        ];
        let angles = [0.0, 1e-12, 1e-8, 1e-4, 1e-3, 0.3, 1.0, PI / 2.0, 2.0, 3.0, PI - 1e-3, PI - 1e-6, PI - 1e-9, PI];
        for a in axes {
            for t in angles {
                check(a, t, 1e-9);
            }
        }
    }

    #[test]
    fn near_pi_keeps_the_axis_sign() {
        let a = Vector3::new(0.2, 0.5, -0.8).normalize();
        let w = rotation_log(&axis_angle(&a, PI - 1e-5));
        assert!((w - a * (PI - 1e-5)).norm() < 1e-9, "{w:?}");
        let w = rotation_log(&axis_angle(&-a, PI - 1e-5));
        assert!((w + a * (PI - 1e-5)).norm() < 1e-9, "{w:?}");
    }

    #[test]
    fn f32_is_accurate_near_zero_and_pi() {
        let a = Vector3::<f32>::new(0.0, 0.6, 0.8);
        for t in [1e-6f32, 1e-3, 0.5, 3.1, core::f32::consts::PI] {
            let w = rotation_log(&axis_angle(&a, t));
            assert!((w.norm() - t).abs() < 2e-6 * t.max(1.0), "{t}: {w:?}");
            assert!(w.iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn pose_error_is_world_axes() {
        let rr = axis_angle(&Vector3::new(0.0, 0.0, 1.0), -PI / 2.0);
        let delta = axis_angle(&Vector3::new(1.0, 0.0, 0.0), 0.1);
        let e = pose_error(&Vector3::new(1.0, 2.0, 3.0), &(delta * rr), &Vector3::new(1.0, 2.0, 2.5), &rr);
        assert!((e - Vector6::new(0.0, 0.0, 0.5, 0.1, 0.0, 0.0)).norm() < 1e-12);
    }
}
