//! Where the Eq 20 step's time goes: the parts of `Terms::update` timed cumulatively (each level
//! runs every part before it too), then the pose error, the factor of `A = Λ⁻¹` with its unit
//! inverse, the step and the step with its velocity-gain diagonal. The same states and method as
//! `step_timing` (the median of 31 batches of 20 000 calls after 100 000 of warm-up), ns per call;
//! a part's cost is the difference from the level before. The parts overlap in the processor, so
//! the differences are what each adds, not what it costs alone.
//!
//! `cargo run --release -p armbus-firmware --example part_timing` (pin it to one CPU with
//! `taskset -c 0` on a shared machine).
use std::hint::black_box;

use armbus_firmware::dynamics::{crba_in, nonlinear_effects_and_jdot_qd, TaskInertia};
use armbus_firmware::kinematics::{forward_kinematics, jacobian_in, Data};
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference, Terms};
use armbus_firmware::linalg::{default_tolerance, Cholesky, UnitInverse};
use armbus_firmware::model::Model;
use armbus_firmware::pose::pose_error;
use nalgebra::{SMatrix, SVector};

#[path = "common/states.rs"]
mod states;
#[path = "common/timing.rs"]
mod timing;
use timing::median_ns;

/// The cumulative levels, in order.
const LEVELS: [&str; 12] = [
    "forward kinematics",
    "+ Jacobian",
    "+ CRBA",
    "+ M's factor",
    "+ M's quick eigenvalue bound",
    "+ Λ⁻¹ (and X̃)",
    "+ Newton–Euler",
    "Terms::update (all of the above, with its robustness)",
    "+ pose error",
    "+ A's factor and unit inverse",
    "Eq 20 step",
    "Eq 20 step with its velocity-gain diagonal",
];

fn main() {
    let model = Model::<f64, 7>::r2();
    let xs = states::states::<f64>();
    let mut data = Data::<f64, 7>::default();
    let mut jac = SMatrix::<f64, 6, 7>::zeros();
    let mut m = SMatrix::<f64, 7, 7>::zeros();
    let mut chol = Cholesky::<f64, 7>::zeroed();
    let mut task = TaskInertia::zeroed();
    let mut rows = [[0.0; 6]; 7];
    let mut a = Cholesky::<f64, 6>::zeroed();
    let mut a_inv = UnitInverse::<f64, 6>::zeroed();
    let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let reference = Reference::hold(&model, &mut data, &q0);
    let ctl = Controller::new(model, Law::Gauss, Gains::paper_sim2());
    let mut terms = Terms::zeroed();
    let mut sink = 0.0;
    for (level, name) in LEVELS.iter().enumerate() {
        let mut part = |i: usize| {
            let (q, qd) = xs[i & 63];
            let (q, qd) = (black_box(q), black_box(qd));
            match level {
                0..=6 => {
                    forward_kinematics(&model, &mut data, &q);
                    sink += data.tip_m.x;
                    if level >= 1 {
                        jacobian_in(&data, &mut jac);
                        sink += jac[(0, 3)];
                    }
                    if level >= 2 {
                        crba_in(&model, &data, &mut m);
                        sink += m[(1, 1)];
                    }
                    if level >= 3 && chol.factor(&m, default_tolerance()).is_ok() {
                        sink += chol.pivots()[6];
                    }
                    if level >= 4 {
                        sink += chol.smallest_eigenvalue_quick_bound();
                    }
                    if level >= 5 {
                        task.update_keeping_rows(&chol, &jac, &mut rows);
                        sink += task.lambda_inv[(5, 5)];
                    }
                    if level >= 6 {
                        let (nle, jdqd) = nonlinear_effects_and_jdot_qd(&model, &data, &qd);
                        sink += nle[0] + jdqd[0];
                    }
                }
                7..=9 => {
                    if terms.update(&model, &mut data, &q, &qd, ctl.robustness.as_ref()).is_ok() {
                        sink += terms.mass[(0, 0)];
                    }
                    if level >= 8 {
                        let e = pose_error(&data.tip_m, &data.tip_rotation, &reference.position_m, &reference.rotation);
                        sink += e[3];
                    }
                    if level >= 9 && a.factor(&terms.task.lambda_inv, default_tolerance()).is_ok() {
                        sink += a.invert_unit(&mut a_inv);
                    }
                }
                10 => {
                    if let Ok(c) = ctl.step_in(&mut data, &mut terms, &Measured::state(q, qd), &reference) {
                        sink += c.torque_nm[0];
                    }
                }
                _ => {
                    let measured = Measured::state(q, qd);
                    if let Ok((c, Some(d))) =
                        ctl.step_damped_in(&mut data, &mut terms, &measured, &reference, Some(1.0))
                    {
                        sink += c.torque_nm[0] + d[0];
                    }
                }
            }
        };
        for i in 0..100_000 {
            part(i);
        }
        let ns = median_ns(part, 20_000, 31);
        println!("{ns:7.1} ns  {name}");
    }
    println!("(sink {sink})");
}
