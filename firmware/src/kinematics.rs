//! Forward kinematics, the geometric Jacobian at the tool point and J̇q̇.
//!
//! All quantities are in world-aligned axes ("LOCAL_WORLD_ALIGNED" in pinocchio): the twist is
//! (linear velocity of the tool point, angular velocity), linear rows first.
//!
//! * Joint `i` world axis `zᵢ = Rᵢ aᵢ`, origin `pᵢ`; Jacobian column `i` = `(zᵢ × (p_tip − pᵢ), zᵢ)`.
//! * J̇q̇ is the classical acceleration of the tool point at q̈ = 0: `a_tip = Σ` of the recursive
//!   `αᵢ = αᵢ₋₁ + ωᵢ₋₁ × zᵢ q̇ᵢ`, `a_{pᵢ} = a_{pᵢ₋₁} + αᵢ₋₁ × dᵢ + ωᵢ₋₁ × (ωᵢ₋₁ × dᵢ)` carried to the
//!   tip, together with the angular acceleration. It is not the spatial acceleration (they differ by
//!   ω × v).

// Every index below is a loop counter `0..N` into a `[T; N]` array or an `N`-vector of the same N:
// in range by construction, never derived from bus data.
#![allow(clippy::indexing_slicing)]

use nalgebra::{Matrix3, RealField, SMatrix, SVector, Vector3, Vector6};

#[cfg(doc)]
use crate::model::Body;
use crate::model::{Joint, Model};
use crate::trig::sin_cos_all;

/// Workspace of one evaluation (pinocchio's `Data`): filled by [`forward_kinematics`] with what
/// the dynamics and the Jacobian read (the joint frames' rotations are not kept: writing them was a
/// tenth of the forward kinematics, and nothing reads them; the tool frame's is).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Data<S: RealField + Copy, const N: usize> {
    /// World position of each joint origin, m.
    pub origin_m: [Vector3<S>; N],
    /// World joint axes.
    pub axis: [Vector3<S>; N],
    /// World centre of mass of each body with inertia ([`Body::has_inertia`]; the others' are not
    /// written), m.
    pub com_m: [Vector3<S>; N],
    /// World inertia of each body with inertia about its centre of mass (the others' are not
    /// written), kg·m².
    pub inertia_kgm2: [Matrix3<S>; N],
    /// Tool point, m.
    pub tip_m: Vector3<S>,
    /// Tool frame rotation.
    pub tip_rotation: Matrix3<S>,
    /// For each body, whether it has inertia ([`Body::has_inertia`]), as the forward kinematics
    /// found it: the dynamics read this instead of testing the model's ten numbers again.
    pub has_inertia: [bool; N],
}

impl<S: RealField + Copy, const N: usize> Default for Data<S, N> {
    fn default() -> Self {
        Self {
            origin_m: [Vector3::zeros(); N],
            axis: [Vector3::zeros(); N],
            com_m: [Vector3::zeros(); N],
            inertia_kgm2: [Matrix3::zeros(); N],
            tip_m: Vector3::zeros(),
            tip_rotation: Matrix3::identity(),
            has_inertia: [false; N],
        }
    }
}

/// Rodrigues: rotation by `angle` about the unit `axis`.
pub fn axis_angle<S: RealField + Copy>(axis: &Vector3<S>, angle: S) -> Matrix3<S> {
    let (s, c) = angle.sin_cos();
    rodrigues(axis, s, c)
}

/// Rodrigues from the sine and cosine of the angle.
#[inline]
fn rodrigues<S: RealField + Copy>(axis: &Vector3<S>, sin: S, cos: S) -> Matrix3<S> {
    let k = axis.cross_matrix();
    Matrix3::identity() + k * sin + k * k * (S::one() - cos)
}

/// `R I Rᵀ` for a symmetric `I` (its lower triangle is read): `A = R I` (9 products when I is
/// diagonal, as URDF principal inertias usually are), then the six distinct entries of `A Rᵀ`.
#[inline]
pub fn rotate_inertia<S: RealField + Copy>(r: &Matrix3<S>, inertia: &Matrix3<S>) -> Matrix3<S> {
    let zero = S::zero();
    let a = if inertia.m21 == zero && inertia.m31 == zero && inertia.m32 == zero {
        let mut a = *r;
        a.column_mut(0).scale_mut(inertia.m11);
        a.column_mut(1).scale_mut(inertia.m22);
        a.column_mut(2).scale_mut(inertia.m33);
        a
    } else {
        let sym = Matrix3::new(
            inertia.m11,
            inertia.m21,
            inertia.m31,
            inertia.m21,
            inertia.m22,
            inertia.m32,
            inertia.m31,
            inertia.m32,
            inertia.m33,
        );
        r * sym
    };
    let e = |i: usize, j: usize| a.row(i).dot(&r.row(j));
    let (xx, yy, zz, xy, xz, yz) = (e(0, 0), e(1, 1), e(2, 2), e(1, 0), e(2, 0), e(2, 1));
    Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
}

/// `Some((k, ±1))` when `axis` is `±e_k` (most URDF joints, all of the default arm's).
#[inline]
fn principal_axis<S: RealField + Copy>(axis: &Vector3<S>) -> Option<(usize, S)> {
    let (zero, one) = (S::zero(), S::one());
    match (axis.x, axis.y, axis.z) {
        (a, b, c) if b == zero && c == zero && (a == one || a == -one) => Some((0, a)),
        (a, b, c) if a == zero && c == zero && (b == one || b == -one) => Some((1, b)),
        (a, b, c) if a == zero && b == zero && (c == one || c == -one) => Some((2, c)),
        _ => None,
    }
}

/// `r ← r · Rot(±e_k, angle)` from `(sin, cos)` of the angle: only the two columns of `r` that
/// turn are combined (12 multiplications instead of a 3×3 product and Rodrigues' 27 + 27).
#[inline]
fn rotate_about_principal<S: RealField + Copy>(r: &mut Matrix3<S>, k: usize, sign: S, sin: S, c: S) {
    // About e_k: e_u → c e_u + s e_v, e_v → −s e_u + c e_v, with (u, v) the next two axes.
    let s = sin * sign;
    let (u, v) = ((k + 1) % 3, (k + 2) % 3);
    let cu = r.column(u).into_owned();
    let cv = r.column(v).into_owned();
    r.set_column(u, &(cu * c + cv * s));
    r.set_column(v, &(cv * c - cu * s));
}

/// `r ← r · Rot(axis, angle)`. For a principal axis (±x, ±y, ±z) only the two columns of `r` that
/// turn are combined; otherwise the general product.
pub fn post_rotate<S: RealField + Copy>(r: &mut Matrix3<S>, axis: &Vector3<S>, angle: S) {
    let (s, c) = angle.sin_cos();
    post_rotate_sin_cos(r, axis, s, c);
}

/// [`post_rotate`] from the sine and cosine of the angle.
#[inline]
fn post_rotate_sin_cos<S: RealField + Copy>(r: &mut Matrix3<S>, axis: &Vector3<S>, sin: S, cos: S) {
    match principal_axis(axis) {
        Some((k, sign)) => rotate_about_principal(r, k, sign, sin, cos),
        None => *r *= rodrigues(axis, sin, cos),
    }
}

/// `m == I`, element by element, with one branch.
#[inline]
fn is_identity<S: RealField + Copy>(m: &Matrix3<S>) -> bool {
    let (zero, one) = (S::zero(), S::one());
    (m.m11 == one)
        & (m.m22 == one)
        & (m.m33 == one)
        & (m.m12 == zero)
        & (m.m13 == zero)
        & (m.m21 == zero)
        & (m.m23 == zero)
        & (m.m31 == zero)
        & (m.m32 == zero)
}

/// What the forward kinematics tests of each joint, found once from a model (pinocchio has them as
/// its joint types): whether the origin is translated, whether it is rotated, which principal axis
/// `±e_k` the joint turns about (if any), and whether its body has inertia.
///
/// A [`Controller`](crate::law::Controller) finds its model's structure when it is built (and when
/// its model is replaced), so that its step does not test the model's numbers again (≈ 500
/// instructions per step on the host); [`forward_kinematics`] finds it at each call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Structure<const N: usize> {
    joints: [JointShape; N],
}

/// One joint of a [`Structure`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct JointShape {
    /// The origin translation is not zero.
    translated: bool,
    /// The origin rotation is not the identity.
    rotated: bool,
    /// `Some(k)` when the axis is `±e_k` (a byte: a controller keeps N of these in each copy).
    principal: Option<u8>,
    /// The body has inertia ([`Body::has_inertia`]).
    inertia: bool,
}

impl<const N: usize> Structure<N> {
    /// The structure of `model`.
    pub(crate) fn of<S: RealField + Copy>(model: &Model<S, N>) -> Self {
        let zero = S::zero();
        Self {
            joints: core::array::from_fn(|i| {
                let j = &model.joints[i];
                let t = &j.origin_translation_m;
                JointShape {
                    // `&` rather than `&&`: all compares at once and one branch.
                    translated: !((t.x == zero) & (t.y == zero) & (t.z == zero)),
                    rotated: !is_identity(&j.origin_rotation),
                    principal: principal_axis(&j.axis).map(|(k, _)| k as u8),
                    inertia: j.body.has_inertia(),
                }
            }),
        }
    }
}

impl JointShape {
    /// Moves the frame `(r, p)` of the parent to joint `j`'s origin, before its rotation; a zero
    /// translation or an identity origin rotation (most URDF joints) is skipped.
    #[inline(always)]
    fn move_to_origin<S: RealField + Copy>(&self, r: &mut Matrix3<S>, p: &mut Vector3<S>, j: &Joint<S>) {
        if self.translated {
            *p += *r * j.origin_translation_m;
        }
        if self.rotated {
            *r *= j.origin_rotation;
        }
    }
}

/// Places every frame for configuration `q`.
///
/// The common URDF cases cost less: a zero translation or an identity origin rotation is
/// skipped, and a principal joint axis `±e_k` gives the world axis as `±` column k of the frame.
/// The model's structure (which of these cases each joint is) is found at each call; a
/// [`Controller`](crate::law::Controller) finds it once.
pub fn forward_kinematics<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &mut Data<S, N>,
    q: &SVector<S, N>,
) {
    forward_kinematics_with(model, &Structure::of(model), data, q);
}

/// [`forward_kinematics`] with the model's [`Structure`] found beforehand (`structure` must be
/// `Structure::of(model)`; a [`Controller`](crate::law::Controller) keeps it so). Out of line: one
/// copy for both (flash).
#[inline(never)]
pub(crate) fn forward_kinematics_with<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    structure: &Structure<N>,
    data: &mut Data<S, N>,
    q: &SVector<S, N>,
) {
    let (sin, cos) = sin_cos_all(&(*q).into());
    let mut r = Matrix3::identity();
    let mut p = Vector3::zeros();
    for (i, (j, shape)) in model.joints.iter().zip(&structure.joints).enumerate() {
        shape.move_to_origin(&mut r, &mut p, j);
        match shape.principal {
            // The axis is exactly ±e_k: its component k is the sign.
            Some(k) => {
                let k = usize::from(k);
                let sign = j.axis[k];
                data.axis[i] = r.column(k) * sign;
                rotate_about_principal(&mut r, k, sign, sin[i], cos[i]);
            }
            None => {
                data.axis[i] = r * j.axis;
                r *= rodrigues(&j.axis, sin[i], cos[i]);
            }
        }
        data.origin_m[i] = p;
        let b = &j.body;
        // A body without inertia is skipped by every reader (its entries are not written).
        data.has_inertia[i] = shape.inertia;
        if shape.inertia {
            data.com_m[i] = p + r * b.com_m;
            data.inertia_kgm2[i] = rotate_inertia(&r, &b.inertia_kgm2);
        }
    }
    data.tip_m = p + r * model.tip_translation_m;
    data.tip_rotation = r * model.tip_rotation;
}

/// The tool pose `(position, rotation)` at `q` alone: [`forward_kinematics`] without the bodies'
/// centres of mass and inertias and without writing a workspace (for a logger that wants the
/// tool every period).
pub fn tool_pose<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    q: &SVector<S, N>,
) -> (Vector3<S>, Matrix3<S>) {
    let (sin, cos) = sin_cos_all(&(*q).into());
    let mut r = Matrix3::identity();
    let mut p = Vector3::zeros();
    let structure = Structure::of(model);
    for (((j, shape), &s), &c) in model.joints.iter().zip(&structure.joints).zip(sin.iter()).zip(cos.iter()) {
        shape.move_to_origin(&mut r, &mut p, j);
        post_rotate_sin_cos(&mut r, &j.axis, s, c);
    }
    (p + r * model.tip_translation_m, r * model.tip_rotation)
}

/// Geometric Jacobian at the tool point (after [`forward_kinematics`]).
pub fn jacobian<S: RealField + Copy, const N: usize>(data: &Data<S, N>) -> SMatrix<S, 6, N> {
    let mut jac = SMatrix::<S, 6, N>::zeros();
    jacobian_in(data, &mut jac);
    jac
}

/// [`jacobian`] into `jac` (every entry written).
pub fn jacobian_in<S: RealField + Copy, const N: usize>(data: &Data<S, N>, jac: &mut SMatrix<S, 6, N>) {
    for i in 0..N {
        let z = data.axis[i];
        let lin = z.cross(&(data.tip_m - data.origin_m[i]));
        jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
        jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
}

/// J̇q̇: classical acceleration of the tool point and angular acceleration at q̈ = 0, no gravity
/// (after [`forward_kinematics`]).
pub fn jdot_qd<S: RealField + Copy, const N: usize>(data: &Data<S, N>, qd: &SVector<S, N>) -> Vector6<S> {
    let mut w = Vector3::zeros();
    let mut alpha = Vector3::zeros();
    let mut a = Vector3::zeros();
    let mut p_prev = Vector3::zeros();
    for i in 0..N {
        let d = data.origin_m[i] - p_prev;
        a += alpha.cross(&d) + w.cross(&w.cross(&d));
        let wz = data.axis[i] * qd[i];
        alpha += w.cross(&wz);
        w += wz;
        p_prev = data.origin_m[i];
    }
    let d = data.tip_m - p_prev;
    a += alpha.cross(&d) + w.cross(&w.cross(&d));
    Vector6::new(a.x, a.y, a.z, alpha.x, alpha.y, alpha.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tool_pose_is_the_forward_kinematics_tip() {
        let model = Model::<f64, 7>::r2();
        let mut data = Data::default();
        for k in 0..5 {
            let q = SVector::<f64, 7>::from_fn(|i, _| ((i + 3 * k) as f64 * 0.9).sin() * 2.0);
            forward_kinematics(&model, &mut data, &q);
            let (p, r) = tool_pose(&model, &q);
            assert!((p - data.tip_m).norm() < 1e-15 && (r - data.tip_rotation).norm() < 1e-15);
        }
    }

    /// A model with every case the structure tells apart: translated and rotated origins, axes
    /// along ±x, ±y, ±z and a general one, bodies with and without inertia (one of them a rotor
    /// with inertia and no mass).
    fn mixed_model() -> Model<f64, 7> {
        let mut model = Model::<f64, 7>::r2();
        model.joints[1].origin_rotation = axis_angle(&Vector3::new(0.2, -0.4, 0.9).normalize(), 0.6);
        model.joints[2].axis = Vector3::new(0.0, 0.6, 0.8);
        model.joints[3].axis = -Vector3::x();
        model.joints[3].origin_translation_m = Vector3::new(0.01, -0.02, 0.03);
        model.joints[5].body.inertia_kgm2 = Matrix3::from_diagonal(&Vector3::new(1e-4, 2e-4, 3e-4));
        model.joints[6].origin_rotation = axis_angle(&Vector3::z(), -1.1);
        model
    }

    #[test]
    fn the_structure_found_once_gives_the_same_frames_to_the_last_bit() {
        for model in [Model::<f64, 7>::r2(), mixed_model()] {
            let structure = Structure::of(&model);
            for k in 0..20 {
                let q = SVector::<f64, 7>::from_fn(|i, _| ((i + 5 * k) as f64 * 0.77).sin() * 2.5);
                let mut found = Data::default();
                forward_kinematics_with(&model, &structure, &mut found, &q);
                let mut each_call = Data::default();
                forward_kinematics(&model, &mut each_call, &q);
                assert_eq!(found, each_call, "{k}");
            }
        }
    }

    #[test]
    fn the_structure_tells_every_case_apart() {
        let s = Structure::of(&mixed_model());
        let j = |i: usize| s.joints[i];
        assert_eq!(j(0).principal, Some(1));
        assert_eq!(j(1).principal, Some(2));
        assert!(j(1).rotated && !j(1).translated);
        assert_eq!(j(2).principal, None);
        assert!(j(2).translated && !j(2).rotated);
        assert_eq!(j(3).principal, Some(0));
        assert!(j(3).translated);
        assert_eq!(j(6).principal, Some(0));
        assert!(j(6).rotated);
        let inertia: [bool; 7] = core::array::from_fn(|i| j(i).inertia);
        assert_eq!(inertia, [false, true, false, false, true, true, true]);
    }

    #[test]
    fn rotate_inertia_is_r_i_rt() {
        let r = axis_angle(&Vector3::new(0.3, -0.5, 0.8).normalize(), 0.7);
        let diagonal = Matrix3::from_diagonal(&Vector3::new(0.08, 0.008, 0.05));
        let full = Matrix3::new(0.08, 0.01, -0.02, 0.01, 0.03, 0.004, -0.02, 0.004, 0.05);
        for i in [diagonal, full] {
            let want = r * i * r.transpose();
            assert!((rotate_inertia(&r, &i) - want).norm() < 1e-16, "{i}");
        }
    }

    #[test]
    fn post_rotate_is_the_product_with_rodrigues() {
        let r0 = axis_angle(&Vector3::new(0.3, -0.5, 0.8).normalize(), 0.7);
        let axes = [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
            -Vector3::z(),
            Vector3::new(0.0, 0.6, 0.8),
        ];
        for a in axes {
            for angle in [-2.5, -0.1, 0.0, 0.4, 3.1] {
                let mut r = r0;
                post_rotate(&mut r, &a, angle);
                let want = r0 * axis_angle(&a, angle);
                assert!((r - want).norm() < 1e-15, "{a:?} {angle}: {}", (r - want).norm());
            }
        }
    }
}
