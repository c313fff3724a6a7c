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
        self.factor_task_into(terms, &mut pinv)?;
        self.diagonal_with(terms, &pinv, self.null_line(terms, &pinv).as_ref(), &self.gains.shape())
    }

    /// Eq 20's [`NullLine`] at `terms`, where it has one (`None` for the other laws).
    #[inline(always)]
    pub(super) fn null_line(&self, terms: &Terms<S, N>, pinv: &WeightedPinv<S, N>) -> Option<NullLine<S, N>> {
        match self.law {
            Law::Gauss => gauss_null_line(terms, pinv),
            _ => None,
        }
    }

    /// [`Controller::velocity_gain_diagonal`] with `J W⁻¹ Jᵀ` already factored (one copy, shared
    /// by the step with the diagonal) and Eq 20's null line where it has one.
    #[inline(never)]
    fn diagonal_with(
        &self,
        terms: &Terms<S, N>,
        pinv: &WeightedPinv<S, N>,
        line: Option<&NullLine<S, N>>,
        shape: &GainShape,
    ) -> Result<SVector<S, N>, LawError> {
        if matches!(self.law, Law::Gauss) {
            return Ok(self.gauss_diagonal(terms, pinv, line, shape));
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
    /// `diag ∂u/∂q̇ = −diag(Jᵀ D J) − diag(N_Mᵀ D_j)` with `N_Mᵀ = I − Jᵀ A⁻¹ J M⁻¹`. Where J's null
    /// space is a line ([`gauss_null_line`]: seven joints, no damped least squares), `N_Mᵀ` is of rank
    /// one and its diagonal costs O(N²); elsewhere (another N, or near a singularity, where A is
    /// damped) [`gauss_joint_general`]. Diagonal gains, the usual case, skip the products with D
    /// and D_j.
    fn gauss_diagonal(
        &self,
        terms: &Terms<S, N>,
        pinv: &WeightedPinv<S, N>,
        line: Option<&NullLine<S, N>>,
        shape: &GainShape,
    ) -> SVector<S, N> {
        let j = &terms.jacobian;
        let (d, dj) = (&self.gains.damping, &self.gains.joint_damping);
        let cartesian = if shape.damping {
            SVector::<S, N>::from_fn(|k, _| (0..6).fold(S::zero(), |acc, i| acc + d[(i, i)] * j[(i, k)] * j[(i, k)]))
        } else {
            SVector::<S, N>::from_fn(|k, _| j.column(k).dot(&(d * j.column(k))))
        };
        let joint = match line {
            Some(line) => line.joint_diagonal(dj, shape.joint_damping),
            None => gauss_joint_general(terms, pinv, dj),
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
        self.factor_task_into(terms, &mut pinv)?;
        self.local_damping_with(terms, &pinv, self.null_line(terms, &pinv).as_ref(), &self.gains.shape(), fraction)
    }

    /// [`Controller::local_damping`] with `J W⁻¹ Jᵀ` already factored and Eq 20's null line.
    pub(super) fn local_damping_with(
        &self,
        terms: &Terms<S, N>,
        pinv: &WeightedPinv<S, N>,
        line: Option<&NullLine<S, N>>,
        shape: &GainShape,
        fraction: S,
    ) -> Result<SVector<S, N>, LawError> {
        let f = if fraction > S::zero() { fraction.min(S::one()) } else { S::zero() };
        Ok(self.diagonal_with(terms, pinv, line, shape)?.map(|gk| if -gk > S::zero() { -gk * f } else { S::zero() }))
    }
}

/// The null space of J when it is one line: `v` with `J v = 0`, `M v` and `vᵀ M v` (M as factored,
/// regularised where it is near singular). Then `N_Mᵀ = I − Jᵀ Λ J M⁻¹ = M v vᵀ / (vᵀ M v)`: Eq 20's
/// joint term needs no N×N products.
pub(super) struct NullLine<S: RealField + Copy, const N: usize> {
    v: [S; N],
    mv: [S; N],
    /// `1 / (vᵀ M v)`.
    inv_vmv: S,
}

impl<S: RealField + Copy, const N: usize> NullLine<S, N> {
    /// `N_Mᵀ τ = M v (vᵀ τ) / (vᵀ M v)` (Eq 20's `τ* − Jᵀ Λ J M⁻¹ τ*`).
    pub(super) fn project_transposed(&self, tau: &SVector<S, N>) -> SVector<S, N> {
        let vt = self.v.iter().zip(tau.iter()).fold(S::zero(), |acc, (&a, &b)| acc + a * b) * self.inv_vmv;
        SVector::<S, N>::from_fn(|k, _| self.mv[k] * vt)
    }

    /// `diag(N_Mᵀ D_j)`: `(M v)_k (vᵀ D_j)_k / (vᵀ M v)`; `diagonal`: D_j has no entry off its
    /// diagonal.
    fn joint_diagonal(&self, dj: &SMatrix<S, N, N>, diagonal: bool) -> SVector<S, N> {
        let inv = self.inv_vmv;
        SVector::<S, N>::from_fn(|k, _| {
            let vd = if diagonal {
                self.v[k] * dj[(k, k)]
            } else {
                (0..N).fold(S::zero(), |acc, i| acc + self.v[i] * dj[(i, k)])
            };
            self.mv[k] * vd * inv
        })
    }
}

/// [`NullLine`] from the terms' `X̃ = L̃⁻¹ Jᵀ` and the factor `L̃_A D_A L̃_Aᵀ` of
/// `A = Λ⁻¹ = X̃ᵀ D⁻¹ X̃`, when N = 7 and A is exact (no damped least squares: J has full rank and
/// its null space is a line).
///
/// With `v = L̃⁻ᵀ p`, `J v = X̃ᵀ p`: p is the line orthogonal to X̃'s six columns, and `M v = L̃ D p`,
/// `vᵀ M v = pᵀ D p`. p is a column of the D-weighted projector onto that line,
/// `P = I − D⁻¹ X̃ A⁻¹ X̃ᵀ = p pᵀ D / (pᵀ D p)`: with `Y = L̃_A⁻¹ X̃ᵀ` (6×N, computed by rows, one
/// entry per joint at once), `P_ki = δ_ki − (Yᵀ D_A⁻¹ Y)_ki / d_k`. P's diagonal sums to 1, so the
/// column of its largest diagonal entry (at least 1/N) is taken; `None` (the general path) when
/// rounding leaves it below `1/(2N)` or not finite.
#[inline(never)]
fn gauss_null_line<S: RealField + Copy, const N: usize>(
    terms: &Terms<S, N>,
    pinv: &WeightedPinv<S, N>,
) -> Option<NullLine<S, N>> {
    if N != 7 || pinv.damping != S::zero() {
        return None;
    }
    let m = &terms.mass_chol;
    let (inv_da, inv_dm) = (pinv.a.inverse_pivots(), m.inverse_pivots());
    let y = task_rows(terms, pinv);
    let mut q = [S::zero(); N];
    for (yr, &inv) in y.iter().zip(inv_da) {
        for (qk, &yrk) in q.iter_mut().zip(yr) {
            *qk += yrk * yrk * inv;
        }
    }
    let (mut best, mut best_p) = (0, S::zero());
    for (k, (&qk, &inv)) in q.iter().zip(inv_dm).enumerate() {
        let pkk = S::one() - qk * inv;
        if pkk > best_p {
            (best, best_p) = (k, pkk);
        }
    }
    let floor: S = nalgebra::convert(0.5 / N as f64);
    if !(best_p >= floor) || !best_p.is_finite() {
        return None;
    }
    let mut s = [S::zero(); N];
    for (yr, &inv) in y.iter().zip(inv_da) {
        let w = yr[best] * inv;
        for (sk, &yrk) in s.iter_mut().zip(yr) {
            *sk += w * yrk;
        }
    }
    let mut p: [S; N] = core::array::from_fn(|k| -s[k] * inv_dm[k]);
    p[best] = best_p;
    let dp: [S; N] = core::array::from_fn(|k| p[k] * m.pivots()[k]);
    let vmv = p.iter().zip(&dp).fold(S::zero(), |acc, (&x, &y)| acc + x * y);
    let mut v = p;
    m.unit_backward(&mut v);
    let mv = m.unit_mul(&dp);
    (vmv > S::zero() && vmv.is_finite()).then(|| NullLine { v, mv, inv_vmv: S::one() / vmv })
}

/// `Y = L̃_A⁻¹ X̃ᵀ` (6×N, by rows: one entry per joint at once) from the terms' `X̃ = L̃⁻¹ Jᵀ` and
/// the factor `L̃_A D_A L̃_Aᵀ` of `A = X̃ᵀ D⁻¹ X̃` (damped or not): `Y D⁻¹ Yᵀ = D_A`. One copy for
/// both of Eq 20's paths (flash).
#[inline(never)]
fn task_rows<S: RealField + Copy, const N: usize>(terms: &Terms<S, N>, pinv: &WeightedPinv<S, N>) -> [[S; N]; 6] {
    let x = &terms.unit_solved_jt;
    let mut y: [[S; N]; 6] = core::array::from_fn(|r| core::array::from_fn(|k| x[k][r]));
    pinv.a.unit_forward_rows(&mut y);
    y
}

/// `diag(N_Mᵀ D_j)` of Eq 20 for any N and a damped A: with `J = X̃ᵀ L̃ᵀ` and
/// `J M⁻¹ = X̃ᵀ D⁻¹ L̃⁻¹`, `Jᵀ A⁻¹ J M⁻¹ = Tᵀ D_A⁻¹ W` for `T = Y L̃ᵀ` and `W = Y D⁻¹ L̃⁻¹`
/// ([`task_rows`]' Y), so `(N_Mᵀ D_j)_kk = (D_j)_kk − Σ_r T_rk (W_r D_j)_k / d_A,r`: a product and
/// a substitution with M's unit factor per row of Y, no N×N matrix. Out of line, and the same
/// code for a diagonal D_j: it runs only near a singularity (flash, `docs/runtime.md`).
#[inline(never)]
fn gauss_joint_general<S: RealField + Copy, const N: usize>(
    terms: &Terms<S, N>,
    pinv: &WeightedPinv<S, N>,
    dj: &SMatrix<S, N, N>,
) -> SVector<S, N> {
    let m = &terms.mass_chol;
    let (inv_da, inv_dm) = (pinv.a.inverse_pivots(), m.inverse_pivots());
    let mut out = SVector::<S, N>::from_fn(|k, _| dj[(k, k)]);
    for (yr, &inv) in task_rows(terms, pinv).iter().zip(inv_da) {
        let t = m.unit_mul(yr);
        let mut w: [S; N] = core::array::from_fn(|k| yr[k] * inv_dm[k]);
        m.unit_backward(&mut w);
        for (k, o) in out.iter_mut().enumerate() {
            let wd = (0..N).fold(S::zero(), |acc, i| acc + w[i] * dj[(i, k)]);
            *o -= t[k] * wd * inv;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Data;
    use crate::model::Model;

    /// States of the default arm, J4 away from the straight elbow, and the law's terms there.
    fn states() -> impl Iterator<Item = (SVector<f64, 7>, SVector<f64, 7>)> {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        (0..400).map(move |_| {
            let q = SVector::<f64, 7>::from_fn(|i, _| if i == 3 { 1.2 + 0.3 * next() } else { 2.5 * next() });
            (q, SVector::<f64, 7>::from_fn(|_, _| next()))
        })
    }

    fn gains_with_full_dj() -> Gains<f64, 7> {
        let mut g = Gains::paper_sim2();
        g.joint_damping[(1, 4)] = 0.3;
        g.joint_damping[(4, 1)] = 0.3;
        g
    }

    #[test]
    fn the_null_line_and_the_general_path_give_the_same_diagonal_and_step() {
        let model = Model::<f64, 7>::r2();
        let mut data = Data::default();
        let (mut lines, mut worst_d, mut worst_u) = (0, 0.0f64, 0.0f64);
        for gains in [Gains::paper_sim2(), gains_with_full_dj()] {
            let ctl = Controller::new(model, Law::Gauss, gains);
            let reference = Reference::hold(&model, &mut data, &SVector::from_element(0.3));
            for (q, qd) in states() {
                let terms = Terms::compute(&model, &mut data, &q, &qd, ctl.robustness.as_ref()).unwrap();
                let mut pinv = WeightedPinv::zeroed();
                ctl.factor_task_into(&terms, &mut pinv).unwrap();
                let Some(line) = ctl.null_line(&terms, &pinv) else {
                    assert!(pinv.damping > 0.0, "no line away from a singularity at {q:?}");
                    continue;
                };
                lines += 1;
                // The line's v is in J's null space.
                let v = SVector::<f64, 7>::from_column_slice(&line.v);
                assert!((terms.jacobian * v).norm() <= 1e-12 * v.norm());
                let shape = ctl.gains.shape();
                let fast = ctl.gauss_diagonal(&terms, &pinv, Some(&line), &shape);
                let general = ctl.gauss_diagonal(&terms, &pinv, None, &shape);
                let scale = general.amax().max(1.0);
                worst_d = worst_d.max((fast - general).amax() / scale);
                forward_kinematics(&model, &mut data, &q);
                let x_err = pose_error(&data.tip_m, &data.tip_rotation, &reference.position_m, &reference.rotation);
                let m = Measured::state(q, qd);
                let forces = ctl.impedance_forces(&terms, &m, &reference, &x_err, &shape);
                let on_line = gauss_on_line(&terms, &reference, &pinv, &line, &forces);
                let (u, _) = ctl.command_with(&terms, &m, &reference, &forces, &pinv).unwrap();
                worst_u = worst_u.max((on_line - u).amax() / u.amax().max(1.0));
            }
        }
        assert!(lines > 700, "the line was found at {lines} of 800 states");
        assert!(worst_d < 1e-10, "diagonal: largest relative difference {worst_d:e}");
        assert!(worst_u < 1e-10, "step: largest relative difference {worst_u:e}");
    }

    #[test]
    fn diagonal_damping_gains_take_the_entry_by_entry_products_with_the_dense_numbers() {
        let model = Model::<f64, 7>::r2();
        let mut data = Data::default();
        let dense = GainShape { damping: false, joint_damping: false };
        let mut full_dj = gains_with_full_dj();
        full_dj.stiffness[(0, 1)] = 3.0;
        full_dj.stiffness[(1, 0)] = 3.0;
        for (gains, want) in [
            (Gains::paper_sim2(), GainShape { damping: true, joint_damping: true }),
            (full_dj, GainShape { damping: true, joint_damping: false }),
        ] {
            let ctl = Controller::new(model, Law::Gauss, gains);
            let shape = ctl.gains.shape();
            assert_eq!(shape, want);
            let reference = Reference::hold(&model, &mut data, &SVector::from_element(0.3));
            for (q, qd) in states().take(100) {
                let terms = Terms::compute(&model, &mut data, &q, &qd, ctl.robustness.as_ref()).unwrap();
                let x_err = pose_error(&data.tip_m, &data.tip_rotation, &reference.position_m, &reference.rotation);
                let m = Measured::state(q, qd);
                // The zeros off the diagonal add nothing: the same forces to the last bit.
                let forces = ctl.impedance_forces(&terms, &m, &reference, &x_err, &shape);
                assert_eq!(forces, ctl.impedance_forces(&terms, &m, &reference, &x_err, &dense));
                let mut pinv = WeightedPinv::zeroed();
                ctl.factor_task_into(&terms, &mut pinv).unwrap();
                let line = ctl.null_line(&terms, &pinv);
                let fast = ctl.gauss_diagonal(&terms, &pinv, line.as_ref(), &shape);
                let general = ctl.gauss_diagonal(&terms, &pinv, line.as_ref(), &dense);
                assert!((fast - general).amax() <= 1e-13 * general.amax(), "{fast} {general}");
            }
        }
    }

    #[test]
    fn near_a_singularity_the_diagonal_takes_the_general_path() {
        // The straight arm (J4 = 0) is singular: the damped least squares is active, A is not
        // Λ⁻¹ and N_Mᵀ is not of rank one; no line, and the step with the diagonal still runs.
        let model = Model::<f64, 7>::r2();
        let mut data = Data::default();
        let ctl = Controller::new(model, Law::Gauss, Gains::paper_sim2());
        let q = SVector::<f64, 7>::from_column_slice(&[0.1, 0.2, 0.0, 0.0, 0.3, 0.2, 0.1]);
        let terms = Terms::compute(&model, &mut data, &q, &SVector::zeros(), ctl.robustness.as_ref()).unwrap();
        let mut pinv = WeightedPinv::zeroed();
        ctl.factor_task_into(&terms, &mut pinv).unwrap();
        assert!(pinv.damping > 0.0);
        assert!(ctl.null_line(&terms, &pinv).is_none());
        let reference = Reference::hold(&model, &mut data, &q);
        let (c, d) = ctl
            .step_damped_in(
                &mut data,
                &mut Terms::zeroed(),
                &Measured::state(q, SVector::zeros()),
                &reference,
                Some(1.0),
            )
            .unwrap();
        assert!(c.damping > 0.0 && d.is_some_and(|d| d.iter().all(|x| x.is_finite() && *x >= 0.0)));
    }
}
