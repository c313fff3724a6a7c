//! Rigid-body dynamics of the serial chain, in world-aligned axes.
//!
//! * [`rnea`]: recursive Newton–Euler, `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`. Forward pass
//!   `ωᵢ = ωᵢ₋₁ + zᵢ q̇ᵢ`, `αᵢ = αᵢ₋₁ + zᵢ q̈ᵢ + ωᵢ₋₁ × zᵢ q̇ᵢ`, joint-origin acceleration
//!   `aᵢ = aᵢ₋₁ + αᵢ₋₁ × dᵢ + ωᵢ₋₁ × (ωᵢ₋₁ × dᵢ)` (base: `−g`), COM acceleration
//!   `a_cᵢ = aᵢ + αᵢ × rᵢ + ωᵢ × (ωᵢ × rᵢ)`; body force `Fᵢ = mᵢ a_cᵢ`, moment
//!   `Nᵢ = Iᵢ αᵢ + ωᵢ × Iᵢ ωᵢ`. Backward pass: `fᵢ = Fᵢ + fᵢ₊₁`,
//!   `nᵢ = Nᵢ + rᵢ × Fᵢ + nᵢ₊₁ + dᵢ₊₁ × fᵢ₊₁`, `τᵢ = zᵢ · nᵢ`.
//! * [`crba`]: composite-rigid-body algorithm for the full symmetric `M(q)`: for the subtree of
//!   joint `j` with mass `m`, COM `c` and inertia `I_c`, a unit acceleration of joint `j` needs the
//!   force `F = m zⱼ × (c − pⱼ)` and moment about `pᵢ`, `n = I_c zⱼ + (c − pᵢ) × F`; `Mᵢⱼ = zᵢ · n`
//!   for `i ≤ j`.
//! * [`nonlinear_effects`] (`C q̇ + g` in one pass), [`friction`], [`forward_dynamics`] (Cholesky
//!   solve of M) and the task-space inertia [`TaskInertia`] (`Λ⁻¹ = J M⁻¹ Jᵀ`, `Λ`).

// Every index below is a loop counter `0..N` into a `[T; N]` array or an `N`-vector of the same N:
// in range by construction, never derived from bus data.
#![allow(clippy::indexing_slicing)]

use nalgebra::{Matrix3, RealField, SMatrix, SVector, Vector3};

use crate::kinematics::{forward_kinematics, Data};
use crate::linalg::{Cholesky, NotPositiveDefinite};
use crate::model::Model;

/// `τ = M q̈ + C q̇ + g` for gravity `gravity_m_s2` (after [`forward_kinematics`] at `q`).
pub fn rnea<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &Data<S, N>,
    qd: &SVector<S, N>,
    qdd: &SVector<S, N>,
    gravity_m_s2: &Vector3<S>,
) -> SVector<S, N> {
    let mut force = [Vector3::zeros(); N];
    let mut moment = [Vector3::zeros(); N];
    let mut w = Vector3::zeros();
    let mut alpha = Vector3::zeros();
    let mut a = -gravity_m_s2;
    let mut p_prev = Vector3::zeros();
    for i in 0..N {
        let d = data.origin_m[i] - p_prev;
        a += alpha.cross(&d) + w.cross(&w.cross(&d));
        let z = data.axis[i];
        alpha += z * qdd[i] + w.cross(&(z * qd[i]));
        w += z * qd[i];
        p_prev = data.origin_m[i];
        if !model.joints[i].body.has_inertia() {
            continue;
        }
        let r = data.com_m[i] - data.origin_m[i];
        let ac = a + alpha.cross(&r) + w.cross(&w.cross(&r));
        let m = model.joints[i].body.mass_kg;
        let inertia = data.inertia_kgm2[i];
        force[i] = ac * m;
        moment[i] = inertia * alpha + w.cross(&(inertia * w)) + r.cross(&force[i]);
    }
    let mut tau = SVector::<S, N>::zeros();
    let mut f_next = Vector3::zeros();
    let mut n_next = Vector3::zeros();
    for i in (0..N).rev() {
        let d_next = if i + 1 < N { data.origin_m[i + 1] - data.origin_m[i] } else { Vector3::zeros() };
        let f = force[i] + f_next;
        let n = moment[i] + n_next + d_next.cross(&f_next);
        tau[i] = data.axis[i].dot(&n);
        f_next = f;
        n_next = n;
    }
    tau
}

/// Coriolis and centrifugal torques `C(q, q̇) q̇` (after [`forward_kinematics`]).
pub fn coriolis<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &Data<S, N>,
    qd: &SVector<S, N>,
) -> SVector<S, N> {
    rnea(model, data, qd, &SVector::zeros(), &Vector3::zeros())
}

/// Gravity torques `g(q)` for the model's gravity (after [`forward_kinematics`]).
pub fn gravity<S: RealField + Copy, const N: usize>(model: &Model<S, N>, data: &Data<S, N>) -> SVector<S, N> {
    rnea(model, data, &SVector::zeros(), &SVector::zeros(), &model.gravity_m_s2)
}

/// `m (|c|² I − c cᵀ)`: the inertia of a point mass m at c about the origin.
fn parallel_axis<S: RealField + Copy>(c: &Vector3<S>, m: S) -> Matrix3<S> {
    let mut out = c * c.transpose() * (-m);
    let d = c.norm_squared() * m;
    out.m11 += d;
    out.m22 += d;
    out.m33 += d;
    out
}

/// Mass matrix by CRBA (after [`forward_kinematics`]).
pub fn crba<S: RealField + Copy, const N: usize>(model: &Model<S, N>, data: &Data<S, N>) -> SMatrix<S, N, N> {
    let mut m_mat = SMatrix::<S, N, N>::zeros();
    // Composite of the subtree from joint j to the tip: mass, first moment, inertia about the origin.
    let mut mass = S::zero();
    let mut first = Vector3::zeros();
    let mut inertia_o = Matrix3::zeros();
    for j in (0..N).rev() {
        if model.joints[j].body.has_inertia() {
            let b = &model.joints[j].body;
            let c = data.com_m[j];
            mass += b.mass_kg;
            first += c * b.mass_kg;
            // Parallel axis about the world origin: I_o = I_c − m [c]ₓ² = I_c + m (|c|² I − c cᵀ).
            inertia_o += data.inertia_kgm2[j] + parallel_axis(&c, b.mass_kg);
        }
        if mass <= S::zero() {
            continue;
        }
        let zj = data.axis[j];
        let pj = data.origin_m[j];
        let com = first / mass;
        let inertia_c = inertia_o - parallel_axis(&com, mass);
        let force = zj.cross(&(com - pj)) * mass;
        // Moment about the COM of the subtree; about pᵢ it gains (c − pᵢ) × F.
        let n_c = inertia_c * zj + com.cross(&force);
        for i in 0..=j {
            let n = n_c - data.origin_m[i].cross(&force);
            let v = data.axis[i].dot(&n);
            m_mat[(i, j)] = v;
            m_mat[(j, i)] = v;
        }
    }
    m_mat
}

/// Convenience: forward kinematics then `(M, C q̇, g)`.
pub fn all_terms<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &mut Data<S, N>,
    q: &SVector<S, N>,
    qd: &SVector<S, N>,
) -> (SMatrix<S, N, N>, SVector<S, N>, SVector<S, N>) {
    forward_kinematics(model, data, q);
    (crba(model, data), coriolis(model, data, qd), gravity(model, data))
}

/// `η₀ = C(q, q̇) q̇ + g(q)` in one RNEA pass (after [`forward_kinematics`]); friction not included.
pub fn nonlinear_effects<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &Data<S, N>,
    qd: &SVector<S, N>,
) -> SVector<S, N> {
    rnea(model, data, qd, &SVector::zeros(), &model.gravity_m_s2)
}

/// Joint friction torques of the model's [`Friction`](crate::model::Friction) at speed `qd`.
pub fn friction<S: RealField + Copy, const N: usize>(model: &Model<S, N>, qd: &SVector<S, N>) -> SVector<S, N> {
    SVector::<S, N>::from_fn(|i, _| model.joints[i].friction.torque_nm(qd[i]))
}

/// Forward dynamics `q̈ = M⁻¹ (τ_a + τ_ext − C q̇ − g − τ_f)` by a Cholesky solve of M
/// (after [`forward_kinematics`] at `q`). `tau_nm` is the sum of actuator and external joint torques.
///
/// Fails, rather than returning NaN, when M is not positive definite (e.g. the co-located shoulder
/// at J2 = 0).
pub fn forward_dynamics<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &Data<S, N>,
    qd: &SVector<S, N>,
    tau_nm: &SVector<S, N>,
) -> Result<SVector<S, N>, NotPositiveDefinite> {
    let chol = Cholesky::new(&crba(model, data))?;
    Ok(chol.solve(&(tau_nm - nonlinear_effects(model, data, qd) - friction(model, qd))))
}

/// The operational-space quantities at the tool point: `Λ⁻¹ = J M⁻¹ Jᵀ` and, when it is
/// invertible, the passive Cartesian inertia `Λ = (J M⁻¹ Jᵀ)⁻¹` (Eq 14).
///
/// With `M = L Lᵀ` and `Y = L⁻¹ Jᵀ`: `Λ⁻¹ = Yᵀ Y` (symmetric positive semi-definite by
/// construction) and `M⁻¹ Jᵀ b = L⁻ᵀ (Y b)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskInertia<S: RealField + Copy, const N: usize> {
    /// `Y = L⁻¹ Jᵀ`, N×6.
    pub l_inv_jt: SMatrix<S, N, 6>,
    /// `Λ⁻¹ = J M⁻¹ Jᵀ`, 6×6 (always defined when M is).
    pub lambda_inv: SMatrix<S, 6, 6>,
}

impl<S: RealField + Copy, const N: usize> TaskInertia<S, N> {
    /// From a factored M and the Jacobian.
    pub fn new(m_chol: &Cholesky<S, N>, jac: &SMatrix<S, 6, N>) -> Self {
        let l_inv_jt = m_chol.forward_solve_matrix(&jac.transpose());
        let lambda_inv = l_inv_jt.tr_mul(&l_inv_jt);
        Self { l_inv_jt, lambda_inv }
    }

    /// `M⁻¹ Jᵀ b` (`m_chol` the factor this was made from).
    pub fn minv_jt_mul(&self, m_chol: &Cholesky<S, N>, b: &nalgebra::Vector6<S>) -> SVector<S, N> {
        m_chol.back_solve(&(self.l_inv_jt * b))
    }

    /// `Λ`, or an error when J has lost rank (Λ⁻¹ singular).
    pub fn lambda(&self) -> Result<SMatrix<S, 6, 6>, NotPositiveDefinite> {
        Ok(Cholesky::new(&self.lambda_inv)?.inverse())
    }
}
