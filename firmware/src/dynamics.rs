//! Rigid-body dynamics of the serial chain, in world-aligned axes.
//!
//! * [`rnea`]: recursive Newton–Euler, `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`. Forward pass
//!   `ωᵢ = ωᵢ₋₁ + zᵢ q̇ᵢ`, `αᵢ = αᵢ₋₁ + zᵢ q̈ᵢ + ωᵢ₋₁ × zᵢ q̇ᵢ`, joint-origin acceleration
//!   `aᵢ = aᵢ₋₁ + αᵢ₋₁ × dᵢ + ωᵢ₋₁ × (ωᵢ₋₁ × dᵢ)` (base: 0), COM acceleration
//!   `a_cᵢ = aᵢ + αᵢ × rᵢ + ωᵢ × (ωᵢ × rᵢ)`; body force `Fᵢ = mᵢ (a_cᵢ − g)` (gravity enters here,
//!   not at the base, so the same forward pass also gives J̇q̇:
//!   [`nonlinear_effects_and_jdot_qd`]), moment `Nᵢ = Iᵢ αᵢ + ωᵢ × Iᵢ ωᵢ`. Backward pass: `fᵢ = Fᵢ + fᵢ₊₁`,
//!   `nᵢ = Nᵢ + rᵢ × Fᵢ + nᵢ₊₁ + dᵢ₊₁ × fᵢ₊₁`, `τᵢ = zᵢ · nᵢ`.
//! * [`crba`]: composite-rigid-body algorithm for the full symmetric `M(q)`, with the composite of
//!   the subtree of joint `j` kept about the world origin (mass `m`, first moment `h = m c`,
//!   inertia `I_o`): joint `j`'s unit twist `sⱼ = (zⱼ, vⱼ = pⱼ × zⱼ)` needs the momentum
//!   `F = m vⱼ + zⱼ × h`, `n_o = I_o zⱼ + h × vⱼ`, and `Mᵢⱼ = zᵢ · n_o + vᵢ · F` for `i ≤ j`.
//! * [`nonlinear_effects`] (`C q̇ + g` in one pass), [`friction`], [`forward_dynamics`] (Cholesky
//!   solve of M) and the task-space inertia [`TaskInertia`] (`Λ⁻¹ = J M⁻¹ Jᵀ`, `Λ`).

// Every index below is a loop counter `0..N` into a `[T; N]` array or an `N`-vector of the same N:
// in range by construction, never derived from bus data.
#![allow(clippy::indexing_slicing)]

use nalgebra::{RealField, SMatrix, SVector, Vector3, Vector6};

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
    newton_euler(model, data, qd, Some(qdd), gravity_m_s2).0
}

/// The RNEA of [`rnea`] (`qdd = None`: q̈ = 0) and, from the same forward pass, the classical
/// acceleration of the tool point with the angular acceleration (J̇q̇ + J q̈, without gravity: the
/// recursion carries the motion alone and gravity enters each body's force as `−m g`).
fn newton_euler<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &Data<S, N>,
    qd: &SVector<S, N>,
    qdd: Option<&SVector<S, N>>,
    gravity_m_s2: &Vector3<S>,
) -> (SVector<S, N>, Vector6<S>) {
    let mut force = [Vector3::zeros(); N];
    let mut moment = [Vector3::zeros(); N];
    // The offset of each joint's origin from the one before and whether it is non-zero, kept for
    // the backward pass (which would otherwise form and test them again).
    let mut offset = [Vector3::zeros(); N];
    let mut moved = [false; N];
    let mut w = Vector3::zeros();
    let mut alpha = Vector3::zeros();
    let mut a = Vector3::zeros();
    let mut p_prev = Vector3::zeros();
    let zero = Vector3::zeros();
    unrolled_for!(i in 0..N => {
        let d = data.origin_m[i] - p_prev;
        // Joints often share an origin (a spherical shoulder or wrist): nothing to carry then.
        moved[i] = d != zero;
        offset[i] = d;
        if moved[i] {
            a += alpha.cross(&d) + w.cross(&w.cross(&d));
        }
        let z = data.axis[i];
        let wz = z * qd[i];
        alpha += w.cross(&wz);
        if let Some(qdd) = qdd {
            alpha += z * qdd[i];
        }
        w += wz;
        p_prev = data.origin_m[i];
        if data.has_inertia[i] {
            let r = data.com_m[i] - data.origin_m[i];
            let ac = a - gravity_m_s2 + alpha.cross(&r) + w.cross(&w.cross(&r));
            let m = model.joints[i].body.mass_kg;
            let inertia = data.inertia_kgm2[i];
            force[i] = ac * m;
            moment[i] = inertia * alpha + w.cross(&(inertia * w)) + r.cross(&force[i]);
        }
    });
    let d = data.tip_m - p_prev;
    let tip = a + alpha.cross(&d) + w.cross(&w.cross(&d));
    let mut tau = SVector::<S, N>::zeros();
    let mut f = Vector3::zeros();
    let mut n = Vector3::zeros();
    unrolled_for!(i in (0..N).rev() => {
        // f_i = F_i + f_{i+1}, n_i = (N_i + n_{i+1}) + d_{i+1} × f_{i+1} (in that order); a body
        // without inertia adds nothing.
        let carried = i + 1 < N && moved[i + 1];
        if data.has_inertia[i] {
            n += moment[i];
            if carried {
                n += offset[i + 1].cross(&f);
            }
            f += force[i];
        } else if carried {
            n += offset[i + 1].cross(&f);
        }
        tau[i] = data.axis[i].dot(&n);
    });
    (tau, Vector6::new(tip.x, tip.y, tip.z, alpha.x, alpha.y, alpha.z))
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

/// Mass matrix by CRBA (after [`forward_kinematics`]).
///
/// The composite of the subtree from joint j to the tip is kept about the world origin: mass m,
/// first moment h = m c, rotational inertia I_o = Σ (I_c + m (|c|² I − c cᵀ)). Joint j's unit
/// rate is the twist s_j = (z_j, v_j) with v_j = p_j × z_j the velocity of the point at the world
/// origin; the subtree's momentum under it is `F = m v_j + z_j × h`, `n_o = I_o z_j + h × v_j`, and
/// `M_ij = s_i · (n_o, F) = z_i · n_o + v_i · F` for i ≤ j (the moment about p_i, dotted with z_i).
pub fn crba<S: RealField + Copy, const N: usize>(model: &Model<S, N>, data: &Data<S, N>) -> SMatrix<S, N, N> {
    let mut m = SMatrix::zeros();
    crba_in(model, data, &mut m);
    m
}

/// [`crba`] into `m` (every entry written; nothing of its old value is read).
pub fn crba_in<S: RealField + Copy, const N: usize>(model: &Model<S, N>, data: &Data<S, N>, m: &mut SMatrix<S, N, N>) {
    // The joints' twists: angular part z_i, linear part v_i = p_i × z_i.
    let v: [Vector3<S>; N] = core::array::from_fn(|i| data.origin_m[i].cross(&data.axis[i]));
    let mut mass = S::zero();
    let mut first = Vector3::zeros();
    // Lower triangle of I_o: xx, yy, zz, xy, xz, yz.
    let (mut ixx, mut iyy, mut izz, mut ixy, mut ixz, mut iyz) =
        (S::zero(), S::zero(), S::zero(), S::zero(), S::zero(), S::zero());
    unrolled_for!(j in (0..N).rev() => {
        let b = &model.joints[j].body;
        if data.has_inertia[j] {
            let (c, mb, ic) = (data.com_m[j], b.mass_kg, &data.inertia_kgm2[j]);
            let mc = c * mb;
            mass += mb;
            first += mc;
            // I_c + m (|c|² I − c cᵀ).
            ixx += ic.m11 + mc.y * c.y + mc.z * c.z;
            iyy += ic.m22 + mc.x * c.x + mc.z * c.z;
            izz += ic.m33 + mc.x * c.x + mc.y * c.y;
            ixy += ic.m21 - mc.x * c.y;
            ixz += ic.m31 - mc.x * c.z;
            iyz += ic.m32 - mc.y * c.z;
        }
        // Nothing from the tip to here has mass: column j is zero.
        if !(mass > S::zero()) {
            for i in 0..=j {
                m[(i, j)] = S::zero();
                m[(j, i)] = S::zero();
            }
        } else {
            let (z, vj) = (data.axis[j], v[j]);
            let force = vj * mass + z.cross(&first);
            let moment = Vector3::new(
                ixx * z.x + ixy * z.y + ixz * z.z,
                ixy * z.x + iyy * z.y + iyz * z.z,
                ixz * z.x + iyz * z.y + izz * z.z,
            ) + first.cross(&vj);
            for (i, (zi, vi)) in data.axis.iter().zip(v.iter()).enumerate().take(j + 1) {
                let mij = zi.dot(&moment) + vi.dot(&force);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
            }
        }
    });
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
    newton_euler(model, data, qd, None, &model.gravity_m_s2).0
}

/// `(C q̇ + g, J̇ q̇)` from one Newton–Euler pass (after [`forward_kinematics`]): the same values as
/// [`nonlinear_effects`] and [`jdot_qd`](crate::kinematics::jdot_qd), for the cost of the first.
pub fn nonlinear_effects_and_jdot_qd<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &Data<S, N>,
    qd: &SVector<S, N>,
) -> (SVector<S, N>, Vector6<S>) {
    newton_euler(model, data, qd, None, &model.gravity_m_s2)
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
    forward_dynamics_in(model, data, &mut Cholesky::zeroed(), qd, tau_nm)
}

/// [`forward_dynamics`] with the caller's factor of M as workspace (filled in place, left holding
/// this state's factor): a simulator calling it four times per RK4 step neither clears nor
/// copies it.
pub fn forward_dynamics_in<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &Data<S, N>,
    chol: &mut Cholesky<S, N>,
    qd: &SVector<S, N>,
    tau_nm: &SVector<S, N>,
) -> Result<SVector<S, N>, NotPositiveDefinite> {
    let mut m = SMatrix::zeros();
    crba_in(model, data, &mut m);
    chol.factor(&m, crate::linalg::default_tolerance())?;
    Ok(chol.solve(&(tau_nm - nonlinear_effects(model, data, qd) - friction(model, qd))))
}

/// The operational-space quantities at the tool point: `Λ⁻¹ = J M⁻¹ Jᵀ` and, when it is
/// invertible, the passive Cartesian inertia `Λ = (J M⁻¹ Jᵀ)⁻¹` (Eq 14).
///
/// With `M = L̃ D L̃ᵀ` (L̃ unit lower triangular) and `X̃ = L̃⁻¹ Jᵀ`: `Λ⁻¹ = X̃ᵀ D⁻¹ X̃`, symmetric
/// positive semi-definite by construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskInertia<S: RealField + Copy> {
    /// `Λ⁻¹ = J M⁻¹ Jᵀ`, 6×6 (always defined when M is).
    pub lambda_inv: SMatrix<S, 6, 6>,
}

impl<S: RealField + Copy> TaskInertia<S> {
    /// All zeros: a place for [`TaskInertia::update`] to fill.
    pub fn zeroed() -> Self {
        Self { lambda_inv: SMatrix::zeros() }
    }

    /// From a factored M and the Jacobian.
    pub fn new<const N: usize>(m_chol: &Cholesky<S, N>, jac: &SMatrix<S, 6, N>) -> Self {
        let mut out = Self::zeroed();
        out.update(m_chol, jac);
        out
    }

    /// Recomputes `self` in place from a factored M and the Jacobian, in one pass over the rows
    /// of X̃ ([`Cholesky::inverse_gram`]: symmetric to the last bit).
    pub fn update<const N: usize>(&mut self, m_chol: &Cholesky<S, N>, jac: &SMatrix<S, 6, N>) {
        m_chol.inverse_gram(jac, &mut self.lambda_inv);
    }

    /// [`TaskInertia::update`], keeping the rows of `X̃ = L̃⁻¹ Jᵀ` in `rows` (row i of X̃ is
    /// `rows[i]`; what the laws' terms keep for Eq 20's velocity-gain diagonal).
    #[inline(always)]
    pub fn update_keeping_rows<const N: usize>(
        &mut self,
        m_chol: &Cholesky<S, N>,
        jac: &SMatrix<S, 6, N>,
        rows: &mut [[S; 6]; N],
    ) {
        m_chol.inverse_gram_rows(jac, &mut self.lambda_inv, rows);
    }

    /// `Λ`, or an error when J has lost rank (Λ⁻¹ singular).
    pub fn lambda(&self) -> Result<SMatrix<S, 6, 6>, NotPositiveDefinite> {
        Ok(Cholesky::new(&self.lambda_inv)?.inverse())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{jacobian, jdot_qd};

    fn state(k: u32) -> (SVector<f64, 7>, SVector<f64, 7>) {
        let f = |i: usize, s: f64| ((i as f64 + 1.0) * 0.7 + f64::from(k) * 1.3).sin() * s;
        (SVector::from_fn(|i, _| f(i, 1.5)), SVector::from_fn(|i, _| f(i + 7, 2.0)))
    }

    #[test]
    fn one_pass_gives_the_nonlinear_effects_and_jdot_qd() {
        let model = Model::<f64, 7>::r2();
        let mut data = Data::default();
        for k in 0..8 {
            let (q, qd) = state(k);
            forward_kinematics(&model, &mut data, &q);
            let (nle, jdqd) = nonlinear_effects_and_jdot_qd(&model, &data, &qd);
            let want = rnea(&model, &data, &qd, &SVector::zeros(), &model.gravity_m_s2);
            assert!((nle - want).norm() <= 1e-12 * want.norm().max(1.0), "{k}");
            let want = jdot_qd(&data, &qd);
            assert!((jdqd - want).norm() <= 1e-12 * want.norm().max(1.0), "{k}");
        }
    }

    #[test]
    fn task_inertia_in_place_is_the_gram_matrix() {
        let model = Model::<f64, 7>::r2();
        let mut data = Data::default();
        let (q, _) = state(3);
        forward_kinematics(&model, &mut data, &q);
        let m = crba(&model, &data);
        let j = jacobian(&data);
        let chol = Cholesky::new(&m).unwrap();
        let t = TaskInertia::new(&chol, &j);
        let want = j * m.try_inverse().unwrap() * j.transpose();
        assert!((t.lambda_inv - want).norm() <= 1e-10 * want.norm());
        assert_eq!(t.lambda_inv, t.lambda_inv.transpose());
    }
}
