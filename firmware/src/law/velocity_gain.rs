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
//! Eq 20 has its own form from the Gram matrices its factors give, see `gauss_diagonal`). Only the
//! diagonal is used.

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
        self.diagonal_with(terms, &pinv)
    }

    /// [`Controller::velocity_gain_diagonal`] with `J W⁻¹ Jᵀ` already factored (one copy, shared
    /// by the step with the diagonal).
    #[inline(never)]
    fn diagonal_with(&self, terms: &Terms<S, N>, pinv: &WeightedPinv<S, N>) -> Result<SVector<S, N>, LawError> {
        if matches!(self.law, Law::Gauss) {
            return Ok(self.gauss_diagonal(terms, pinv));
        }
        let (omega, null_space, omega_joint) = match &self.law {
            Law::General { omega, null_space, omega_joint, .. } => (*omega, *null_space, *omega_joint),
            _ => (CartesianInertia::Passive, true, JointInertia::Passive),
        };
        let om = match omega {
            CartesianInertia::Passive => None,
            CartesianInertia::Matrix(om) => Some(Cholesky::new(&om).map_err(|_| LawError::InertiaNotPositiveDefinite)?),
        };
        let oj = match (null_space, omega_joint) {
            (true, JointInertia::Matrix(oj)) => {
                Some(Cholesky::new(&oj).map_err(|_| LawError::InertiaNotPositiveDefinite)?)
            }
            _ => None,
        };
        // ∂u/∂q̇ = −M (P (X − J E) + E), so diagonal entry k is −M_k · (P (x_k − J e_k) + e_k)
        // with x_k, e_k the columns k of X and E: one J_W⁺ product per joint.
        let mut out = SVector::<S, N>::zeros();
        for (k, o) in out.iter_mut().enumerate() {
            *o = -self.generic_column(terms, pinv, k, om.as_ref(), null_space, oj.as_ref());
        }
        Ok(out)
    }

    /// `M_k · (P (x_k − J e_k) + e_k)` of [`Controller::diagonal_with`] for joint `k`, out of line
    /// (one copy for every joint keeps the controller inside its flash budget, `docs/runtime.md`).
    #[inline(never)]
    fn generic_column(
        &self,
        terms: &Terms<S, N>,
        pinv: &WeightedPinv<S, N>,
        k: usize,
        om: Option<&Cholesky<S, 6>>,
        null_space: bool,
        oj: Option<&Cholesky<S, N>>,
    ) -> S {
        let j = &terms.jacobian;
        let g = &self.gains;
        let jk: Vector6<S> = j.column(k).into_owned();
        let djk = mul_vec(&g.damping, &jk);
        let xk = match om {
            None => mul_vec(&terms.task.lambda_inv, &djk),
            Some(c) => c.solve(&djk),
        };
        let (ek, rhs) = if null_space {
            // E = Ω_j⁻¹ D_j (M⁻¹ through M's regularised factor where M is near singular, as in
            // the step).
            let bk: SVector<S, N> = g.joint_damping.column(k).into_owned();
            let ek = match oj {
                None => terms.mass_chol.solve(&bk),
                Some(c) => c.solve(&bk),
            };
            (ek, xk - mul_vec(j, &ek))
        } else {
            (SVector::<S, N>::zeros(), xk)
        };
        let v = pinv.apply(terms, &rhs) + ek;
        terms.mass.column(k).dot(&v)
    }

    /// Eq 20, whose step is `u = Jᵀ [A⁻¹ (ẍ* − J̇q̇ + J M⁻¹ τ*) − f*] − τ*`:
    /// `diag ∂u/∂q̇ = −diag(Jᵀ D J) − diag(D_j) + diag(B M⁻¹ D_j)` with `B = Jᵀ A⁻¹ J`, both Gram
    /// matrices from the factors the step has (no square roots, no columns of J_W⁺); diagonal
    /// gains, the usual case, skip the products with D and D_j.
    fn gauss_diagonal(&self, terms: &Terms<S, N>, pinv: &WeightedPinv<S, N>) -> SVector<S, N> {
        let j = &terms.jacobian;
        let (d, dj) = (&self.gains.damping, &self.gains.joint_damping);
        let cartesian = if off_diagonal_zero(d) {
            SVector::<S, N>::from_fn(|k, _| (0..6).fold(S::zero(), |acc, i| acc + d[(i, i)] * j[(i, k)] * j[(i, k)]))
        } else {
            SVector::<S, N>::from_fn(|k, _| j.column(k).dot(&(d * j.column(k))))
        };
        let mut b = SMatrix::<S, N, N>::zeros();
        pinv.a.inverse_gram(&j.transpose(), &mut b);
        let mut minv = SMatrix::<S, N, N>::zeros();
        terms.mass_chol.inverse_gram(&SMatrix::<S, N, N>::identity(), &mut minv);
        let joint = if off_diagonal_zero(dj) {
            SVector::<S, N>::from_fn(|k, _| dj[(k, k)] * (S::one() - b.row(k).dot(&minv.column(k).transpose())))
        } else {
            let e = minv * dj;
            SVector::<S, N>::from_fn(|k, _| dj[(k, k)] - b.row(k).dot(&e.column(k).transpose()))
        };
        -(cartesian + joint)
    }

    /// What a drive takes into its own loop: `d_j = fraction · max(0, −∂u_j/∂q̇_j)`, N·m·s/rad
    /// (`fraction` in 0..=1; a negative or non-finite fraction gives 0).
    ///
    /// # Errors
    /// As [`Controller::velocity_gain_diagonal`].
    pub fn local_damping(&self, terms: &Terms<S, N>, fraction: S) -> Result<SVector<S, N>, LawError> {
        let mut pinv = WeightedPinv::zeroed();
        pinv.build(&self.law, terms, self.robustness.as_ref())?;
        self.local_damping_with(terms, &pinv, fraction)
    }

    /// [`Controller::local_damping`] with `J W⁻¹ Jᵀ` already factored.
    pub(super) fn local_damping_with(
        &self,
        terms: &Terms<S, N>,
        pinv: &WeightedPinv<S, N>,
        fraction: S,
    ) -> Result<SVector<S, N>, LawError> {
        let f = if fraction > S::zero() { fraction.min(S::one()) } else { S::zero() };
        Ok(self.diagonal_with(terms, pinv)?.map(|gk| if -gk > S::zero() { -gk * f } else { S::zero() }))
    }
}

/// Every entry off the diagonal is exactly zero.
fn off_diagonal_zero<S: RealField + Copy, const D: usize>(m: &SMatrix<S, D, D>) -> bool {
    (0..D).all(|r| (0..D).all(|c| r == c || m[(r, c)] == S::zero()))
}
