//! The Eq 20 and Eq 19 control steps (and Eq 20 with its velocity-gain diagonal) timed the way `bench/pinocchio/pinocchio_bench.cpp` times
//! pinocchio's four calls: the same 64 states in turn, 200 000 calls of warm-up, then the median
//! of 51 batches of 20 000 calls, in ns per call. `bench/pinocchio/run.sh` alternates this with the
//! C++ in rounds, so that both sides see the same machine. Prints one JSON line.
//!
//! `cargo run --release -p armbus-firmware --example step_timing`
use std::hint::black_box;

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference, Terms};
use armbus_firmware::model::Model;
use nalgebra::SVector;

#[path = "common/states.rs"]
mod states;
#[path = "common/timing.rs"]
mod timing;
use timing::median_ns;

fn main() {
    let model = Model::<f64, 7>::r2();
    let xs = states::states::<f64>();
    let mut data = Data::<f64, 7>::default();
    let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let reference = Reference::hold(&model, &mut data, &q0);
    let mut terms = Terms::zeroed();
    let mut sink = 0.0;
    let mut ns = Vec::new();
    for law in [Law::Gauss, Law::MinAcceleration] {
        let ctl = Controller::new(model, law, Gains::paper_sim2());
        let mut step = |i: usize| {
            let (q, qd) = xs[i & 63];
            let m = Measured::state(black_box(q), black_box(qd));
            if let Ok(c) = ctl.step_in(&mut data, &mut terms, &m, &reference) {
                sink += c.torque_nm[0];
            }
        };
        for i in 0..200_000 {
            step(i);
        }
        ns.push(median_ns(step, 20_000, 51));
    }
    // Eq 20 with the diagonal of its velocity gain (what a drive-local damping loop takes, issue 17).
    let ctl = Controller::new(model, Law::Gauss, Gains::paper_sim2());
    let mut step_with_diagonal = |i: usize| {
        let (q, qd) = xs[i & 63];
        let m = Measured::state(black_box(q), black_box(qd));
        // As the master runs it: one factor of J W⁻¹ Jᵀ for the step and the diagonal.
        if let Ok((c, Some(d))) = ctl.step_damped_in(&mut data, &mut terms, &m, &reference, Some(1.0)) {
            sink += c.torque_nm[0] + d[0];
        }
    };
    for i in 0..200_000 {
        step_with_diagonal(i);
    }
    ns.push(median_ns(step_with_diagonal, 20_000, 51));
    println!(
        "{{\"eq20_step_ns\": {:.1}, \"eq19_step_ns\": {:.1}, \"eq20_step_with_diagonal_ns\": {:.1}, \"sink\": {sink}}}",
        ns[0], ns[1], ns[2]
    );
}
