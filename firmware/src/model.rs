//! The immutable arm model: a serial chain of N revolute joints, as in pinocchio's `Model`.
//!
//! Joint `i`'s frame is placed in joint `i−1`'s frame (the base for joint 0) by `origin_rotation`
//! and `origin_translation` and then turned by `q[i]` about `axis` (a unit vector in its own frame).
//! The body carried by joint `i` (everything rigidly attached between joint `i` and joint `i+1`,
//! fixed joints merged) has its mass, centre of mass and inertia about the centre of mass expressed
//! in joint `i`'s frame. The tool point sits in the last joint's frame.

use nalgebra::{Matrix3, RealField, Vector3};

/// Rigid body inertia in its joint's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body<S: RealField + Copy> {
    /// Mass, kg.
    pub mass_kg: S,
    /// Centre of mass in the joint frame, m.
    pub com_m: Vector3<S>,
    /// Inertia tensor about the centre of mass, joint-frame axes, kg·m².
    pub inertia_kgm2: Matrix3<S>,
}

/// Joint friction, part of η in `τ_a = u + η`: `τ_f = viscous · q̇ + coulomb · tanh(q̇ / coulomb_velocity)`.
///
/// The Coulomb term is smoothed by `tanh` over `coulomb_velocity_rad_s` so that the commanded torque
/// does not chatter at rest; zero values disable either term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction<S: RealField + Copy> {
    /// Viscous coefficient, N·m·s/rad.
    pub viscous_nm_s_rad: S,
    /// Coulomb (dry) friction torque, N·m.
    pub coulomb_nm: S,
    /// Speed over which the Coulomb term is smoothed, rad/s (must be > 0 when `coulomb_nm` ≠ 0).
    pub coulomb_velocity_rad_s: S,
}

impl<S: RealField + Copy> Friction<S> {
    /// No friction.
    pub fn none() -> Self {
        Self { viscous_nm_s_rad: S::zero(), coulomb_nm: S::zero(), coulomb_velocity_rad_s: nalgebra::convert(0.01) }
    }

    /// Friction torque at joint speed `qd_rad_s`, N·m.
    pub fn torque_nm(&self, qd_rad_s: S) -> S {
        let mut t = self.viscous_nm_s_rad * qd_rad_s;
        if self.coulomb_nm != S::zero() && self.coulomb_velocity_rad_s > S::zero() {
            t += self.coulomb_nm * (qd_rad_s / self.coulomb_velocity_rad_s).tanh();
        }
        t
    }
}

impl<S: RealField + Copy> Body<S> {
    /// `true` when the body has mass or inertia (massless bodies are skipped by the dynamics).
    pub fn has_inertia(&self) -> bool {
        self.mass_kg != S::zero() || self.inertia_kgm2 != Matrix3::zeros()
    }
}

/// One revolute joint and the body it carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint<S: RealField + Copy> {
    /// Rotation of this joint's frame (at q = 0) in the parent frame.
    pub origin_rotation: Matrix3<S>,
    /// Position of this joint's frame origin in the parent frame, m.
    pub origin_translation_m: Vector3<S>,
    /// Unit rotation axis in this joint's frame.
    pub axis: Vector3<S>,
    /// The body carried.
    pub body: Body<S>,
    /// Position limits, rad.
    pub position_limits_rad: (S, S),
    /// Speed limit, rad/s.
    pub velocity_limit_rad_s: S,
    /// Torque limit, N·m.
    pub torque_limit_nm: S,
    /// Friction model of the joint (zero for the default arm).
    pub friction: Friction<S>,
}

/// The arm: N joints, a tool point, gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model<S: RealField + Copy, const N: usize> {
    /// Joints, base first.
    pub joints: [Joint<S>; N],
    /// Tool point in the last joint's frame, m.
    pub tip_translation_m: Vector3<S>,
    /// Tool frame rotation in the last joint's frame.
    pub tip_rotation: Matrix3<S>,
    /// Gravity in the base frame, m/s².
    pub gravity_m_s2: Vector3<S>,
}

fn v<S: RealField + Copy>(x: f64, y: f64, z: f64) -> Vector3<S> {
    Vector3::new(nalgebra::convert(x), nalgebra::convert(y), nalgebra::convert(z))
}

/// The URDF's joint position limit (its literal value, not 2π).
#[allow(clippy::approx_constant)]
const R2_POSITION_LIMIT_RAD: f64 = 6.2832;

/// Origin translation, axis, mass, centre of mass, principal inertias of one joint and its body.
type JointNumbers = ([f64; 3], [f64; 3], f64, [f64; 3], [f64; 3]);

/// Plain numbers of the default arm (`../shared/r2-arm/r2_arm.urdf`): per joint the origin
/// translation, axis, mass, centre of mass and principal inertias (all origins have rpy = 0).
const R2: [JointNumbers; 7] = [
    ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.0, [0.0; 3], [0.0; 3]),
    ([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], 6.8, [0.0, 0.19, 0.0], [0.082, 0.0082, 0.082]),
    ([0.0, 0.38, 0.0], [0.0, 1.0, 0.0], 0.0, [0.0; 3], [0.0; 3]),
    ([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], 0.0, [0.0; 3], [0.0; 3]),
    ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 5.5, [0.0, 0.175, 0.0], [0.056, 0.0056, 0.056]),
    ([0.0, 0.35, 0.0], [0.0, 0.0, -1.0], 0.0, [0.0; 3], [0.0; 3]),
    ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 2.0, [0.0, 0.1, 0.0], [0.0004, 0.00004, 0.0004]),
];

impl<S: RealField + Copy> Model<S, 7> {
    /// The default arm, exactly `r2_arm.urdf` (J3 at the elbow end of the upper arm), gravity
    /// (0, 0, −9.81) m/s². Built from constants: the firmware needs no parser.
    pub fn r2() -> Self {
        let joints = R2.map(|(o, a, m, c, i)| Joint {
            origin_rotation: Matrix3::identity(),
            origin_translation_m: v(o[0], o[1], o[2]),
            axis: v(a[0], a[1], a[2]),
            body: Body {
                mass_kg: nalgebra::convert(m),
                com_m: v(c[0], c[1], c[2]),
                inertia_kgm2: Matrix3::from_diagonal(&v(i[0], i[1], i[2])),
            },
            position_limits_rad: (nalgebra::convert(-R2_POSITION_LIMIT_RAD), nalgebra::convert(R2_POSITION_LIMIT_RAD)),
            velocity_limit_rad_s: nalgebra::convert(100.0),
            torque_limit_nm: nalgebra::convert(1000.0),
            friction: Friction::none(),
        });
        Self {
            joints,
            tip_translation_m: v(0.0, 0.2, 0.0),
            tip_rotation: Matrix3::identity(),
            gravity_m_s2: v(0.0, 0.0, -9.81),
        }
    }
}
