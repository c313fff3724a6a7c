//! Λ, forward dynamics, pose error and the outputs of Eq 19, Eq 20, Eq 17 and Eq 12 against
//! pinocchio 4.1 (`tests/data/r2-arm/dynamics_reference.json`): ≤ 1e-9 relative in f64; in f32
//! ≤ 5e-4 relative (to the largest element) for the laws, Λ and q̈ (they solve with M, whose
//! condition number reaches ~600 at these states; the test prints the worst error) and ≤ 1e-4 for the rest.

use armbus_firmware::dynamics::{forward_dynamics, TaskInertia};
use armbus_firmware::kinematics::{forward_kinematics, jacobian, Data};
use armbus_firmware::law::{
    pose_error, CartesianInertia, Controller, Gains, JointInertia, Law, LawError, Loads, Measured, Reference, Weighting,
};
use armbus_firmware::linalg::Cholesky;
use armbus_firmware::model::Model;
use nalgebra::{Matrix3, RealField, SVector, Vector3, Vector6};
use serde_json::Value;

mod common;
use common::{check, flat, reference};

fn vec7<S: RealField + Copy>(v: &Value) -> SVector<S, 7> {
    SVector::from_iterator(flat(v).into_iter().map(nalgebra::convert))
}

fn to<S: RealField + Copy + Into<f64>>(xs: &[S]) -> Vec<f64> {
    xs.iter().map(|x| (*x).into()).collect()
}

fn run<S: RealField + Copy + Into<f64>>(tol: f64, tol_solve: f64) -> usize {
    let r = reference();
    let arm = &r["models"]["r2_arm"];
    let model = Model::<S, 7>::r2();
    let mut data = Data::<S, 7>::default();
    let p_ref: Vector3<S> = Vector3::from_iterator(flat(&arm["p_ref"]).into_iter().map(nalgebra::convert));
    let r_ref: Matrix3<S> = Matrix3::from_row_iterator(flat(&arm["R_ref"]).into_iter().map(nalgebra::convert));
    let q0 = vec7::<S>(&arm["cases"][0]["q"]);
    let mut reference = Reference::hold(&model, &mut data, &q0);
    reference.position_m = p_ref;
    reference.rotation = r_ref;
    let gains = Gains::<S, 7>::paper_sim2();
    let mut n = 0;
    let mut worst = 0.0f64;
    for c in arm["cases"].as_array().unwrap() {
        let name = c["name"].as_str().unwrap();
        let q = vec7::<S>(&c["q"]);
        let qd = vec7::<S>(&c["qd"]);
        forward_kinematics(&model, &mut data, &q);
        let jac = jacobian(&data);
        let m = armbus_firmware::dynamics::crba(&model, &data);
        let task = TaskInertia::new(&Cholesky::new(&m).unwrap(), &jac);
        let lambda = task.lambda().unwrap();
        check("Lambda", name, &to(lambda.transpose().as_slice()), &flat(&c["Lambda"]), tol_solve);
        let tau = vec7::<S>(&c["tau_test"]);
        let qdd = forward_dynamics(&model, &data, &qd, &tau).unwrap();
        check("qdd_aba", name, &to(qdd.as_slice()), &flat(&c["qdd_aba"]), tol_solve);
        let e = pose_error(&data.tip_m, &data.tip_rotation, &p_ref, &r_ref);
        check("pose_error", name, &to(e.as_slice()), &flat(&c["pose_error"]), tol);

        let f = Vector6::new(S::zero(), S::zero(), nalgebra::convert(20.0), S::zero(), S::zero(), S::zero());
        let measured = Measured { q_rad: q, qd_rad_s: qd, wrench: f, tau_ext_nm: jac.transpose() * f };
        let passive = |w| Law::General {
            omega: CartesianInertia::Passive,
            omega_joint: JointInertia::Passive,
            weighting: w,
            null_space: true,
            loads: Loads::AtTool,
        };
        let laws: [(&str, Law<S, 7>); 6] = [
            ("eq19", Law::MinAcceleration),
            ("eq20", Law::Gauss),
            ("eq17_W_I", Law::LoadSensorFree { weighting: Weighting::Identity }),
            ("eq17_W_M", Law::LoadSensorFree { weighting: Weighting::Inertia }),
            ("eq12_passive_I", passive(Weighting::Identity)),
            ("eq12_passive_M", passive(Weighting::Inertia)),
        ];
        for (key, law) in laws {
            let mut ctl = Controller::new(model, law, gains);
            ctl.robustness = None;
            let out = ctl.step(&mut data, &measured, &reference).unwrap();
            check(key, name, &to(out.u_nm.as_slice()), &flat(&c["u"][key]), tol_solve);
            let want = flat(&c["u"][key]);
            let scale = want.iter().fold(1.0f64, |m, x| m.max(x.abs()));
            for (a, b) in to(out.u_nm.as_slice()).iter().zip(&want) {
                worst = worst.max((a - b).abs() / scale);
            }
            // With the default robustness these well-conditioned states are untouched.
            ctl.robustness = Some(armbus_firmware::law::Robustness::default_for(&law.weighting()));
            let robust = ctl.step(&mut data, &measured, &reference).unwrap();
            assert_eq!(robust.damping, S::zero(), "{name} {key}");
            assert_eq!(robust.mass_damping, S::zero(), "{name} {key}");
            // τ_a = u + C q̇ + g, clipped to the 1000 N·m limit of the URDF with a flag per joint.
            let raw = out.u_nm + out.eta_nm;
            for i in 0..7 {
                let lim: S = nalgebra::convert(1000.0);
                let clipped = raw[i].abs() > lim;
                assert_eq!(out.saturated[i], clipped, "{name} {key} joint {i}");
                let want = if clipped { lim.copysign(raw[i]) } else { raw[i] };
                assert_eq!(out.torque_nm[i], want, "{name} {key} joint {i}");
            }
            let nle: Vec<f64> = flat(&c["nle_with_gravity"]);
            check("eta", name, &to(out.eta_nm.as_slice()), &nle, tol);
        }
        n += 1;
    }
    eprintln!("{}: worst relative error of the laws' u {worst:.1e}", core::any::type_name::<S>());
    n
}

#[test]
fn laws_match_pinocchio_f64() {
    assert_eq!(run::<f64>(1e-9, 1e-9), 8);
}

#[test]
fn laws_match_pinocchio_f32() {
    assert_eq!(run::<f32>(1e-4, 5e-4), 8);
}

/// The literal co-located shoulder (`r2_arm_j3shoulder.urdf`) at J2 = 0: M is singular. Every exact
/// law reports it; the robust default regularises M and flags it (`mass_damping`); never a NaN.
#[test]
fn singular_mass_matrix_is_an_error() {
    let mut model = Model::<f64, 7>::r2();
    model.joints[2].body = model.joints[1].body;
    model.joints[1].body.mass_kg = 0.0;
    model.joints[1].body.com_m = Vector3::zeros();
    model.joints[1].body.inertia_kgm2 = Matrix3::zeros();
    model.joints[2].origin_translation_m = Vector3::zeros();
    model.joints[3].origin_translation_m = Vector3::new(0.0, 0.38, 0.0);
    let r = reference();
    let c = &r["models"]["r2_arm_j3shoulder"]["cases"][0];
    let mut data = Data::default();
    let q = vec7::<f64>(&c["q"]);
    forward_kinematics(&model, &mut data, &q);
    let m = armbus_firmware::dynamics::crba(&model, &data);
    check("M", "j3shoulder q0", m.transpose().as_slice(), &flat(&c["M"]), 1e-12);
    let reference = Reference::hold(&model, &mut data, &q);
    for law in [Law::MinAcceleration, Law::Gauss, Law::khatib(), Law::LoadSensorFree { weighting: Weighting::Identity }]
    {
        // Exact: an error naming the failing pivot.
        let mut ctl = Controller::new(model, law, Gains::paper_sim2());
        ctl.robustness = None;
        let meas = Measured::state(q, SVector::zeros());
        let err = ctl.step(&mut data, &meas, &reference).unwrap_err();
        assert!(matches!(err, LawError::MassNotPositiveDefinite { .. }), "{err:?}");
        // Robust (the default): M regularised, flagged, torques finite.
        let ctl = Controller::new(model, law, Gains::paper_sim2());
        let out = ctl.step(&mut data, &meas, &reference).unwrap();
        assert!(out.mass_damping > 0.0);
        assert!(out.torque_nm.iter().all(|x| x.is_finite()));
    }
    assert!(forward_dynamics(&model, &data, &SVector::zeros(), &SVector::zeros()).is_err());
    // Away from J2 = 0 it is regular again.
    let mut q2 = q;
    q2[1] = 0.3;
    let ctl = Controller::new(model, Law::Gauss, Gains::paper_sim2());
    assert!(ctl.step(&mut data, &Measured::state(q2, SVector::zeros()), &reference).is_ok());
}

/// `Controller::set_model` finds the new model's structure (translated origins, here moved from
/// J2 to J3): its step is the step of a controller built with that model, to the last bit, and not
/// the old model's.
#[test]
fn set_model_finds_the_new_models_structure() {
    let mut moved = Model::<f64, 7>::r2();
    moved.joints[2].origin_translation_m = Vector3::zeros();
    moved.joints[3].origin_translation_m = Vector3::new(0.0, 0.38, 0.0);
    moved.joints[4].axis = Vector3::new(0.0, 0.6, 0.8);
    let mut ctl = Controller::new(Model::<f64, 7>::r2(), Law::Gauss, Gains::paper_sim2());
    let q = SVector::<f64, 7>::from_column_slice(&[0.3, -0.5, 0.2, 1.3, -0.4, 0.6, 0.1]);
    let qd = SVector::<f64, 7>::from_column_slice(&[0.1, -0.2, 0.3, -0.1, 0.2, -0.3, 0.4]);
    let mut data = Data::default();
    let reference = Reference::hold(&moved, &mut data, &SVector::zeros());
    let measured = Measured::state(q, qd);
    let before = ctl.step(&mut data, &measured, &reference).unwrap();
    ctl.set_model(moved);
    assert_eq!(ctl.model(), &moved);
    let after = ctl.step(&mut data, &measured, &reference).unwrap();
    let fresh = Controller::new(moved, Law::Gauss, Gains::paper_sim2()).step(&mut data, &measured, &reference).unwrap();
    assert_eq!(after, fresh);
    assert!((after.torque_nm - before.torque_nm).norm() > 1e-3, "{:?} {:?}", after.torque_nm, before.torque_nm);
}
