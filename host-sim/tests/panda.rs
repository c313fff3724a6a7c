//! A second robot, so nothing is tuned to the default arm: the Franka Panda of example-robot-data
//! (fingers fixed, tip `panda_hand_tcp`) loaded from its URDF, against pinocchio 4.1 values
//! (`tests/data/panda/panda_reference.json`, made by `generate.py` beside it): kinematics, dynamics,
//! Λ, forward dynamics and the outputs of Eq 19 and Eq 20, ≤ 1e-9 relative in f64.

use armbus_firmware::dynamics::{coriolis, crba, forward_dynamics, gravity, TaskInertia};
use armbus_firmware::kinematics::{forward_kinematics, jacobian, jdot_qd, Data};
use armbus_firmware::law::{pose_error, Controller, Gains, Law, Measured, Reference};
use armbus_firmware::linalg::Cholesky;
use armbus_firmware::model::{Friction, Model};
use armbus_sim::formats::urdf;
use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3};
use serde_json::Value;

fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("not numeric: {other}"),
    }
}

fn check(what: &str, ours: &[f64], theirs: &Value, tol: f64) {
    let b = flat(theirs);
    assert_eq!(ours.len(), b.len(), "{what}");
    let scale = b.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    for (k, (x, y)) in ours.iter().zip(&b).enumerate() {
        assert!((x - y).abs() <= tol * scale, "{what}[{k}]: {x} vs {y}");
    }
}

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

fn panda() -> Model<f64, 7> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/panda");
    let fingers = ["panda_finger_joint1".to_string(), "panda_finger_joint2".to_string()];
    let chain =
        urdf::load(std::path::Path::new(&format!("{dir}/panda.urdf")), Some("panda_hand_tcp"), &fingers).unwrap();
    assert_eq!(chain.joint_names, (1..=7).map(|i| format!("panda_joint{i}")).collect::<Vec<_>>());
    // The URDF's joint damping (0.003 N·m·s/rad) is read as viscous friction...
    assert!((chain.joints[0].friction.viscous_nm_s_rad - 0.003).abs() < 1e-15);
    assert_eq!(chain.joints[0].torque_limit_nm, 87.0);
    let mut model = chain.model::<7>(Vector3::new(0.0, 0.0, -9.81)).unwrap();
    // ... which pinocchio's model does not carry: compare without it.
    for j in &mut model.joints {
        j.friction = Friction::none();
    }
    model
}

#[test]
fn panda_matches_pinocchio() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/panda/panda_reference.json");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let model = panda();
    let mut data = Data::default();
    let v7 = |v: &Value| SVector::<f64, 7>::from_column_slice(&flat(v));
    let q_ref = v7(&r["q_ref"]);
    let mut reference = Reference::hold(&model, &mut data, &q_ref);
    check("p_ref", reference.position_m.as_slice(), &r["p_ref"], 1e-12);
    reference.rotation = Matrix3::from_row_slice(&flat(&r["R_ref"]));
    let gains = Gains::<f64, 7> {
        stiffness: Matrix6::identity() * 200.0,
        damping: Matrix6::identity() * 80.0,
        joint_stiffness: SMatrix::identity() * 20.0,
        joint_damping: SMatrix::identity() * 2.0,
    };
    let tol = 1e-9;
    let cases = r["cases"].as_array().unwrap();
    for c in cases {
        let name = c["name"].as_str().unwrap();
        let (q, qd) = (v7(&c["q"]), v7(&c["qd"]));
        forward_kinematics(&model, &mut data, &q);
        check(&format!("{name} tip_position"), data.tip_m.as_slice(), &c["tip_position"], tol);
        check(&format!("{name} tip_rotation"), &rows(&data.tip_rotation), &c["tip_rotation"], tol);
        let j = jacobian(&data);
        check(&format!("{name} J"), &rows(&j), &c["J"], tol);
        check(&format!("{name} Jdot_qd"), jdot_qd(&data, &qd).as_slice(), &c["Jdot_qd"], tol);
        let m = crba(&model, &data);
        check(&format!("{name} M"), &rows(&m), &c["M"], tol);
        check(&format!("{name} Cqd"), coriolis(&model, &data, &qd).as_slice(), &c["Cqd"], tol);
        check(&format!("{name} g"), gravity(&model, &data).as_slice(), &c["g"], tol);
        let lam = TaskInertia::new(&Cholesky::new(&m).unwrap(), &j).lambda().unwrap();
        check(&format!("{name} Lambda"), &rows(&lam), &c["Lambda"], tol);
        let qdd = forward_dynamics(&model, &data, &qd, &v7(&c["tau_test"])).unwrap();
        check(&format!("{name} qdd_aba"), qdd.as_slice(), &c["qdd_aba"], tol);
        let x = pose_error(&data.tip_m, &data.tip_rotation, &reference.position_m, &reference.rotation);
        check(&format!("{name} pose_error"), x.as_slice(), &c["pose_error"], tol);
        for (key, law) in [("eq19", Law::MinAcceleration), ("eq20", Law::Gauss)] {
            let mut ctl = Controller::new(model, law, gains);
            ctl.robustness = None;
            let out = ctl.step(&mut data, &Measured::state(q, qd), &reference).unwrap();
            check(&format!("{name} {key}"), out.u_nm.as_slice(), &c["u"][key], tol);
        }
    }
    assert_eq!(cases.len(), 7);
}
