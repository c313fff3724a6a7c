//! Runs the Eq 20 / Eq 19 step in a loop for a profiler (`valgrind --tool=callgrind`).
use std::hint::black_box;

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference, Terms};
use armbus_firmware::model::Model;
use nalgebra::SVector;

#[path = "common/states.rs"]
mod states;

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let gauss = std::env::args().nth(2).as_deref() != Some("eq19");
    let model = Model::<f64, 7>::r2();
    let mut data = Data::<f64, 7>::default();
    let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let reference = Reference::hold(&model, &mut data, &q0);
    let law = if gauss { Law::Gauss } else { Law::MinAcceleration };
    let ctl = Controller::new(model, law, Gains::paper_sim2());
    let mut next = states::uniform();
    let mut sink = 0.0;
    let mut terms = Terms::zeroed();
    for _ in 0..n {
        let (q, qd) = states::state::<f64>(&mut next);
        if let Ok(c) = ctl.step_in(&mut data, &mut terms, &Measured::state(black_box(q), black_box(qd)), &reference) {
            sink += c.torque_nm[0];
        }
    }
    println!("{sink}");
}
