//! Robustness near singularities: the damped least squares of the weighted pseudo-inverse
//! (`J W⁻¹ Jᵀ + λ² I`, λ faded in below a threshold of its smallest eigenvalue estimate), and
//! the same for M in the W = M laws.

use nalgebra::{Matrix6, RealField, SMatrix, SVector, Vector6};

use crate::linalg::{default_tolerance, Cholesky, UnitInverse};

use super::*;

/// Damped-least-squares settings (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robustness<S: RealField + Copy> {
    /// ε: damping starts when the smallest-eigenvalue estimate of `J W⁻¹ Jᵀ` drops below this (its
    /// units are those of `J W⁻¹ Jᵀ`: m² for W = I, 1/kg for W = M on the linear block).
    pub threshold: S,
    /// λ²_max: the damping at an exact singularity.
    pub max_damping: S,
    /// ε_M, kg·m²: M is regularised to `M + μ I` for its solves (M⁻¹, Λ) when the estimate of its
    /// smallest eigenvalue drops below this, as a small rotor inertia would. The default arm's M is
    /// singular at the straight elbow (J3 and J5 coaxial, nothing between them).
    pub mass_threshold: S,
    /// μ_max, kg·m²: the regularisation at an exactly singular M.
    pub mass_max_damping: S,
}

impl<S: RealField + Copy> Robustness<S> {
    /// Defaults that suit an arm of about a metre and ten kilograms, per weighting (A's units
    /// differ): W = I: ε = λ²_max = 10⁻³ (damping below σ_min(J) ≈ 3 cm of lever); W = M:
    /// ε = λ²_max = 10⁻² (Λ's largest eigenvalue above 100 kg); any other W: 10⁻³.
    pub fn default_for<const N: usize>(weighting: &Weighting<S, N>) -> Self {
        let e: S = match weighting {
            Weighting::Inertia => nalgebra::convert(1e-2),
            Weighting::Identity | Weighting::Matrix(_) => nalgebra::convert(1e-3),
        };
        let m: S = nalgebra::convert(1e-4);
        Self { threshold: e, max_damping: e, mass_threshold: m, mass_max_damping: m }
    }

    /// `λ²` for the smallest-eigenvalue estimate `sigma` of `J W⁻¹ Jᵀ`.
    pub fn damping(&self, sigma: S) -> S {
        fade(sigma, self.threshold, self.max_damping)
    }

    /// `μ` for the smallest-eigenvalue estimate `sigma` of M.
    pub fn mass_damping(&self, sigma: S) -> S {
        fade(sigma, self.mass_threshold, self.mass_max_damping)
    }
}

/// `max (1 − (σ/ε)²)` below ε, 0 above.
fn fade<S: RealField + Copy>(sigma: S, threshold: S, max: S) -> S {
    if !(sigma < threshold) || threshold <= S::zero() {
        return S::zero();
    }
    let r = sigma.max(S::zero()) / threshold;
    max * (S::one() - r * r)
}

/// `Y = W⁻¹ Jᵀ`, explicitly or (W = M) through the factor of M.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum WeightedJt<S: RealField + Copy, const N: usize> {
    Explicit(SMatrix<S, N, 6>),
    Inertia,
}

/// The factored `A = J W⁻¹ Jᵀ (+ λ² I)` and `Y = W⁻¹ Jᵀ`: `J_W⁺ b = Y A⁻¹ b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct WeightedPinv<S: RealField + Copy, const N: usize> {
    pub(super) y: WeightedJt<S, N>,
    pub(super) a: Cholesky<S, 6>,
    /// `L̃⁻¹` of `a`'s unit factor: the eigenvalue bound is computed from it, and the solves with A
    /// use it.
    pub(super) a_inv: UnitInverse<S, 6>,
    pub(super) damping: S,
}

impl<S: RealField + Copy, const N: usize> WeightedPinv<S, N> {
    /// A placeholder for [`WeightedPinv::build`] to fill in place.
    #[inline(always)]
    pub(super) fn zeroed() -> Self {
        Self { y: WeightedJt::Inertia, a: Cholesky::zeroed(), a_inv: UnitInverse::zeroed(), damping: S::zero() }
    }

    /// Factors `A = J W⁻¹ Jᵀ` (damped near a singularity) into `self`, with `Y = W⁻¹ Jᵀ` when W is
    /// not M, from J and (W = M) `Λ⁻¹ = J M⁻¹ Jᵀ`. In place: the factor is not moved or copied.
    #[inline(always)]
    pub(super) fn build(
        &mut self,
        law: &Law<S, N>,
        jacobian: &SMatrix<S, 6, N>,
        lambda_inv: &Matrix6<S>,
        robust: Option<&Robustness<S>>,
    ) -> Result<(), LawError> {
        // The law's W, matched by reference (`Law::weighting` would copy an N×N matrix).
        let weighting = match law {
            Law::General { weighting, .. } | Law::LoadSensorFree { weighting } => weighting,
            Law::MinAcceleration => &Weighting::Identity,
            Law::Gauss => &Weighting::Inertia,
        };
        self.damping = match weighting {
            Weighting::Identity => {
                let jt = jacobian.transpose();
                let a = jacobian * jt;
                self.y = WeightedJt::Explicit(jt);
                factor_task(&mut self.a, &mut self.a_inv, &a, robust)?
            }
            // A = Λ⁻¹, factored where it lies; W⁻¹Jᵀ = M⁻¹Jᵀ is applied through M's factor.
            Weighting::Inertia => {
                self.y = WeightedJt::Inertia;
                factor_task(&mut self.a, &mut self.a_inv, lambda_inv, robust)?
            }
            Weighting::Matrix(w) => {
                let wc = Cholesky::new(w).map_err(|_| LawError::InertiaNotPositiveDefinite)?;
                let y = wc.solve_matrix(&jacobian.transpose());
                let a = jacobian * y;
                self.y = WeightedJt::Explicit(y);
                factor_task(
                    &mut self.a,
                    &mut self.a_inv,
                    &((a + a.transpose()) * nalgebra::convert::<f64, S>(0.5)),
                    robust,
                )?
            }
        };
        Ok(())
    }

    /// `J_W⁺ b`.
    pub(super) fn apply(&self, terms: &Terms<S, N>, b: &Vector6<S>) -> SVector<S, N> {
        let x = self.a.solve_by_inverse(&self.a_inv, b);
        match &self.y {
            WeightedJt::Explicit(y) => y * x,
            WeightedJt::Inertia => terms.mass_chol.solve(&terms.jacobian.tr_mul(&x)),
        }
    }
}

impl<S: RealField + Copy, const N: usize> Controller<S, N> {
    /// This law's `J W⁻¹ Jᵀ` at `terms`, factored into `pinv` ([`WeightedPinv::build`] with the
    /// law, the terms' J and Λ⁻¹ and the robustness), for the callers off the cyclic path. The step
    /// builds its own into `terms.pinv`, where it lies.
    #[inline(always)]
    pub(super) fn factor_task_into(&self, terms: &Terms<S, N>, pinv: &mut WeightedPinv<S, N>) -> Result<(), LawError> {
        pinv.build(&self.law, &terms.jacobian, &terms.task.lambda_inv, self.robustness.as_ref())
    }
}

/// Factors `A = J W⁻¹ Jᵀ` into `chol`, damped to `A + λ² I` near a singularity when `robust` is
/// given (see [`Robustness`]), and inverts its unit factor into `inv`; returns λ².
#[inline(always)]
pub(super) fn factor_task<S: RealField + Copy>(
    chol: &mut Cholesky<S, 6>,
    inv: &mut UnitInverse<S, 6>,
    a: &Matrix6<S>,
    robust: Option<&Robustness<S>>,
) -> Result<S, LawError> {
    let singular = |_| LawError::TaskSingular;
    let exact = chol.factor(a, default_tolerance());
    let sigma = chol.invert_unit(inv);
    let Some(r) = robust else {
        exact.map_err(singular)?;
        return Ok(S::zero());
    };
    let sigma = if exact.is_ok() { sigma } else { S::zero() };
    let damping = r.damping(sigma);
    if exact.is_err() || damping > S::zero() {
        chol.factor(&(a + Matrix6::identity() * damping), default_tolerance()).map_err(singular)?;
        chol.invert_unit(inv);
    }
    Ok(damping)
}
