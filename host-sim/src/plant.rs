//! The arm's rigid-body dynamics for the simulator: `M q̈ + C q̇ + g + τ_f = τ_a + Jᵀ f`,
//! integrated by fixed-step RK4.
//!
//! Forward dynamics is a Cholesky solve of M ([`armbus_firmware::dynamics::forward_dynamics`]), an
//! algorithm independent of the control laws. [`Plant::advance_held`] applies a torque held
//! constant over a control period, split into as many sub-steps as keep each at or below
//! [`Plant::max_step_s`] (0.1 ms by default: one at 10 kHz, ten at 1 kHz). The external wrench is a
//! function of time, evaluated at every RK4 stage.

use armbus_firmware::dynamics::forward_dynamics;
use armbus_firmware::kinematics::{forward_kinematics, jacobian, Data};
use armbus_firmware::model::Model;
use nalgebra::{SVector, Vector6};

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

/// The simulated arm.
#[derive(Debug, Clone)]
pub struct Plant<const N: usize> {
    /// The arm model.
    pub model: Model<f64, N>,
    data: Data<f64, N>,
    /// Joint positions, rad.
    pub q_rad: SVector<f64, N>,
    /// Joint speeds, rad/s.
    pub qd_rad_s: SVector<f64, N>,
    /// Simulated time, s.
    pub t_s: f64,
    /// Largest RK4 step, s.
    pub max_step_s: f64,
}

impl<const N: usize> Plant<N> {
    /// At rest at `q_rad`, time 0, sub-steps of at most 0.1 ms.
    pub fn new(model: Model<f64, N>, q_rad: SVector<f64, N>) -> Self {
        Self { model, data: Data::default(), q_rad, qd_rad_s: SVector::zeros(), t_s: 0.0, max_step_s: 1e-4 }
    }

    /// `q̈` for actuator torques `tau_nm` and the tool wrench `wrench` (world axes).
    pub fn acceleration(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau_nm: &SVector<f64, N>,
        wrench: &Vector6<f64>,
    ) -> Result<SVector<f64, N>, PlantError> {
        forward_kinematics(&self.model, &mut self.data, q);
        let ext = jacobian(&self.data).transpose() * wrench;
        forward_dynamics(&self.model, &self.data, qd, &(tau_nm + ext)).map_err(|_| PlantError::SingularMass)
    }

    /// One RK4 step of `dt` with the torque given by `torque(t, q, q̇)` at every stage.
    pub fn step_rk4(
        &mut self,
        dt: f64,
        mut torque: impl FnMut(f64, &SVector<f64, N>, &SVector<f64, N>) -> Result<SVector<f64, N>, PlantError>,
        wrench: &impl Fn(f64) -> Vector6<f64>,
    ) -> Result<(), PlantError> {
        let (t, q, v) = (self.t_s, self.q_rad, self.qd_rad_s);
        let mut acc = |tt: f64, qq: &SVector<f64, N>, vv: &SVector<f64, N>| -> Result<SVector<f64, N>, PlantError> {
            let tau = torque(tt, qq, vv)?;
            self.acceleration(qq, vv, &tau, &wrench(tt))
        };
        let h = dt / 2.0;
        let a1 = acc(t, &q, &v)?;
        let (q2, v2) = (q + v * h, v + a1 * h);
        let a2 = acc(t + h, &q2, &v2)?;
        let (q3, v3) = (q + v2 * h, v + a2 * h);
        let a3 = acc(t + h, &q3, &v3)?;
        let (q4, v4) = (q + v3 * dt, v + a3 * dt);
        let a4 = acc(t + dt, &q4, &v4)?;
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
        forward_kinematics(&self.model, &mut self.data, &self.q_rad);
        (self.data.tip_m, self.data.tip_rotation)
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

    #[test]
    fn free_fall_conserves_energy() {
        use armbus_firmware::dynamics::crba;
        let model = Model::<f64, 7>::r2();
        let q0 = SVector::<f64, 7>::from_column_slice(&[0.3, 0.2, -0.4, 1.2, 0.5, -0.3, 0.2]);
        let mut p = Plant::new(model, q0);
        let energy = |p: &mut Plant<7>| {
            let mut d = Data::default();
            forward_kinematics(&p.model, &mut d, &p.q_rad);
            let m = crba(&p.model, &d);
            let kin = 0.5 * (p.qd_rad_s.transpose() * m * p.qd_rad_s)[0];
            let pot: f64 =
                (0..7).map(|i| -p.model.joints[i].body.mass_kg * p.model.gravity_m_s2.dot(&d.com_m[i])).sum();
            kin + pot
        };
        let e0 = energy(&mut p);
        let zero = SVector::zeros();
        for _ in 0..500 {
            p.advance_held(1e-3, &zero, &|_| Vector6::zeros()).unwrap();
        }
        let e1 = energy(&mut p);
        assert!(p.qd_rad_s.norm() > 1.0, "the arm fell");
        assert!((e1 - e0).abs() < 1e-6 * e0.abs().max(1.0), "{e0} → {e1}");
    }
}
