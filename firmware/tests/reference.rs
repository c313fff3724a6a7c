//! Kinematics and dynamics of the default arm against pinocchio 4.1
//! (`tests/data/r2-arm/dynamics_reference.json`, a copy of `../shared/r2-arm/`): ≤ 1e-9 relative in f64, ≤ 1e-4 relative in f32.

use armbus_firmware::dynamics::{coriolis, crba, gravity};
use armbus_firmware::kinematics::{forward_kinematics, jacobian, jdot_qd, Data};
use armbus_firmware::model::Model;
use nalgebra::{RealField, SVector};

mod common;
use common::{check, flat, reference};

fn run<S: RealField + Copy + Into<f64>>(tol: f64) -> usize {
    let r = reference();
    let model = Model::<S, 7>::r2();
    let mut data = Data::<S, 7>::default();
    let mut n = 0;
    for c in r["models"]["r2_arm"]["cases"].as_array().unwrap() {
        let name = c["name"].as_str().unwrap();
        let q = SVector::<S, 7>::from_iterator(flat(&c["q"]).into_iter().map(nalgebra::convert));
        let qd = SVector::<S, 7>::from_iterator(flat(&c["qd"]).into_iter().map(nalgebra::convert));
        forward_kinematics(&model, &mut data, &q);
        let to = |xs: &[S]| xs.iter().map(|x| (*x).into()).collect::<Vec<f64>>();
        check("tip_position", name, &to(data.tip_m.as_slice()), &flat(&c["tip_position"]), tol);
        let rot_rows = to(data.tip_rotation.transpose().as_slice());
        check("tip_rotation", name, &rot_rows, &flat(&c["tip_rotation"]), tol);
        let jac = jacobian(&data);
        check("J", name, &to(jac.transpose().as_slice()), &flat(&c["J"]), tol);
        check("Jdot_qd", name, &to(jdot_qd(&data, &qd).as_slice()), &flat(&c["Jdot_qd"]), tol);
        let m = crba(&model, &data);
        check("M", name, &to(m.transpose().as_slice()), &flat(&c["M"]), tol);
        check("Cqd", name, &to(coriolis(&model, &data, &qd).as_slice()), &flat(&c["Cqd"]), tol);
        check("g", name, &to(gravity(&model, &data).as_slice()), &flat(&c["g"]), tol);
        n += 1;
    }
    n
}

#[test]
fn matches_pinocchio_f64() {
    assert_eq!(run::<f64>(1e-9), 8);
}

#[test]
fn matches_pinocchio_f32() {
    assert_eq!(run::<f32>(1e-4), 8);
}
