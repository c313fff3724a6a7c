//! Speed of the kinematics, the dynamics and the full control step on the default 7-joint arm,
//! f64 and f32. `cargo bench -p armbus-firmware --bench control_step`; `bench/pinocchio/run.sh`
//! runs pinocchio's C++ on the same URDF in the same session and prints the ratio.
//!
//! Each iteration evaluates one state out of 64 pseudo-random ones (so caches and branch
//! predictors see varying data), through `black_box`.

use std::hint::black_box;

use armbus_firmware::dynamics::{crba, nonlinear_effects};
use armbus_firmware::kinematics::{forward_kinematics, jacobian, jdot_qd, Data};
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference, Terms};
use armbus_firmware::linalg::Cholesky;
use armbus_firmware::model::Model;
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{RealField, SVector};

#[path = "../examples/common/states.rs"]
mod states;
use states::states;

fn bench_scalar<S: RealField + Copy>(c: &mut Criterion, tag: &str) {
    let model = Model::<S, 7>::r2();
    let xs = states::<S>();
    let mut data = Data::<S, 7>::default();
    let mut k = 0usize;
    let mut pick = move || {
        k = (k + 1) & 63;
        k
    };
    c.bench_function(&format!("{tag}/fk_jacobian"), |b| {
        b.iter(|| {
            let (q, _) = &xs[pick()];
            forward_kinematics(&model, &mut data, black_box(q));
            black_box(jacobian(&data))
        })
    });
    forward_kinematics(&model, &mut data, &xs[0].0);
    c.bench_function(&format!("{tag}/jdot_qd"), |b| b.iter(|| black_box(jdot_qd(&data, black_box(&xs[pick()].1)))));
    c.bench_function(&format!("{tag}/crba"), |b| b.iter(|| black_box(crba(&model, black_box(&data)))));
    c.bench_function(&format!("{tag}/rnea_nle"), |b| {
        b.iter(|| black_box(nonlinear_effects(&model, black_box(&data), black_box(&xs[pick()].1))))
    });
    let m = crba(&model, &data);
    c.bench_function(&format!("{tag}/cholesky_m"), |b| b.iter(|| black_box(Cholesky::new(black_box(&m)))));
    let q0 = SVector::<S, 7>::from_column_slice(
        &[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0].map(nalgebra::convert),
    );
    let reference = Reference::hold(&model, &mut data, &q0);
    // The step as the runtime runs it: `step_in` with the cycle's kept `Terms` (pinocchio's calls
    // likewise reuse one `Data`).
    let mut terms = Terms::zeroed();
    for (name, law) in [("eq19_step", Law::MinAcceleration), ("eq20_step", Law::Gauss)] {
        let ctl = Controller::new(model, law, Gains::paper_sim2());
        c.bench_function(&format!("{tag}/{name}"), |b| {
            b.iter(|| {
                let (q, qd) = xs[pick()];
                black_box(ctl.step_in(&mut data, &mut terms, &Measured::state(black_box(q), black_box(qd)), &reference))
            })
        });
    }
}

fn benches(c: &mut Criterion) {
    bench_scalar::<f64>(c, "f64");
    bench_scalar::<f32>(c, "f32");
}

criterion_group!(benches_group, benches);
criterion_main!(benches_group);
