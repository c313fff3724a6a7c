//! The arm's rigid-body dynamics for the simulator: `M q̈ + C q̇ + g + τ_f = τ_a + Jᵀ f`,
//! integrated by fixed-step RK4.
//!
//! Forward dynamics is a Cholesky solve of M ([`armbus_firmware::dynamics::forward_dynamics`]), an
//! algorithm independent of the control laws. [`Plant::advance_held`] applies a torque held
//! constant over a control period, split into as many sub-steps as keep each at or below
//! [`Plant::max_step_s`] (0.1 ms by default: one at 10 kHz, ten at 1 kHz). The external wrench is a
//! function of time, evaluated at every RK4 stage. Each joint with position limits meets a
//! mechanical end stop past them ([`EndStops`]), as a real arm's joints do.

use armbus_firmware::dynamics::forward_dynamics_in;
use armbus_firmware::kinematics::{forward_kinematics, jacobian, Data};
use armbus_firmware::linalg::Cholesky;
use armbus_firmware::model::Model;
use nalgebra::{SVector, Vector3, Vector6};

/// Why the plant could not advance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantError {
    /// M(q) is not positive definite at the state reached.
    SingularMass,
    /// The state became NaN or infinite.
    NonFinite,
}

impl std::fmt::Display for PlantError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlantError::SingularMass => write!(f, "the mass matrix is not positive definite at this state"),
            PlantError::NonFinite => write!(f, "the arm's state diverged (NaN or infinite)"),
        }
    }
}

impl std::error::Error for PlantError {}

/// A spring-damper wall the tool point can push into: the half-space `n · p > offset` is solid;
/// inside it the tool feels `f = −n · max(0, k · depth + c · (n · v))` (it never pulls).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// Unit outward normal of the solid side, world axes.
    pub normal: Vector3<f64>,
    /// Plane offset along the normal, m.
    pub offset_m: f64,
    /// Stiffness, N/m.
    pub stiffness_n_m: f64,
    /// Damping, N·s/m.
    pub damping_n_s_m: f64,
}

impl Wall {
    /// The contact force at tool position `p` and velocity `v` (zero outside the wall).
    pub fn force(&self, p: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let depth = self.normal.dot(p) - self.offset_m;
        if depth <= 0.0 {
            return Vector3::zeros();
        }
        let push = (self.stiffness_n_m * depth + self.damping_n_s_m * self.normal.dot(v)).max(0.0);
        -self.normal * push
    }
}

/// The joints' mechanical end stops: past a position limit a joint meets a stiff, damped stop,
/// `τ = −max(0, k δ + c δ̇)` with δ the depth past the limit (it pushes back, never pulls).
///
/// [`EndStops::sized_for`] gives every joint the same bumper, whatever the arm: natural frequency
/// [`EndStops::NATURAL_FREQUENCY_RAD_S`] (500 rad/s, 80 Hz) and damping ratio 1 for the joint's own
/// inertia `M_jj` at the start pose, `k = M_jj ω²`, `c = 2 M_jj ω`. For the default arm's J2 (M₂₂
/// ≈ 3.3 kg·m² stretched out) that is 8·10⁵ N·m/rad, 0.07 mrad deep under its gravity load.
/// Joints without limits (continuous) have no stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndStops<const N: usize> {
    /// Stiffness per joint, N·m/rad.
    pub stiffness_nm_rad: [f64; N],
    /// Damping per joint, N·m·s/rad.
    pub damping_nm_s_rad: [f64; N],
}

impl<const N: usize> EndStops<N> {
    /// The bumper's natural frequency for the joint's own inertia, rad/s.
    pub const NATURAL_FREQUENCY_RAD_S: f64 = 500.0;
    /// The smallest joint inertia a stop is sized for, kg·m² (a joint that moves next to nothing).
    pub const MIN_INERTIA_KGM2: f64 = 1e-4;

    /// The default stops for `model` at pose `q_rad` (see the type's documentation).
    pub fn sized_for(model: &Model<f64, N>, q_rad: &SVector<f64, N>) -> Self {
        Self::with_frequency(model, q_rad, Self::NATURAL_FREQUENCY_RAD_S)
    }

    /// Stops of natural frequency `w_rad_s` and damping ratio 1 for each joint's own inertia at
    /// pose `q_rad`.
    pub fn with_frequency(model: &Model<f64, N>, q_rad: &SVector<f64, N>, w_rad_s: f64) -> Self {
        let mut data = Data::default();
        forward_kinematics(model, &mut data, q_rad);
        let m = armbus_firmware::dynamics::crba(model, &data);
        let w = w_rad_s;
        let inertia = |j: usize| {
            let i = m[(j, j)];
            if i.is_finite() {
                i.max(Self::MIN_INERTIA_KGM2)
            } else {
                Self::MIN_INERTIA_KGM2
            }
        };
        Self {
            stiffness_nm_rad: core::array::from_fn(|j| inertia(j) * w * w),
            damping_nm_s_rad: core::array::from_fn(|j| 2.0 * inertia(j) * w),
        }
    }

    /// The stops' torque at `q`, `q̇`, or `None` while every joint is inside its limits.
    pub fn torque_nm(
        &self,
        model: &Model<f64, N>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> Option<SVector<f64, N>> {
        let mut tau: Option<SVector<f64, N>> = None;
        for (j, joint) in model.joints.iter().enumerate() {
            let (lo, hi) = joint.position_limits_rad;
            // Depth past the limit and speed into the stop, both positive into it.
            let (depth, into, sign) = if q[j] > hi {
                (q[j] - hi, qd[j], -1.0)
            } else if q[j] < lo {
                (lo - q[j], -qd[j], 1.0)
            } else {
                continue;
            };
            let push = (self.stiffness_nm_rad[j] * depth + self.damping_nm_s_rad[j] * into).max(0.0);
            tau.get_or_insert_with(SVector::zeros)[j] = sign * push;
        }
        tau
    }
}

/// Energy bookkeeping since the plant was made: at any time
/// `kinetic + potential − initial ≈ actuator_work + external_work − friction_loss + end_stop_work`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// Work of the actuator torques, J.
    pub actuator_work_j: f64,
    /// Work of the external wrenches (scripted and wall), J.
    pub external_work_j: f64,
    /// Energy dissipated by the model's joint friction, J.
    pub friction_loss_j: f64,
    /// Work of the joints' end stops, J (≤ 0 once a joint has left its stop: they store and
    /// dissipate, never supply).
    pub end_stop_work_j: f64,
}

/// The simulated arm.
#[derive(Debug, Clone)]
pub struct Plant<const N: usize> {
    /// The arm model.
    pub model: Model<f64, N>,
    data: Data<f64, N>,
    /// The factor of M at the last stage (workspace).
    chol: Cholesky<f64, N>,
    /// Joint positions, rad.
    pub q_rad: SVector<f64, N>,
    /// Joint speeds, rad/s.
    pub qd_rad_s: SVector<f64, N>,
    /// Simulated time, s.
    pub t_s: f64,
    /// Largest RK4 step, s.
    pub max_step_s: f64,
    /// An optional wall the tool can touch.
    pub wall: Option<Wall>,
    /// The joints' end stops (`None`: the joints pass their limits freely).
    pub end_stops: Option<EndStops<N>>,
    /// Work done so far.
    pub energy: Energy,
    /// The last external wrench at the tool (scripted plus wall), for logs.
    pub last_wrench: Vector6<f64>,
}

impl<const N: usize> Plant<N> {
    /// At rest at `q_rad`, time 0, sub-steps of at most 0.1 ms, the end stops
    /// [`EndStops::sized_for`] the arm at `q_rad`.
    pub fn new(model: Model<f64, N>, q_rad: SVector<f64, N>) -> Self {
        Self {
            end_stops: Some(EndStops::sized_for(&model, &q_rad)),
            model,
            data: Data::default(),
            chol: Cholesky::zeroed(),
            q_rad,
            qd_rad_s: SVector::zeros(),
            t_s: 0.0,
            max_step_s: 1e-4,
            wall: None,
            energy: Energy::default(),
            last_wrench: Vector6::zeros(),
        }
    }

    /// `q̈` for actuator torques `tau_nm` and the tool wrench `wrench` (world axes), plus the wall.
    pub fn acceleration(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau_nm: &SVector<f64, N>,
        wrench: &Vector6<f64>,
    ) -> Result<SVector<f64, N>, PlantError> {
        Ok(self.stage(q, qd, tau_nm, wrench)?.0)
    }

    /// `q̈` and the powers (actuator, external, friction, end stops) at one state.
    fn stage(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau_nm: &SVector<f64, N>,
        wrench: &Vector6<f64>,
    ) -> Result<(SVector<f64, N>, [f64; 4]), PlantError> {
        forward_kinematics(&self.model, &mut self.data, q);
        // The Jacobian only when a wrench or a wall acts (most of a free run has neither).
        let jac = (self.wall.is_some() || *wrench != Vector6::zeros()).then(|| jacobian(&self.data));
        let mut w = *wrench;
        if let (Some(wall), Some(jac)) = (&self.wall, &jac) {
            let v = jac * qd;
            let f = wall.force(&self.data.tip_m, &Vector3::new(v[0], v[1], v[2]));
            w[0] += f.x;
            w[1] += f.y;
            w[2] += f.z;
        }
        self.last_wrench = w;
        let ext = jac.map_or_else(SVector::zeros, |j| j.transpose() * w);
        // The end stops only while a joint is past a limit (a free run adds nothing, not even 0).
        let stop = self.end_stops.as_ref().and_then(|s| s.torque_nm(&self.model, q, qd));
        let mut applied = tau_nm + ext;
        if let Some(stop) = &stop {
            applied += stop;
        }
        let qdd = forward_dynamics_in(&self.model, &self.data, &mut self.chol, qd, &applied)
            .map_err(|_| PlantError::SingularMass)?;
        let fric = armbus_firmware::dynamics::friction(&self.model, qd);
        let stop_power = stop.map_or(0.0, |s| s.dot(qd));
        Ok((qdd, [tau_nm.dot(qd), ext.dot(qd), fric.dot(qd), stop_power]))
    }

    /// Kinetic and potential energy at the current state, J.
    pub fn kinetic_potential_j(&mut self) -> (f64, f64) {
        forward_kinematics(&self.model, &mut self.data, &self.q_rad);
        let m = armbus_firmware::dynamics::crba(&self.model, &self.data);
        let kin = 0.5 * (self.qd_rad_s.transpose() * m * self.qd_rad_s)[0];
        let pot: f64 =
            (0..N).map(|i| -self.model.joints[i].body.mass_kg * self.model.gravity_m_s2.dot(&self.data.com_m[i])).sum();
        (kin, pot)
    }

    /// One RK4 step of `dt` with the torque given by `torque(t, q, q̇)` at every stage.
    pub fn step_rk4(
        &mut self,
        dt: f64,
        mut torque: impl FnMut(f64, &SVector<f64, N>, &SVector<f64, N>) -> Result<SVector<f64, N>, PlantError>,
        wrench: &impl Fn(f64) -> Vector6<f64>,
    ) -> Result<(), PlantError> {
        let (t, q, v) = (self.t_s, self.q_rad, self.qd_rad_s);
        let mut acc = |tt: f64, qq: &SVector<f64, N>, vv: &SVector<f64, N>| {
            let tau = torque(tt, qq, vv)?;
            self.stage(qq, vv, &tau, &wrench(tt))
        };
        let h = dt / 2.0;
        let (a1, p1) = acc(t, &q, &v)?;
        let (q2, v2) = (q + v * h, v + a1 * h);
        let (a2, p2) = acc(t + h, &q2, &v2)?;
        let (q3, v3) = (q + v2 * h, v + a2 * h);
        let (a3, p3) = acc(t + h, &q3, &v3)?;
        let (q4, v4) = (q + v3 * dt, v + a3 * dt);
        let (a4, p4) = acc(t + dt, &q4, &v4)?;
        // The works integrate the powers with the same RK4 weights.
        let work = |k: usize| (p1[k] + 2.0 * p2[k] + 2.0 * p3[k] + p4[k]) * dt / 6.0;
        self.energy.actuator_work_j += work(0);
        self.energy.external_work_j += work(1);
        self.energy.friction_loss_j += work(2);
        self.energy.end_stop_work_j += work(3);
        let q_new = q + (v + v2 * 2.0 + v3 * 2.0 + v4) * (dt / 6.0);
        let v_new = v + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (dt / 6.0);
        if !(q_new.iter().chain(v_new.iter()).all(|x| x.is_finite())) {
            return Err(PlantError::NonFinite);
        }
        self.q_rad = q_new;
        self.qd_rad_s = v_new;
        self.t_s = t + dt;
        Ok(())
    }

    /// One step of `dt` with the actuator torque `tau_nm` held, as a drive's local loop holds it
    /// between its ticks: the acceleration at the step's start, integrated exactly for a constant
    /// acceleration (`q += v dt + a dt²/2`, `v += a dt`). One dynamics evaluation a tick; the
    /// arm's own terms (M, C q̇, g) change little over a tick of ≤ 100 µs, the torque not at all.
    ///
    /// # Errors
    /// When the dynamics fail or the state stops being finite.
    pub fn step_held(
        &mut self,
        dt: f64,
        tau_nm: &SVector<f64, N>,
        wrench: &impl Fn(f64) -> Vector6<f64>,
    ) -> Result<(), PlantError> {
        let (q, v) = (self.q_rad, self.qd_rad_s);
        let (a, p) = self.stage(&q, &v, tau_nm, &wrench(self.t_s))?;
        self.commit_held(dt, &q, &v, &a, &p)
    }

    /// The end of a held step of `dt` from `q`, `v` at the constant acceleration `a` (`q += v dt +
    /// a dt²/2`, `v += a dt`), the powers `p` at its start times the step (the torque is held; the
    /// speed moves little).
    fn commit_held(
        &mut self,
        dt: f64,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        a: &SVector<f64, N>,
        p: &[f64; 4],
    ) -> Result<(), PlantError> {
        let q_new = q + v * dt + a * (0.5 * dt * dt);
        let v_new = v + a * dt;
        if !(q_new.iter().chain(v_new.iter()).all(|x| x.is_finite())) {
            return Err(PlantError::NonFinite);
        }
        self.energy.actuator_work_j += p[0] * dt;
        self.energy.external_work_j += p[1] * dt;
        self.energy.friction_loss_j += p[2] * dt;
        self.energy.end_stop_work_j += p[3] * dt;
        self.q_rad = q_new;
        self.qd_rad_s = v_new;
        self.t_s += dt;
        Ok(())
    }

    /// [`Plant::step_held`] with the joints of `locked` held by their brakes: a brake is a
    /// constraint (its joint's acceleration and speed zero), its torque whatever keeps the joint
    /// still, so the free joints move with the arm's dynamics restricted to them
    /// (`M_FF q̈_F = τ_F − h_F`), not as if the braked joints were free and put back after each
    /// step. Every joint locked: nothing moves.
    ///
    /// # Errors
    /// As [`Plant::step_held`]; [`PlantError::SingularMass`] when the mass matrix cannot be
    /// inverted.
    pub fn step_held_locked(
        &mut self,
        dt: f64,
        tau_nm: &SVector<f64, N>,
        wrench: &impl Fn(f64) -> Vector6<f64>,
        locked: &[bool; N],
    ) -> Result<(), PlantError> {
        let held: Vec<usize> = (0..N).filter(|j| locked[*j]).collect();
        if held.is_empty() {
            return self.step_held(dt, tau_nm, wrench);
        }
        if held.len() == N {
            self.qd_rad_s = SVector::zeros();
            self.t_s += dt;
            return Ok(());
        }
        let (q, mut v) = (self.q_rad, self.qd_rad_s);
        for j in &held {
            v[*j] = 0.0;
        }
        let (a0, p) = self.stage(&q, &v, tau_nm, &wrench(self.t_s))?;
        // The brakes' torques Δτ_L with (a0 + M⁻¹ Δτ)_L = 0: (M⁻¹)_LL Δτ_L = −a0_L.
        let m_inv =
            armbus_firmware::dynamics::crba(&self.model, &self.data).try_inverse().ok_or(PlantError::SingularMass)?;
        let n = held.len();
        let block = nalgebra::DMatrix::from_fn(n, n, |r, c| m_inv[(held[r], held[c])]);
        let rhs = nalgebra::DVector::from_fn(n, |r, _| -a0[held[r]]);
        let dtau = block.lu().solve(&rhs).ok_or(PlantError::SingularMass)?;
        let mut a = a0;
        for (c, j) in held.iter().enumerate() {
            a += m_inv.column(*j) * dtau[c];
        }
        for j in &held {
            a[*j] = 0.0;
        }
        // The brakes do no work (their joints do not move).
        self.commit_held(dt, &q, &v, &a, &p)
    }

    /// Number of RK4 sub-steps for a control period.
    pub fn substeps(&self, period_s: f64) -> usize {
        ((period_s / self.max_step_s) - 1e-9).ceil().max(1.0) as usize
    }

    /// Advances one control period with the actuator torque `tau_nm` held constant.
    pub fn advance_held(
        &mut self,
        period_s: f64,
        tau_nm: &SVector<f64, N>,
        wrench: &impl Fn(f64) -> Vector6<f64>,
    ) -> Result<(), PlantError> {
        let n = self.substeps(period_s);
        let dt = period_s / n as f64;
        for _ in 0..n {
            self.step_rk4(dt, |_, _, _| Ok(*tau_nm), wrench)?;
        }
        Ok(())
    }

    /// Tool position and rotation at the current state.
    pub fn tip(&mut self) -> (nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>) {
        armbus_firmware::kinematics::tool_pose(&self.model, &self.q_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn substeps_keep_the_step_at_or_below_a_tenth_of_a_millisecond() {
        let p = Plant::new(Model::<f64, 7>::r2(), SVector::zeros());
        assert_eq!(p.substeps(1e-4), 1);
        assert_eq!(p.substeps(1e-3), 10);
        assert_eq!(p.substeps(2.5e-4), 3);
    }

    /// The bookkeeping closes: with the Gauss law holding the arm, a 20 N push, a wall it is pushed
    /// into and joint friction, `ΔE = W_actuators + W_external − friction loss`.
    #[test]
    fn energy_balance_with_control_contact_and_friction() {
        use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference};
        let mut model = Model::<f64, 7>::r2();
        for j in &mut model.joints {
            j.friction.viscous_nm_s_rad = 0.05;
        }
        let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
        let ctl = Controller::new(model, Law::Gauss, Gains::paper_sim2());
        let reference = Reference::hold(&model, &mut Data::default(), &q0);
        let mut p = Plant::new(model, q0);
        p.wall = Some(Wall {
            normal: Vector3::new(0.0, 0.0, 1.0),
            offset_m: 0.05,
            stiffness_n_m: 2000.0,
            damping_n_s_m: 5.0,
        });
        let (k0, u0) = p.kinetic_potential_j();
        let push = |t: f64| if t >= 0.05 { Vector6::new(0.0, 0.0, 20.0, 0.0, 0.0, 0.0) } else { Vector6::zeros() };
        let mut data = Data::default();
        let mut touched = false;
        for k in 0..5000 {
            p.t_s = k as f64 * 1e-4;
            let cmd = ctl.step(&mut data, &Measured::state(p.q_rad, p.qd_rad_s), &reference).unwrap();
            p.advance_held(1e-4, &cmd.torque_nm, &push).unwrap();
            touched |= p.last_wrench[2] < 20.0 - 1e-9 && p.t_s > 0.06;
        }
        let (k1, u1) = p.kinetic_potential_j();
        let e = p.energy;
        let lhs = (k1 + u1) - (k0 + u0);
        let rhs = e.actuator_work_j + e.external_work_j - e.friction_loss_j;
        let scale = e.actuator_work_j.abs() + e.external_work_j.abs() + e.friction_loss_j.abs();
        assert!(touched, "the tool reached the wall");
        assert!(e.friction_loss_j > 0.0);
        eprintln!(
            "energy books with control, contact and friction: off by {:.1e} relative",
            (lhs - rhs).abs() / scale.max(1.0)
        );
        assert!((lhs - rhs).abs() < 1e-6 * scale.max(1.0), "ΔE {lhs} vs work {rhs} ({e:?})");
        let (tip, _) = p.tip();
        assert!(tip.z > 0.05 && tip.z < 0.06, "held at the wall: {tip:?}");
    }

    /// The OpenArm v1.0 arm (7 joints, real position limits), gravity on.
    fn openarm() -> Model<f64, 7> {
        let chain = crate::formats::urdf::load_str(
            include_str!("../../arms/openarm/openarm_v10_arm.urdf"),
            Some("openarm_tool"),
            &[],
        )
        .unwrap();
        chain.model::<7>(Vector3::new(0.0, 0.0, -9.81)).unwrap()
    }

    /// An arm let go with no torque at all falls onto its end stops (as it would with a dead
    /// drive): frictionless, it hits them at full speed; with viscous friction it creeps onto
    /// them. Either way no joint goes more than a few degrees past a limit, the stops take energy
    /// out, and the books close with their work.
    #[test]
    fn a_falling_arm_is_caught_by_its_end_stops() {
        for viscous in [0.0, 2.0] {
            let mut model = openarm();
            for j in &mut model.joints {
                j.friction.viscous_nm_s_rad = viscous;
            }
            let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.2, 0.0, 0.3, 0.0, 0.0, 0.0]);
            let mut p = Plant::new(model, q0);
            let (k0, u0) = p.kinetic_potential_j();
            let zero = SVector::zeros();
            let past = |p: &Plant<7>| {
                (0..7)
                    .map(|j| {
                        let (lo, hi) = p.model.joints[j].position_limits_rad;
                        (p.q_rad[j] - hi).max(lo - p.q_rad[j]).max(0.0)
                    })
                    .fold(0.0, f64::max)
            };
            let (mut deepest_rad, mut fastest_rad_s) = (0.0_f64, 0.0_f64);
            for _ in 0..4000 {
                p.advance_held(1e-3, &zero, &|_| Vector6::zeros()).unwrap();
                deepest_rad = deepest_rad.max(past(&p));
                fastest_rad_s = fastest_rad_s.max(p.qd_rad_s.amax());
            }
            eprintln!(
                "OpenArm let go, viscous friction {viscous} N·m·s/rad: up to {fastest_rad_s:.1} rad/s, \
                 deepest {:.2} mrad past a limit",
                deepest_rad * 1e3
            );
            assert!(p.energy.end_stop_work_j < 0.0, "the arm reached a stop and the stop took energy out");
            assert!(deepest_rad < 0.05, "no joint goes far past its limit: {deepest_rad} rad");
            let (k1, u1) = p.kinetic_potential_j();
            let e = p.energy;
            let lhs = (k1 + u1) - (k0 + u0);
            let rhs = e.actuator_work_j + e.external_work_j - e.friction_loss_j + e.end_stop_work_j;
            let scale = e.friction_loss_j.abs() + e.end_stop_work_j.abs() + lhs.abs();
            // Within 1 %: the stop's damper switches on at contact, a kink RK4 steps across.
            assert!((lhs - rhs).abs() < 1e-2 * scale.max(1.0), "ΔE {lhs} vs work {rhs} ({e:?})");
        }
    }

    /// A joint pressed into its stop with a steady torque sits at the depth `τ / k`; the stop
    /// pushes only while the joint is past the limit, and never pulls it back in.
    #[test]
    fn the_stop_pushes_back_in_proportion_and_never_pulls() {
        let model = openarm();
        let stops = EndStops::sized_for(&model, &SVector::zeros());
        let (_, hi) = model.joints[3].position_limits_rad;
        let mut q = SVector::<f64, 7>::zeros();
        let qd = SVector::zeros();
        assert_eq!(stops.torque_nm(&model, &q, &qd), None, "inside the limits: no stop");
        q[3] = hi + 1e-3;
        let tau = stops.torque_nm(&model, &q, &qd).unwrap();
        assert!((tau[3] + stops.stiffness_nm_rad[3] * 1e-3).abs() < 1e-9, "{tau:?}");
        assert_eq!(tau.iter().filter(|t| **t != 0.0).count(), 1, "only the joint past its limit");
        // Leaving the stop fast: the damper would pull; the stop lets go instead.
        let mut leaving = SVector::<f64, 7>::zeros();
        leaving[3] = -10.0;
        assert_eq!(stops.torque_nm(&model, &q, &leaving).unwrap()[3], 0.0);
        // The default arm's J2, stretched out: stiff enough to hold its gravity load within 1 mrad.
        let r2 = Model::<f64, 7>::r2();
        let s2 = EndStops::sized_for(&r2, &SVector::zeros());
        assert!(s2.stiffness_nm_rad[1] > 59.0 / 1e-3, "{:?}", s2.stiffness_nm_rad);
        assert!(s2.stiffness_nm_rad.iter().chain(&s2.damping_nm_s_rad).all(|x| x.is_finite() && *x > 0.0));
    }

    #[test]
    fn wall_pushes_only_inside_and_never_pulls() {
        let w = Wall { normal: Vector3::new(1.0, 0.0, 0.0), offset_m: 0.5, stiffness_n_m: 1000.0, damping_n_s_m: 10.0 };
        assert_eq!(w.force(&Vector3::new(0.4, 0.0, 0.0), &Vector3::new(1.0, 0.0, 0.0)), Vector3::zeros());
        assert!(
            (w.force(&Vector3::new(0.51, 0.0, 0.0), &Vector3::zeros()) - Vector3::new(-10.0, 0.0, 0.0)).norm() < 1e-9
        );
        // Leaving fast: the damper would pull; the contact force is clamped at zero.
        assert_eq!(w.force(&Vector3::new(0.501, 0.0, 0.0), &Vector3::new(-5.0, 0.0, 0.0)), Vector3::zeros());
    }

    #[test]
    fn free_fall_conserves_energy() {
        let model = Model::<f64, 7>::r2();
        let q0 = SVector::<f64, 7>::from_column_slice(&[0.3, 0.2, -0.4, 1.2, 0.5, -0.3, 0.2]);
        let mut p = Plant::new(model, q0);
        // The integrator alone: the wrist spins past ±2π within the half second.
        p.end_stops = None;
        let energy = |p: &mut Plant<7>| {
            let (k, u) = p.kinetic_potential_j();
            k + u
        };
        let e0 = energy(&mut p);
        let zero = SVector::zeros();
        for _ in 0..500 {
            p.advance_held(1e-3, &zero, &|_| Vector6::zeros()).unwrap();
        }
        let e1 = energy(&mut p);
        eprintln!(
            "free fall, 0.5 s of RK4 at 0.1 ms: energy drift {:.1e} relative",
            (e1 - e0).abs() / e0.abs().max(1.0)
        );
        assert!(p.qd_rad_s.norm() > 1.0, "the arm fell");
        assert!((e1 - e0).abs() < 1e-6 * e0.abs().max(1.0), "{e0} → {e1}");
    }
}
