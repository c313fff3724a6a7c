//! The multi-priority impedance control laws (Platt, Abdallah, Wampler, ICRA 2011), with the
//! corrections of `../shared/seed/ERRATA.md` applied.
//!
//! Plant and command: `M q̈ + η = τ_a + τ`, `τ_a = u + η` (η: Coriolis, centrifugal, gravity and
//! the modelled friction), so `M q̈ = u + τ` (Eq 1). `τ` is the joint torque of external loads, and a
//! wrench `f` at the tool gives `τ = Jᵀ f`.
//!
//! Errors and impedance forces (x* a pose, ẋ* a twist, ẍ* its derivative; q*, q̇* joint references):
//!
//! * `x̃ = [p − p*, log(R R*ᵀ)]` ([`pose_error`]), `ẋ̃ = J q̇ − ẋ*`, `q̃ = q − q*`;
//! * `f* = B ẋ̃ + K x̃` (first priority), `τ* = B_j (q̇ − q̇*) + K_j q̃` (second priority; with
//!   q̇* = 0 this is the paper's `τ* = B_j q̇ + K_j q̃`).
//!
//! Weighted pseudo-inverse and null-space projector (Eq 11): `J_W⁺ = W⁻¹ Jᵀ (J W⁻¹ Jᵀ)⁻¹`,
//! `N_W = I − J_W⁺ J`; passive Cartesian inertia `Λ = (J M⁻¹ Jᵀ)⁻¹` (Eq 14).
//!
//! The laws ([`Law`]):
//!
//! * **Eq 12** ([`Law::General`]): `u = M J_W⁺ [ẍ* + Ω⁻¹(f − f*) − J̇ q̇] + M N_W Ω_j⁻¹ (τ − τ*) − τ`.
//!   Computed as `q̈_c = s + J_W⁺ (a − J s)` with `a = ẍ* + Ω⁻¹(f − f*) − J̇q̇`,
//!   `s = Ω_j⁻¹(τ − τ*)`, and `u = M q̈_c − τ`.
//! * **Eq 17** ([`Law::LoadSensorFree`], Ω = Λ, Ω_j = M, any W):
//!   `u = −M J_W⁺ J M⁻¹ Jᵀ f* + M J_W⁺ (ẍ* − J̇ q̇) − M N_W M⁻¹ τ*`. No force or torque sensing.
//! * **Eq 19** ([`Law::MinAcceleration`], W = I): `u = −M J⁺ J M⁻¹ Jᵀ f* − M J⁺ J̇ q̇ − M N M⁻¹ τ*`.
//! * **Eq 20** ([`Law::Gauss`], W = M): `u = −Jᵀ f* − Jᵀ Λ J̇ q̇ − N_Mᵀ τ*`, with
//!   `N_Mᵀ = I − Jᵀ Λ J M⁻¹`.
//!
//!   Eq 19 and Eq 20 as printed are regulation laws (ẍ* = 0); here both keep Eq 17's `+ M J_W⁺ ẍ*`
//!   term (`+ Jᵀ Λ ẍ*` for Eq 20) so that trajectories can be tracked. With ẍ* = 0 they are the
//!   printed equations.
//!
//! The reductions of Sec III-C are presets of Eq 12 ([`Law::inverse_dynamics`], [`Law::khatib`],
//! [`Law::impedance`], [`Law::hogan`]).
//!
//! Output: `τ_a = u + η`, saturated per joint to the model's torque limit, with a flag per joint
//! ([`Command`]). A non-finite input or result, or an M that is not positive definite, is a
//! [`LawError`], never a NaN torque.
//!
//! **Singularity robustness** ([`Robustness`]): the 6×6 matrix `A = J W⁻¹ Jᵀ` is replaced by
//! `A + λ² I`, where `λ² = λ²_max (1 − (σ/ε)²)` when the estimate σ of A's smallest eigenvalue falls
//! below ε, and 0 otherwise (damped least squares, Nakamura / Chiaverini). σ = 1/trace(A⁻¹) from
//! the Cholesky factor: a smooth lower bound of the smallest eigenvalue (within a factor 6), so
//! the damping fades in smoothly and never too late. M is treated the same way
//! ([`Robustness::mass_threshold`]); there a cheaper, looser bound is tried first, and the tight one
//! is computed only when the cheap one is below the threshold (above it the damping is zero either
//! way). Away from singularities the law is exact; through one the
//! torques stay bounded.

// Every index below is a loop counter bounded by the const dimension it indexes.
#![allow(clippy::indexing_slicing)]

mod robust;
mod terms;
mod velocity_gain;

pub use robust::Robustness;
use robust::WeightedPinv;
pub use terms::Terms;
use velocity_gain::NullLine;

use nalgebra::{Matrix3, Matrix6, RealField, SMatrix, SVector, Vector3, Vector6};

use crate::dynamics::friction;
use crate::kinematics::{forward_kinematics, Data, Structure};
use crate::linalg::{all_finite, is_diagonal, mul_vec, mul_vec_diagonal_if, non_finite_sum, tr_mul_vec, Cholesky};
use crate::model::Model;
pub use crate::pose::pose_error;

/// Impedance gains of both priorities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains<S: RealField + Copy, const N: usize> {
    /// Cartesian stiffness K (6×6; N/m and N·m/rad blocks).
    pub stiffness: Matrix6<S>,
    /// Cartesian damping B (6×6; N·s/m and N·m·s/rad blocks).
    pub damping: Matrix6<S>,
    /// Joint stiffness K_j, N·m/rad.
    pub joint_stiffness: SMatrix<S, N, N>,
    /// Joint damping B_j, N·m·s/rad.
    pub joint_damping: SMatrix<S, N, N>,
}

impl<S: RealField + Copy, const N: usize> Gains<S, N> {
    /// `K = k·I₆`, `B = b·I₆`, `K_j = 0`, `B_j = b_j·I`.
    pub fn isotropic(k: S, b: S, b_joint: S) -> Self {
        Self {
            stiffness: Matrix6::identity() * k,
            damping: Matrix6::identity() * b,
            joint_stiffness: SMatrix::zeros(),
            joint_damping: SMatrix::identity() * b_joint,
        }
    }

    /// The paper's Simulation 1: K = 200·I₆, B = 80·I₆, K_j = 0, B_j = I.
    pub fn paper_sim1() -> Self {
        Self::isotropic(nalgebra::convert(200.0), nalgebra::convert(80.0), S::one())
    }

    /// The paper's Simulation 2: Sim 1 plus K_j = 200·e₃e₃ᵀ, B_j = I + 25·e₃e₃ᵀ (J3, index 2; N ≥ 3).
    pub fn paper_sim2() -> Self {
        let mut g = Self::paper_sim1();
        if N > 2 {
            g.joint_stiffness[(2, 2)] = nalgebra::convert(200.0);
            g.joint_damping[(2, 2)] = nalgebra::convert(26.0);
        }
        g
    }

    /// Every gain multiplied by `s` (the unit of the gain check's largest stable scale).
    pub fn scaled(&self, s: S) -> Self {
        Self {
            stiffness: self.stiffness * s,
            damping: self.damping * s,
            joint_stiffness: self.joint_stiffness * s,
            joint_damping: self.joint_damping * s,
        }
    }
}

/// Whether the damping gains B and B_j have no entry off their diagonal (the paper's have none):
/// their products, in the impedance forces and in the velocity gain's diagonal, are then taken
/// entry by entry. Found once per step by [`Gains::shape`] (the gains are public fields, so nothing
/// is cached between steps). The stiffnesses are not tested: a test costs about what their one
/// product does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct GainShape {
    /// B is diagonal.
    pub(crate) damping: bool,
    /// B_j is diagonal.
    pub(crate) joint_damping: bool,
}

impl<S: RealField + Copy, const N: usize> Gains<S, N> {
    /// The [`GainShape`] of these gains (two branch-free tests).
    #[inline(always)]
    pub(crate) fn shape(&self) -> GainShape {
        GainShape { damping: is_diagonal(&self.damping), joint_damping: is_diagonal(&self.joint_damping) }
    }
}

/// References of both priorities: a pose, twist and acceleration at the tool and a joint
/// configuration and speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference<S: RealField + Copy, const N: usize> {
    /// p*, m.
    pub position_m: Vector3<S>,
    /// R*.
    pub rotation: Matrix3<S>,
    /// ẋ* (m/s, rad/s).
    pub twist: Vector6<S>,
    /// ẍ* (m/s², rad/s²).
    pub acceleration: Vector6<S>,
    /// q*, rad.
    pub q_rad: SVector<S, N>,
    /// q̇*, rad/s.
    pub qd_rad_s: SVector<S, N>,
}

impl<S: RealField + Copy, const N: usize> Reference<S, N> {
    /// Hold the tool pose of configuration `q` and `q` itself, at rest (the paper's simulations).
    pub fn hold(model: &Model<S, N>, data: &mut Data<S, N>, q: &SVector<S, N>) -> Self {
        forward_kinematics(model, data, q);
        Self {
            position_m: data.tip_m,
            rotation: data.tip_rotation,
            twist: Vector6::zeros(),
            acceleration: Vector6::zeros(),
            q_rad: *q,
            qd_rad_s: SVector::zeros(),
        }
    }
}

/// What the controller measures in one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured<S: RealField + Copy, const N: usize> {
    /// Joint positions, rad.
    pub q_rad: SVector<S, N>,
    /// Joint speeds, rad/s.
    pub qd_rad_s: SVector<S, N>,
    /// Wrench f at the tool, world axes (N, N·m), from a force sensor; only Eq 12 reads it.
    pub wrench: Vector6<S>,
    /// External joint torques τ, N·m; only Eq 12 with [`Loads::Measured`] reads it.
    pub tau_ext_nm: SVector<S, N>,
}

impl<S: RealField + Copy, const N: usize> Measured<S, N> {
    /// Positions and speeds only (no force or torque sensing).
    pub fn state(q_rad: SVector<S, N>, qd_rad_s: SVector<S, N>) -> Self {
        Self { q_rad, qd_rad_s, wrench: Vector6::zeros(), tau_ext_nm: SVector::zeros() }
    }
}

/// The weighting W of the optimisation criterion (Eq 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weighting<S: RealField + Copy, const N: usize> {
    /// W = I: minimum acceleration; J_W⁺ is the Moore–Penrose pseudo-inverse.
    Identity,
    /// W = M: Gauss's principle.
    Inertia,
    /// Any symmetric positive definite W.
    Matrix(SMatrix<S, N, N>),
}

/// The desired Cartesian inertia Ω.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CartesianInertia<S: RealField + Copy> {
    /// Ω = Λ, the passive value.
    Passive,
    /// A given symmetric positive definite Ω (kg, kg·m²).
    Matrix(Matrix6<S>),
}

/// The desired joint inertia Ω_j.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointInertia<S: RealField + Copy, const N: usize> {
    /// Ω_j = M, the passive value.
    Passive,
    /// A given symmetric positive definite Ω_j (kg·m²).
    Matrix(SMatrix<S, N, N>),
}

/// Where Eq 12 takes the external loads f and τ from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Loads {
    /// Assume none: f = 0, τ = 0.
    Ignored,
    /// All loads at the tool: f measured, τ = Jᵀ f.
    AtTool,
    /// f and τ both measured ([`Measured::wrench`], [`Measured::tau_ext_nm`]).
    Measured,
}

/// A control law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law<S: RealField + Copy, const N: usize> {
    /// Eq 12, the general multi-priority impedance law.
    General {
        /// Ω.
        omega: CartesianInertia<S>,
        /// Ω_j.
        omega_joint: JointInertia<S, N>,
        /// W.
        weighting: Weighting<S, N>,
        /// `false` drops the second-priority term `M N_W Ω_j⁻¹ (τ − τ*)` (Sec III-C's "null space
        /// term ignored").
        null_space: bool,
        /// Where f and τ come from.
        loads: Loads,
    },
    /// Eq 17, load-sensor free (Ω = Λ, Ω_j = M), any W.
    LoadSensorFree {
        /// W.
        weighting: Weighting<S, N>,
    },
    /// Eq 19, minimum acceleration (Eq 17 with W = I).
    MinAcceleration,
    /// Eq 20, Gauss's principle (Eq 17 with W = M).
    Gauss,
}

impl<S: RealField + Copy, const N: usize> Law<S, N> {
    /// Inverse dynamics (Sec III-C): τ = 0, Ω = I, no null-space term:
    /// `u = M J⁺ [ẍ* − f* − J̇ q̇]`.
    pub fn inverse_dynamics() -> Self {
        Law::General {
            omega: CartesianInertia::Matrix(Matrix6::identity()),
            omega_joint: JointInertia::Passive,
            weighting: Weighting::Identity,
            null_space: false,
            loads: Loads::Ignored,
        }
    }

    /// Khatib's operational-space (Gauss) controller: τ = 0, Ω = I, Ω_j = M, W = M:
    /// `u = Jᵀ Λ (ẍ* − f* − J̇ q̇) − N_Mᵀ τ*`.
    pub fn khatib() -> Self {
        Law::General {
            omega: CartesianInertia::Matrix(Matrix6::identity()),
            omega_joint: JointInertia::Passive,
            weighting: Weighting::Inertia,
            null_space: true,
            loads: Loads::Ignored,
        }
    }

    /// The impedance law of Eq 3: τ = Jᵀ f, W = I, no null-space term:
    /// `u = M J⁺ [ẍ* + Ω⁻¹ (f − f*) − J̇ q̇] − Jᵀ f`.
    pub fn impedance(omega: Matrix6<S>) -> Self {
        Law::General {
            omega: CartesianInertia::Matrix(omega),
            omega_joint: JointInertia::Passive,
            weighting: Weighting::Identity,
            null_space: false,
            loads: Loads::AtTool,
        }
    }

    /// Hogan's impedance law: τ = Jᵀ f, W = M, no null-space term:
    /// `u = Jᵀ Λ [ẍ* + Ω⁻¹ (f − f*) − J̇ q̇] − Jᵀ f`.
    pub fn hogan(omega: Matrix6<S>) -> Self {
        Law::General {
            omega: CartesianInertia::Matrix(omega),
            omega_joint: JointInertia::Passive,
            weighting: Weighting::Inertia,
            null_space: false,
            loads: Loads::AtTool,
        }
    }

    /// `true` when the law reads the measured wrench or joint torques (Eq 12 with
    /// [`Loads::AtTool`] or [`Loads::Measured`]).
    pub fn reads_loads(&self) -> bool {
        matches!(self, Law::General { loads: Loads::AtTool | Loads::Measured, .. })
    }

    /// The weighting this law uses.
    pub fn weighting(&self) -> Weighting<S, N> {
        match self {
            Law::General { weighting, .. } | Law::LoadSensorFree { weighting } => *weighting,
            Law::MinAcceleration => Weighting::Identity,
            Law::Gauss => Weighting::Inertia,
        }
    }
}

/// Why a control step produced no torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LawError {
    /// A measured or reference value that the law reads is NaN or infinite.
    NonFiniteInput,
    /// M(q) is not positive definite (first failing pivot = joint index).
    MassNotPositiveDefinite {
        /// First failing pivot.
        pivot: usize,
    },
    /// The weighting W, Ω or Ω_j given is not symmetric positive definite.
    InertiaNotPositiveDefinite,
    /// `J W⁻¹ Jᵀ` is singular (J lost rank) and no [`Robustness`] is configured.
    TaskSingular,
    /// The result is NaN or infinite.
    NonFiniteOutput,
}

/// The result of a control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command<S: RealField + Copy, const N: usize> {
    /// Actuator torques `τ_a = u + η`, saturated, N·m: what goes on the bus.
    pub torque_nm: SVector<S, N>,
    /// `true` for each joint whose torque was clipped to its limit.
    pub saturated: [bool; N],
    /// The law's command u, N·m.
    pub u_nm: SVector<S, N>,
    /// η = C q̇ + g (+ friction when compensated), N·m.
    pub eta_nm: SVector<S, N>,
    /// Pose error x̃ (m, rad).
    pub pose_error: Vector6<S>,
    /// The damped-least-squares λ² applied (0 away from singularities).
    pub damping: S,
    /// The regularisation μ of M applied, kg·m² (0 unless M is near singular): a flag that the
    /// model's M is not (numerically) positive definite here.
    pub mass_damping: S,
}

/// A controller: the model, the law, its gains and options. Stateless between cycles; every call
/// of [`Controller::step`] is one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller<S: RealField + Copy, const N: usize> {
    /// The arm ([`Controller::model`]; private, so that its structure below is always its own).
    model: Model<S, N>,
    /// The model's structure for the forward kinematics, found when the model is set.
    structure: Structure<N>,
    /// The law.
    pub law: Law<S, N>,
    /// The gains.
    pub gains: Gains<S, N>,
    /// Damped least squares near singularities (`None`: exact; a singular J is an error).
    pub robustness: Option<Robustness<S>>,
    /// Add the model's joint friction to η.
    pub compensate_friction: bool,
}

impl<S: RealField + Copy, const N: usize> Controller<S, N> {
    /// A controller with singularity robustness on and friction compensation on.
    // Always inlined: built in place in the caller's (the runtime's) own copy. Otherwise the MCU's
    // `main` kept a second copy of the controller, 2.4 KB of its stack (`docs/control.md`).
    #[inline(always)]
    pub fn new(model: Model<S, N>, law: Law<S, N>, gains: Gains<S, N>) -> Self {
        let robustness = Some(Robustness::default_for(&law.weighting()));
        Self { structure: Structure::of(&model), model, law, gains, robustness, compensate_friction: true }
    }

    /// The arm.
    pub fn model(&self) -> &Model<S, N> {
        &self.model
    }

    /// Replaces the arm (its structure is found again).
    pub fn set_model(&mut self, model: Model<S, N>) {
        self.structure = Structure::of(&model);
        self.model = model;
    }

    /// One control step: the actuator torques for the measured state and the references.
    pub fn step(
        &self,
        data: &mut Data<S, N>,
        measured: &Measured<S, N>,
        reference: &Reference<S, N>,
    ) -> Result<Command<S, N>, LawError> {
        self.step_in(data, &mut Terms::zeroed(), measured, reference)
    }

    /// [`Controller::step`] with the caller's [`Terms`] as the workspace of the dynamics (filled
    /// in place; left holding this step's terms): a cyclic caller keeps one and the step neither
    /// clears nor copies its ~2 KB (f64, N = 7).
    pub fn step_in(
        &self,
        data: &mut Data<S, N>,
        terms: &mut Terms<S, N>,
        measured: &Measured<S, N>,
        reference: &Reference<S, N>,
    ) -> Result<Command<S, N>, LawError> {
        self.step_damped_in(data, terms, measured, reference, None).map(|(c, _)| c)
    }

    /// [`Controller::step_in`], and with `fraction` the drives' share of the velocity gain's
    /// diagonal at the same state ([`Controller::local_damping`]), from the step's own factor of
    /// `J W⁻¹ Jᵀ` (built once for both).
    ///
    /// # Errors
    /// As [`Controller::step_in`] and [`Controller::velocity_gain_diagonal`].
    pub fn step_damped_in(
        &self,
        data: &mut Data<S, N>,
        terms: &mut Terms<S, N>,
        measured: &Measured<S, N>,
        reference: &Reference<S, N>,
        fraction: Option<S>,
    ) -> Result<(Command<S, N>, Option<SVector<S, N>>), LawError> {
        if !inputs_finite(measured, reference, self.law.reads_loads()) {
            return Err(LawError::NonFiniteInput);
        }
        terms.update_with(
            &self.model,
            &self.structure,
            data,
            &measured.q_rad,
            &measured.qd_rad_s,
            self.robustness.as_ref(),
        )?;
        let x_err = pose_error(&data.tip_m, &data.tip_rotation, &reference.position_m, &reference.rotation);
        terms.pinv.build(&self.law, &terms.jacobian, &terms.task.lambda_inv, self.robustness.as_ref())?;
        let terms = &*terms;
        let pinv = &terms.pinv;
        // With the diagonal, Eq 20's null line (where J has one) serves the step too.
        let line = if fraction.is_some() { self.null_line(terms, pinv) } else { None };
        let shape = self.gains.shape();
        let forces = self.impedance_forces(terms, measured, reference, &x_err, &shape);
        let (u, damping) = match &line {
            Some(l) => (gauss_on_line(terms, reference, pinv, l, &forces), pinv.damping),
            None => self.command_with(terms, measured, reference, &forces, pinv)?,
        };
        let local = match fraction {
            Some(f) => Some(self.local_damping_with(terms, pinv, line.as_ref(), &shape, f)?),
            None => None,
        };
        let mut eta = terms.nle_nm;
        if self.compensate_friction {
            eta += friction(&self.model, &measured.qd_rad_s);
        }
        let tau = u + eta;
        if !all_finite(&tau) {
            return Err(LawError::NonFiniteOutput);
        }
        let (torque_nm, saturated) = saturate(&self.model, &tau);
        let command = Command {
            torque_nm,
            saturated,
            u_nm: u,
            eta_nm: eta,
            pose_error: x_err,
            damping,
            mass_damping: terms.mass_damping,
        };
        Ok((command, local))
    }

    /// The law's command u at precomputed terms (the step without η and saturation).
    pub fn command(
        &self,
        terms: &Terms<S, N>,
        measured: &Measured<S, N>,
        reference: &Reference<S, N>,
        x_err: &Vector6<S>,
    ) -> Result<(SVector<S, N>, S), LawError> {
        // The factorisation of A first: it is a chain of dependent divisions, and the impedance
        // forces do not depend on it, so they are computed while it completes.
        let mut pinv = WeightedPinv::zeroed();
        self.factor_task_into(terms, &mut pinv)?;
        let forces = self.impedance_forces(terms, measured, reference, x_err, &self.gains.shape());
        self.command_with(terms, measured, reference, &forces, &pinv)
    }

    /// The impedance forces `f* = B ẋ̃ + K x̃` and `τ* = B_j (q̇ − q̇*) + K_j q̃`; the products with
    /// a diagonal B or B_j (`shape`) entry by entry (the same numbers: the zeros add nothing).
    #[inline(always)]
    fn impedance_forces(
        &self,
        terms: &Terms<S, N>,
        measured: &Measured<S, N>,
        reference: &Reference<S, N>,
        x_err: &Vector6<S>,
        shape: &GainShape,
    ) -> (Vector6<S>, SVector<S, N>) {
        let g = &self.gains;
        let xd_err = mul_vec(&terms.jacobian, &measured.qd_rad_s) - reference.twist;
        let f_star = mul_vec_diagonal_if(&g.damping, &xd_err, shape.damping) + mul_vec(&g.stiffness, x_err);
        let q_err = measured.q_rad - reference.q_rad;
        let qd_err = measured.qd_rad_s - reference.qd_rad_s;
        let tau_star =
            mul_vec_diagonal_if(&g.joint_damping, &qd_err, shape.joint_damping) + mul_vec(&g.joint_stiffness, &q_err);
        (f_star, tau_star)
    }

    /// [`Controller::command`] with `J W⁻¹ Jᵀ` already factored.
    #[inline(always)]
    fn command_with(
        &self,
        terms: &Terms<S, N>,
        measured: &Measured<S, N>,
        reference: &Reference<S, N>,
        (f_star, tau_star): &(Vector6<S>, SVector<S, N>),
        pinv: &WeightedPinv<S, N>,
    ) -> Result<(SVector<S, N>, S), LawError> {
        let (f_star, tau_star) = (*f_star, *tau_star);
        let j = &terms.jacobian;
        let m = &terms.mass;
        match &self.law {
            Law::MinAcceleration => {
                // u = M J⁺ (ẍ* − Λ⁻¹ f* − J̇q̇) − M N M⁻¹ τ*, N s = s − J⁺ J s.
                let s = terms.mass_chol.solve(&tau_star);
                let ns = s - pinv.apply(terms, &(j * s));
                let a = reference.acceleration - terms.task.lambda_inv * f_star - terms.jdot_qd;
                Ok((m * (pinv.apply(terms, &a) - ns), pinv.damping))
            }
            Law::Gauss => {
                // u = Jᵀ [Λ (ẍ* − J̇q̇ + J M⁻¹ τ*) − f*] − τ*  (= −Jᵀf* − JᵀΛJ̇q̇ − N_Mᵀτ* + JᵀΛẍ*).
                let s = terms.mass_chol.solve(&tau_star);
                let lam =
                    pinv.a.solve_by_inverse(&pinv.a_inv, &(reference.acceleration - terms.jdot_qd + mul_vec(j, &s)));
                Ok((tr_mul_vec(j, &(lam - f_star)) - tau_star, pinv.damping))
            }
            Law::LoadSensorFree { .. } => {
                // q̈_c = −s + J_W⁺ (a + J s), a = ẍ* − J̇q̇ − Λ⁻¹ f*, s = M⁻¹ τ*; u = M q̈_c.
                let s = terms.mass_chol.solve(&tau_star);
                let a = reference.acceleration - terms.jdot_qd - terms.task.lambda_inv * f_star;
                Ok((m * (pinv.apply(terms, &(a + j * s)) - s), pinv.damping))
            }
            Law::General { omega, omega_joint, null_space, loads, .. } => {
                let (f, tau) = match loads {
                    Loads::Ignored => (Vector6::zeros(), SVector::zeros()),
                    Loads::AtTool => (measured.wrench, j.transpose() * measured.wrench),
                    Loads::Measured => (measured.wrench, measured.tau_ext_nm),
                };
                let omega_inv_f = match omega {
                    CartesianInertia::Passive => terms.task.lambda_inv * (f - f_star),
                    CartesianInertia::Matrix(om) => {
                        Cholesky::new(om).map_err(|_| LawError::InertiaNotPositiveDefinite)?.solve(&(f - f_star))
                    }
                };
                let a = reference.acceleration + omega_inv_f - terms.jdot_qd;
                let qdd = if *null_space {
                    let s = match omega_joint {
                        JointInertia::Passive => terms.mass_chol.solve(&(tau - tau_star)),
                        JointInertia::Matrix(oj) => Cholesky::new(oj)
                            .map_err(|_| LawError::InertiaNotPositiveDefinite)?
                            .solve(&(tau - tau_star)),
                    };
                    s + pinv.apply(terms, &(a - j * s))
                } else {
                    pinv.apply(terms, &a)
                };
                Ok((m * qdd - tau, pinv.damping))
            }
        }
    }
}

/// Eq 20 where J's null space is a line: `u = Jᵀ [A⁻¹ (ẍ* − J̇q̇) − f*] − N_Mᵀ τ*`, with
/// `N_Mᵀ τ* = M v (vᵀ τ*) / (vᵀ M v)` from the line instead of `τ* − Jᵀ A⁻¹ J M⁻¹ τ*` (the same
/// command: no solve with M, no product with J).
#[inline(always)]
fn gauss_on_line<S: RealField + Copy, const N: usize>(
    terms: &Terms<S, N>,
    reference: &Reference<S, N>,
    pinv: &WeightedPinv<S, N>,
    line: &NullLine<S, N>,
    (f_star, tau_star): &(Vector6<S>, SVector<S, N>),
) -> SVector<S, N> {
    let lam = pinv.a.solve_by_inverse(&pinv.a_inv, &(reference.acceleration - terms.jdot_qd));
    tr_mul_vec(&terms.jacobian, &(lam - f_star)) - line.project_transposed(tau_star)
}

/// Every input the law reads is finite: the state and the references, and the measured wrench and
/// joint torques when `loads` (Eq 12 with loads; the other laws do not read them).
fn inputs_finite<S: RealField + Copy, const N: usize>(m: &Measured<S, N>, r: &Reference<S, N>, loads: bool) -> bool {
    // One sum of every input's `x − x` (see `non_finite_sum`) and one branch.
    let state = (non_finite_sum(&m.q_rad) + non_finite_sum(&m.qd_rad_s))
        + ((non_finite_sum(&r.position_m) + non_finite_sum(&r.rotation))
            + (non_finite_sum(&r.twist) + non_finite_sum(&r.acceleration)))
        + (non_finite_sum(&r.q_rad) + non_finite_sum(&r.qd_rad_s));
    let loads = if loads { non_finite_sum(&m.wrench) + non_finite_sum(&m.tau_ext_nm) } else { S::zero() };
    state + loads == S::zero()
}

/// Clips each torque to `±torque_limit_nm` of its joint; the flags mark the clipped joints.
pub fn saturate<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    tau_nm: &SVector<S, N>,
) -> (SVector<S, N>, [bool; N]) {
    let mut out = *tau_nm;
    let mut flags = [false; N];
    for i in 0..N {
        let lim = model.joints[i].torque_limit_nm.abs();
        if out[i] > lim {
            out[i] = lim;
            flags[i] = true;
        } else if out[i] < -lim {
            out[i] = -lim;
            flags[i] = true;
        }
    }
    (out, flags)
}
