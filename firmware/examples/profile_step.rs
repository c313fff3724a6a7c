//! Runs the Eq 20 / Eq 19 step (or, with `damped`, Eq 20 with its velocity-gain diagonal) N times
//! over the 64 states in turn, as `step_timing` and pinocchio's side do, for a profiler or an
//! instruction count (`valgrind --tool=callgrind`, `bench/pinocchio/instructions.sh`):
//! `profile_step N [eq20|eq19|damped]`.
use std::hint::black_box;

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference, Terms};
use armbus_firmware::model::Model;
use nalgebra::SVector;

#[path = "common/states.rs"]
mod states;

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let mode = std::env::args().nth(2);
    let gauss = mode.as_deref() != Some("eq19");
    // `damped`: Eq 20 with the diagonal of its velocity gain (`step_damped_in`).
    let damped = mode.as_deref() == Some("damped");
    let model = Model::<f64, 7>::r2();
    let mut data = Data::<f64, 7>::default();
    let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let reference = Reference::hold(&model, &mut data, &q0);
    let law = if gauss { Law::Gauss } else { Law::MinAcceleration };
    let ctl = Controller::new(model, law, Gains::paper_sim2());
    let xs = states::states::<f64>();
    let mut sink = 0.0;
    let mut terms = Terms::zeroed();
    for i in 0..n {
        let (q, qd) = xs[i & 63];
        let m = Measured::state(black_box(q), black_box(qd));
        if damped {
            if let Ok((c, Some(d))) = ctl.step_damped_in(&mut data, &mut terms, &m, &reference, Some(1.0)) {
                sink += c.torque_nm[0] + d[0];
            }
        } else if let Ok(c) = ctl.step_in(&mut data, &mut terms, &m, &reference) {
            sink += c.torque_nm[0];
        }
    }
    println!("{sink}");
}
