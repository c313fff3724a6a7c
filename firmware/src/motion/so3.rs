//! Orientation in exponential coordinates: `R = exp([ρ]×) R₀`, the rotation vector `ρ` (world axes)
//! relative to the orientation `R₀` at the (re)plan. The angular velocity is `ω = J(ρ) ρ̇` with the
//! left Jacobian `J(ρ) = I + c₁ [ρ]× + c₂ [ρ]×²`, `c₁ = (1 − cos θ)/θ²`, `c₂ = (θ − sin θ)/θ³`,
//! `θ = |ρ|`; the angular acceleration `ω̇ = J(ρ) ρ̈ + J̇(ρ) ρ̇`. Along a geodesic (`ρ̇ ∥ ρ`) both
//! are exactly `ρ̇` and `ρ̈`; at `ρ = 0` too, so a re-plan keeps `ω` and `ω̇` continuous. The
//! coefficients switch to their Taylor series near `θ = 0` (where the closed forms cancel).

use nalgebra::{Matrix3, RealField, Vector3};

use crate::trig::sin_cos_all;

/// Below this `θ²` the coefficients are their series (truncation below the scalar's precision).
fn series_below<S: RealField + Copy>() -> S {
    if S::default_epsilon() > nalgebra::convert(1e-10) {
        nalgebra::convert(0.16)
    } else {
        nalgebra::convert(2e-4)
    }
}

/// The coefficients at one `θ`: `a = sin θ/θ`, the left Jacobian's `c₁`, `c₂`, and their rates
/// `g₁ = c₁'(θ)/θ`, `g₂ = c₂'(θ)/θ` (so `ċ = g (ρ·ρ̇)`). One sine and cosine (the firmware's
/// own, [`crate::trig`]), no call into libm.
#[derive(Clone, Copy)]
struct Coefficients<S> {
    a: S,
    c1: S,
    c2: S,
    g1: S,
    g2: S,
}

impl<S: RealField + Copy> Coefficients<S> {
    fn at(rho: &Vector3<S>) -> Self {
        let c = |x: f64| -> S { nalgebra::convert(x) };
        let t2 = rho.norm_squared();
        if t2 < series_below() {
            return Self {
                a: S::one() - t2 * (c(1.0 / 6.0) - t2 * c(1.0 / 120.0)),
                c1: c(0.5) - t2 * (c(1.0 / 24.0) - t2 * c(1.0 / 720.0)),
                c2: c(1.0 / 6.0) - t2 * (c(1.0 / 120.0) - t2 * c(1.0 / 5040.0)),
                g1: c(-1.0 / 12.0) + t2 * (c(1.0 / 180.0) - t2 * c(1.0 / 6720.0)),
                g2: c(-1.0 / 60.0) + t2 * (c(1.0 / 1260.0) - t2 * c(1.0 / 60480.0)),
            };
        }
        let theta = t2.sqrt();
        let ([s], [co]) = sin_cos_all(&[theta]);
        let t4 = t2 * t2;
        let one_c = S::one() - co;
        Self {
            a: s / theta,
            c1: one_c / t2,
            c2: (theta - s) / (t2 * theta),
            g1: (theta * s - c(2.0) * one_c) / t4,
            g2: (theta * one_c - c(3.0) * (theta - s)) / (t4 * theta),
        }
    }

    /// `exp([ρ]×) = I + a [ρ]× + c₁ [ρ]×²`.
    fn exp(&self, rho: &Vector3<S>) -> Matrix3<S> {
        let k = rho.cross_matrix();
        Matrix3::identity() + k * self.a + k * k * self.c1
    }

    /// `J(ρ) x`.
    fn jacobian_mul(&self, rho: &Vector3<S>, x: &Vector3<S>) -> Vector3<S> {
        let rx = rho.cross(x);
        x + rx * self.c1 + rho.cross(&rx) * self.c2
    }

    /// `J̇(ρ) ρ̇`.
    fn jacobian_rate(&self, rho: &Vector3<S>, rho_dot: &Vector3<S>) -> Vector3<S> {
        let dot = rho.dot(rho_dot);
        let rx = rho.cross(rho_dot);
        rx * (self.g1 * dot) + rho.cross(&rx) * (self.g2 * dot) + rho_dot.cross(&rx) * self.c2
    }
}

/// `exp([ρ]×)`: the rotation by `|ρ|` about `ρ`.
pub fn exp<S: RealField + Copy>(rho: &Vector3<S>) -> Matrix3<S> {
    Coefficients::at(rho).exp(rho)
}

/// `R = exp([ρ]×)`, `ω = J(ρ) ρ̇` and `ω̇ = J(ρ) ρ̈ + J̇(ρ) ρ̇` at once (one sine and cosine).
pub fn exp_with_rates<S: RealField + Copy>(
    rho: &Vector3<S>,
    rho_dot: &Vector3<S>,
    rho_ddot: &Vector3<S>,
) -> (Matrix3<S>, Vector3<S>, Vector3<S>) {
    let k = Coefficients::at(rho);
    (k.exp(rho), k.jacobian_mul(rho, rho_dot), k.jacobian_mul(rho, rho_ddot) + k.jacobian_rate(rho, rho_dot))
}

/// `J(ρ) x`: the angular velocity of `R = exp([ρ]×) R₀` when `ρ̇ = x`.
pub fn left_jacobian_mul<S: RealField + Copy>(rho: &Vector3<S>, x: &Vector3<S>) -> Vector3<S> {
    Coefficients::at(rho).jacobian_mul(rho, x)
}

/// `J̇(ρ) ρ̇`: the part of `ω̇` that is not `J(ρ) ρ̈`.
pub fn left_jacobian_rate<S: RealField + Copy>(rho: &Vector3<S>, rho_dot: &Vector3<S>) -> Vector3<S> {
    Coefficients::at(rho).jacobian_rate(rho, rho_dot)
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
        let ([s], [co]) = sin_cos_all(&[theta * c(0.5)]);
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
        for r in [Vector3::new(1e-3, 0.0, 2e-3), Vector3::new(0.3, 0.1, -0.2), rho] {
            let n = r.norm();
            assert!((exp(&r) - crate::kinematics::axis_angle(&(r / n), n)).norm() < 1e-15);
        }
        assert_eq!(exp(&Vector3::<f32>::zeros()), Matrix3::identity());
    }
}
