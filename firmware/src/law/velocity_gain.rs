//! The diagonal of a law's velocity gain `∂u/∂q̇` at one state, analytically from its terms: what a
//! drive can take into its own fast loop as `τ = τ_ff − d_j q̇_j` (`docs/control.md`).
//!
//! Every law here is affine in q̇ once the arm's terms are fixed: q̇ enters through the Cartesian
//! damping `f* = D (J q̇ − ẋ_r) + …` and the joint damping `τ* = D_j (q̇ − q̇_r) + …`. The terms' own
//! dependence on q̇ (J̇ q̇, and η = C q̇ + g, which is not part of u) is left out: it is quadratic in
//! the speed and small beside the damping at the speeds an arm runs.
//!
//! With `P = J_W⁺` (N×6), `R = M P`, `X = Ω⁻¹ D J` and `E = Ω_j⁻¹ D_j`, the laws of Eq 12, 17, 19
//! and 20 all read `∂u/∂q̇ = −R X − M E + R J E` (the last two terms only with the null-space term;
//! Eq 20 takes its Cartesian part as `Jᵀ D J` directly, as its step does). Only the diagonal is
//! formed: one column of P per task direction, no N×N products.

use nalgebra::{RealField, SMatrix, SVector, Vector6};

use super::*;

impl<S: RealField + Copy, const N: usize> Controller<S, N> {
    /// The diagonal of `∂u/∂q̇` at `terms` (see the module docs), N·m·s/rad: negative where the
    /// law damps the joint.
    ///
    /// # Errors
    /// [`LawError::TaskSingular`] or [`LawError::InertiaNotPositiveDefinite`] as the law's step
    /// would give them at the same terms.
    pub fn velocity_gain_diagonal(&self, terms: &Terms<S, N>) -> Result<SVector<S, N>, LawError> {
        let mut pinv = WeightedPinv::zeroed();
        pinv.build(&self.law, terms, self.robustness.as_ref())?;
        let j = &terms.jacobian;
        let m = &terms.mass;
        let g = &self.gains;
        // R = M J_W⁺, column by column; Eq 20's step applies Jᵀ A⁻¹ directly (no M M⁻¹, which
        // differ when M is regularised).
        let gauss = matches!(self.law, Law::Gauss);
        let mut r = SMatrix::<S, N, 6>::zeros();
        for i in 0..6 {
            let e = Vector6::from_fn(|row, _| if row == i { S::one() } else { S::zero() });
            let column =
                if gauss { j.tr_mul(&pinv.a.solve_by_inverse(&pinv.a_inv, &e)) } else { m * pinv.apply(terms, &e) };
            r.set_column(i, &column);
        }
        let (omega, null_space, omega_joint) = match &self.law {
            Law::General { omega, null_space, omega_joint, .. } => (*omega, *null_space, *omega_joint),
            _ => (CartesianInertia::Passive, true, JointInertia::Passive),
        };
        // The Cartesian part's diagonal, diag(R X) (Eq 20: diag(Jᵀ D J)).
        let dj = g.damping * j;
        let x = match (&self.law, omega) {
            (Law::Gauss, _) => None,
            (_, CartesianInertia::Passive) => Some(terms.task.lambda_inv * dj),
            (_, CartesianInertia::Matrix(om)) => {
                Some(Cholesky::new(&om).map_err(|_| LawError::InertiaNotPositiveDefinite)?.solve_matrix(&dj))
            }
        };
        let cartesian = SVector::<S, N>::from_fn(|k, _| match &x {
            Some(x) => r.row(k).dot(&x.column(k).transpose()),
            None => j.column(k).dot(&dj.column(k)),
        });
        if !null_space {
            return Ok(-cartesian);
        }
        // The joint part's diagonal, diag(M E) − diag(R J E); Eq 20's step subtracts τ* itself
        // (M E = D_j there), the others multiply M⁻¹ τ* back by M.
        let e = match omega_joint {
            JointInertia::Passive => terms.mass_chol.solve_matrix(&g.joint_damping),
            JointInertia::Matrix(oj) => {
                Cholesky::new(&oj).map_err(|_| LawError::InertiaNotPositiveDefinite)?.solve_matrix(&g.joint_damping)
            }
        };
        let me_diag = if gauss {
            SVector::<S, N>::from_fn(|k, _| g.joint_damping[(k, k)])
        } else {
            SVector::<S, N>::from_fn(|k, _| m.row(k).dot(&e.column(k).transpose()))
        };
        let je = j * e;
        let joint = SVector::<S, N>::from_fn(|k, _| me_diag[k] - r.row(k).dot(&je.column(k).transpose()));
        Ok(-(cartesian + joint))
    }

    /// What a drive takes into its own loop: `d_j = fraction · max(0, −∂u_j/∂q̇_j)`, N·m·s/rad
    /// (`fraction` in 0..=1; a negative or non-finite fraction gives 0).
    ///
    /// # Errors
    /// As [`Controller::velocity_gain_diagonal`].
    pub fn local_damping(&self, terms: &Terms<S, N>, fraction: S) -> Result<SVector<S, N>, LawError> {
        let f = if fraction > S::zero() { fraction.min(S::one()) } else { S::zero() };
        Ok(self.velocity_gain_diagonal(terms)?.map(|gk| if -gk > S::zero() { -gk * f } else { S::zero() }))
    }
}
