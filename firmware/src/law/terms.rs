//! The terms of the arm at one state that every law reads: kinematics, J, J̇q̇, M and its factor,
//! C q̇ + g, Λ⁻¹ and the rows it is formed from (assembled in place, once per step).

use nalgebra::{RealField, SMatrix, SVector, Vector6};

use crate::dynamics::{crba_in, nonlinear_effects_and_jdot_qd, TaskInertia};
use crate::kinematics::{forward_kinematics_with, jacobian_in, Data, Structure};
use crate::linalg::{default_tolerance, Cholesky, NotPositiveDefinite};
use crate::model::Model;

use super::*;

/// Everything of the arm at one state that the laws read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terms<S: RealField + Copy, const N: usize> {
    /// J, 6×N.
    pub jacobian: SMatrix<S, 6, N>,
    /// J̇ q̇.
    pub jdot_qd: Vector6<S>,
    /// M.
    pub mass: SMatrix<S, N, N>,
    /// Cholesky factor of M.
    pub mass_chol: Cholesky<S, N>,
    /// Λ⁻¹.
    pub task: TaskInertia<S>,
    /// The rows of `X̃ = L̃⁻¹ Jᵀ` (N×6, L̃ the unit factor of M, so that `Λ⁻¹ = X̃ᵀ D⁻¹ X̃`), kept
    /// from forming Λ⁻¹ for the velocity-gain diagonal.
    pub unit_solved_jt: [[S; 6]; N],
    /// C q̇ + g.
    pub nle_nm: SVector<S, N>,
    /// The regularisation μ added to M for its solves (0 unless M is near singular).
    pub mass_damping: S,
    /// The step's factor of `J W⁻¹ Jᵀ` (its law's W), kept here so that a cyclic caller's step
    /// does not clear a new one each time (written by every step before it is read).
    pub(super) pinv: WeightedPinv<S, N>,
}

impl<S: RealField + Copy, const N: usize> Terms<S, N> {
    /// Kinematics and dynamics at `(q, q̇)`. With `robust`, a near-singular M is regularised
    /// (see [`Robustness::mass_threshold`]); without, it is an error.
    pub fn compute(
        model: &Model<S, N>,
        data: &mut Data<S, N>,
        q: &SVector<S, N>,
        qd: &SVector<S, N>,
        robust: Option<&Robustness<S>>,
    ) -> Result<Self, LawError> {
        let mut terms = Self::zeroed();
        terms.update(model, data, q, qd, robust)?;
        Ok(terms)
    }

    /// All zeros: a place for [`Terms::update`] to fill.
    pub fn zeroed() -> Self {
        Self {
            jacobian: SMatrix::zeros(),
            jdot_qd: Vector6::zeros(),
            mass: SMatrix::zeros(),
            mass_chol: Cholesky::zeroed(),
            task: TaskInertia::zeroed(),
            unit_solved_jt: [[S::zero(); 6]; N],
            nle_nm: SVector::zeros(),
            mass_damping: S::zero(),
            pinv: WeightedPinv::zeroed(),
        }
    }

    /// [`Terms::compute`] in place: every matrix is written where it stays (no copies of the
    /// factors). On an error `self` is not a valid evaluation.
    pub fn update(
        &mut self,
        model: &Model<S, N>,
        data: &mut Data<S, N>,
        q: &SVector<S, N>,
        qd: &SVector<S, N>,
        robust: Option<&Robustness<S>>,
    ) -> Result<(), LawError> {
        self.update_with(model, &Structure::of(model), data, q, qd, robust)
    }

    /// [`Terms::update`] with the model's structure found beforehand (`Structure::of(model)`, as
    /// the controller keeps it). Out of line: one copy for both (flash).
    #[inline(never)]
    pub(crate) fn update_with(
        &mut self,
        model: &Model<S, N>,
        structure: &Structure<N>,
        data: &mut Data<S, N>,
        q: &SVector<S, N>,
        qd: &SVector<S, N>,
        robust: Option<&Robustness<S>>,
    ) -> Result<(), LawError> {
        let refuse = |NotPositiveDefinite { pivot }| LawError::MassNotPositiveDefinite { pivot };
        forward_kinematics_with(model, structure, data, q);
        jacobian_in(data, &mut self.jacobian);
        crba_in(model, data, &mut self.mass);
        let exact = self.mass_chol.factor(&self.mass, default_tolerance());
        self.mass_damping = S::zero();
        match robust {
            None => exact.map_err(refuse)?,
            Some(r) => {
                let sigma = if exact.is_ok() {
                    // Above the threshold the regularisation is zero, whichever bound says so.
                    let quick = self.mass_chol.smallest_eigenvalue_quick_bound();
                    if quick >= r.mass_threshold {
                        quick
                    } else {
                        self.mass_chol.smallest_eigenvalue_bound()
                    }
                } else {
                    S::zero()
                };
                let mu = r.mass_damping(sigma);
                if mu > S::zero() {
                    let regularised = self.mass + SMatrix::<S, N, N>::identity() * mu;
                    self.mass_chol.factor(&regularised, default_tolerance()).map_err(refuse)?;
                    self.mass_damping = mu;
                } else {
                    exact.map_err(refuse)?;
                }
            }
        }
        self.task.update_keeping_rows(&self.mass_chol, &self.jacobian, &mut self.unit_solved_jt);
        (self.nle_nm, self.jdot_qd) = nonlinear_effects_and_jdot_qd(model, data, qd);
        Ok(())
    }
}
