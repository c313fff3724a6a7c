//! Orientation in exponential coordinates: `R = exp([ρ]×) R₀`, the rotation vector `ρ` (world axes)
//! relative to the orientation `R₀` at the (re)plan. The angular velocity is `ω = J(ρ) ρ̇` with the
//! left Jacobian `J(ρ) = I + c₁ [ρ]× + c₂ [ρ]×²`, `c₁ = (1 − cos θ)/θ²`, `c₂ = (θ − sin θ)/θ³`,
//! `θ = |ρ|`; the angular acceleration `ω̇ = J(ρ) ρ̈ + J̇(ρ) ρ̇`. Along a geodesic (`ρ̇ ∥ ρ`) both
//! are exactly `ρ̇` and `ρ̈`; at `ρ = 0` too, so a re-plan keeps `ω` and `ω̇` continuous. The
//! coefficients switch to their Taylor series near `θ = 0` (where the closed forms cancel).

use nalgebra::{Matrix3, RealField, Vector3};

use crate::kinematics::axis_angle;

/// `exp([ρ]×)`: the rotation by `|ρ|` about `ρ`.
pub fn exp<S: RealField + Copy>(rho: &Vector3<S>) -> Matrix3<S> {
    let theta = rho.norm();
    if theta <= S::zero() {
        return Matrix3::identity();
    }
    axis_angle(&(rho / theta), theta)
}

/// Below this `θ²` the coefficients are their series (truncation below the scalar's precision).
fn series_below<S: RealField + Copy>() -> S {
    if S::default_epsilon() > nalgebra::convert(1e-10) {
        nalgebra::convert(0.16)
    } else {
        nalgebra::convert(2e-4)
    }
}

/// `(c₁, c₂)` of the left Jacobian at `θ² = t2`.
fn coefficients<S: RealField + Copy>(t2: S) -> (S, S) {
    let c = |x: f64| -> S { nalgebra::convert(x) };
    if t2 < series_below() {
        (
            c(0.5) - t2 * (c(1.0 / 24.0) - t2 * c(1.0 / 720.0)),
            c(1.0 / 6.0) - t2 * (c(1.0 / 120.0) - t2 * c(1.0 / 5040.0)),
        )
    } else {
        let theta = t2.sqrt();
        let (s, co) = theta.sin_cos();
        ((S::one() - co) / t2, (theta - s) / (t2 * theta))
    }
}

/// `J(ρ) x`: the angular velocity of `R = exp([ρ]×) R₀` when `ρ̇ = x`.
pub fn left_jacobian_mul<S: RealField + Copy>(rho: &Vector3<S>, x: &Vector3<S>) -> Vector3<S> {
    let (c1, c2) = coefficients(rho.norm_squared());
    let rx = rho.cross(x);
    x + rx * c1 + rho.cross(&rx) * c2
}

/// `J̇(ρ) ρ̇`: the part of `ω̇` that is not `J(ρ) ρ̈`.
pub fn left_jacobian_rate<S: RealField + Copy>(rho: &Vector3<S>, rho_dot: &Vector3<S>) -> Vector3<S> {
    let c = |x: f64| -> S { nalgebra::convert(x) };
    let t2 = rho.norm_squared();
    let (_, c2) = coefficients(t2);
    // g₁ = c₁'(θ)/θ, g₂ = c₂'(θ)/θ (θ̇ = ρ·ρ̇/θ).
    let (g1, g2) = if t2 < series_below() {
        (
            c(-1.0 / 12.0) + t2 * (c(1.0 / 180.0) - t2 * c(1.0 / 6720.0)),
            c(-1.0 / 60.0) + t2 * (c(1.0 / 1260.0) - t2 * c(1.0 / 60480.0)),
        )
    } else {
        let theta = t2.sqrt();
        let (s, co) = theta.sin_cos();
        let t4 = t2 * t2;
        ((theta * s - c(2.0) * (S::one() - co)) / t4, (theta * (S::one() - co) - c(3.0) * (theta - s)) / (t4 * theta))
    };
    let dot = rho.dot(rho_dot);
    let rx = rho.cross(rho_dot);
    rx * (g1 * dot) + rho.cross(&rx) * (g2 * dot) + rho_dot.cross(&rx) * c2
}

/// `J(ρ)⁻¹ ω`: the `ρ̇` that gives the angular velocity `ω` at `ρ` (`|ρ| < 2π`).
pub fn left_jacobian_inv_mul<S: RealField + Copy>(rho: &Vector3<S>, omega: &Vector3<S>) -> Vector3<S> {
    let c = |x: f64| -> S { nalgebra::convert(x) };
    let t2 = rho.norm_squared();
    // c₃ = 1/θ² − cot(θ/2)/(2θ).
    let c3 = if t2 < series_below() {
        c(1.0 / 12.0) + t2 * (c(1.0 / 720.0) + t2 * c(1.0 / 30240.0))
    } else {
        let theta = t2.sqrt();
        let (s, co) = (theta * c(0.5)).sin_cos();
        S::one() / t2 - co / (s * c(2.0) * theta)
    };
    let rx = rho.cross(omega);
    omega - rx * c(0.5) + rho.cross(&rx) * c3
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ω from finite differences of `R(t) = exp([ρ(t)]×)`: vee(Ṙ Rᵀ).
    fn omega_fd(rho: impl Fn(f64) -> Vector3<f64>, t: f64) -> Vector3<f64> {
        let h = 1e-6;
        let rd = (exp(&rho(t + h)) - exp(&rho(t - h))) / (2.0 * h);
        let w = rd * exp(&rho(t)).transpose();
        Vector3::new(w.m32 - w.m23, w.m13 - w.m31, w.m21 - w.m12) * 0.5
    }

    #[test]
    fn jacobian_gives_the_angular_velocity_and_acceleration() {
        for scale in [1e-3, 0.05, 0.3, 1.0, 2.5] {
            let rho = |t: f64| Vector3::new(0.3 + t, -0.2 + 0.5 * t * t, 0.1 - 0.7 * t) * scale;
            let rho_dot = |t: f64| Vector3::new(1.0, t, -0.7) * scale;
            let rho_ddot = Vector3::new(0.0, 1.0, 0.0) * scale;
            let t = 0.2;
            let w = left_jacobian_mul(&rho(t), &rho_dot(t));
            assert!((w - omega_fd(rho, t)).norm() < 1e-7, "{scale}: {w} vs {}", omega_fd(rho, t));
            let h = 1e-5;
            let wdot_fd = (left_jacobian_mul(&rho(t + h), &rho_dot(t + h))
                - left_jacobian_mul(&rho(t - h), &rho_dot(t - h)))
                / (2.0 * h);
            let wdot = left_jacobian_mul(&rho(t), &rho_ddot) + left_jacobian_rate(&rho(t), &rho_dot(t));
            assert!((wdot - wdot_fd).norm() < 1e-6, "{scale}: {wdot} vs {wdot_fd}");
            let back = left_jacobian_inv_mul(&rho(t), &w);
            assert!((back - rho_dot(t)).norm() < 1e-12);
        }
    }

    #[test]
    fn exp_inverts_the_log() {
        let rho = Vector3::new(0.4, -1.2, 2.0);
        let back = crate::pose::rotation_log(&exp(&rho));
        assert!((back - rho).norm() < 1e-12);
        assert_eq!(exp(&Vector3::<f32>::zeros()), Matrix3::identity());
    }
}
