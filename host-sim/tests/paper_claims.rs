//! The paper's and MODEL.md §4's claims about the closed loop, by simulation at 10 kHz (the paper's
//! gains are stable there): the steady J3 offset of Eq 19 in Simulation 2 is the one predicted by
//! the null-space balance `nᵀ M⁻¹ (Jᵀ f − K_j q̃) = 0`; Eq 20 returns J3 to its reference; with
//! K_j = 0 (Simulation 1) Eq 19 never comes to rest (J1 and J3 counter-rotate while the tip holds)
//! and Eq 20 settles.

use armbus_firmware::dynamics::crba;
use armbus_firmware::kinematics::{forward_kinematics, jacobian, Data};
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference};
use armbus_firmware::linalg::symmetric_eigen;
use armbus_firmware::model::Model;
use armbus_sim::sim::plant::Plant;
use nalgebra::{SVector, Vector3, Vector6};

fn q0() -> SVector<f64, 7> {
    SVector::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0])
}

fn run(law: Law<f64, 7>, gains: Gains<f64, 7>, step_s: f64, duration_s: f64) -> Plant<7> {
    let mut model = Model::<f64, 7>::r2();
    model.gravity_m_s2 = Vector3::zeros();
    let ctl = Controller::new(model, law, gains);
    let reference = Reference::hold(&model, &mut Data::default(), &q0());
    let mut plant = Plant::new(model, q0());
    let mut data = Data::default();
    let force =
        move |t: f64| if t >= step_s - 1e-12 { Vector6::new(0.0, 0.0, 20.0, 0.0, 0.0, 0.0) } else { Vector6::zeros() };
    let period = 1e-4;
    for k in 0..(duration_s / period).round() as usize {
        plant.t_s = k as f64 * period;
        let cmd = ctl.step(&mut data, &Measured::state(plant.q_rad, plant.qd_rad_s), &reference).unwrap();
        plant.advance_held(period, &cmd.torque_nm, &force).unwrap();
    }
    plant
}

#[test]
fn eq19_steady_j3_offset_is_the_null_space_balance() {
    let plant = run(Law::MinAcceleration, Gains::paper_sim2(), 0.3, 4.0);
    assert!(plant.qd_rad_s.amax() < 1e-4, "at rest: {:?}", plant.qd_rad_s);
    let q = plant.q_rad;
    let model = Model::<f64, 7>::r2();
    let mut d = Data::default();
    forward_kinematics(&model, &mut d, &q);
    let j = jacobian(&d);
    let minv = crba(&model, &d).try_inverse().unwrap();
    let (_, v) = symmetric_eigen(&(j.transpose() * j), 40);
    let n = v.column(0).into_owned();
    let jtf = j.transpose() * Vector6::new(0.0, 0.0, 20.0, 0.0, 0.0, 0.0);
    // nᵀ M⁻¹ (Jᵀ f − 200 q̃₃ e₃) = 0  ⇒  q̃₃ = nᵀ M⁻¹ Jᵀ f / (200 nᵀ M⁻¹ e₃).
    let e3 = SVector::<f64, 7>::from_fn(|i, _| if i == 2 { 1.0 } else { 0.0 });
    let predicted = (n.transpose() * minv * jtf)[0] / (200.0 * (n.transpose() * minv * e3)[0]);
    let simulated = q[2] - q0()[2];
    eprintln!("Eq 19 steady J3 offset: simulated {simulated:.6} rad, predicted {predicted:.6} rad");
    assert!(simulated.abs() > 1e-3, "a visible offset");
    assert!((simulated - predicted).abs() < 1e-3 * simulated.abs(), "{simulated} vs {predicted}");
    // The tip holds the Cartesian impedance: 20 N / 200 N/m along z.
    let (p, _) = {
        let mut p = plant.clone();
        p.tip()
    };
    assert!((p.z - 0.1).abs() < 1e-4, "{p:?}");
}

#[test]
fn eq20_returns_j3_to_its_reference() {
    let plant = run(Law::Gauss, Gains::paper_sim2(), 0.3, 4.0);
    assert!(plant.qd_rad_s.amax() < 1e-4);
    let offset = plant.q_rad[2] - q0()[2];
    eprintln!("Eq 20 steady J3 offset: {offset:.2e} rad");
    assert!(offset.abs() < 1e-5, "{offset}");
}

#[test]
fn sim1_eq19_drifts_in_the_null_space_and_eq20_settles() {
    let p19 = run(Law::MinAcceleration, Gains::paper_sim1(), 0.1, 3.0);
    let (qd1, qd3) = (p19.qd_rad_s[0], p19.qd_rad_s[2]);
    eprintln!("Sim 1, Eq 19 at 3 s: q̇1 = {qd1:.4}, q̇3 = {qd3:.4} rad/s");
    assert!(qd1.abs() > 1e-3 && qd3.abs() > 1e-3 && qd1 * qd3 < 0.0, "counter-rotation: {qd1} {qd3}");
    let mut p = p19.clone();
    let (tip, _) = p.tip();
    assert!((tip.z - 0.1).abs() < 1e-3, "the tip holds: {tip:?}");
    let p20 = run(Law::Gauss, Gains::paper_sim1(), 0.1, 3.0);
    // Still decaying on the 0.4 s time constant of B/K, three orders below Eq 19's drift.
    assert!(p20.qd_rad_s.amax() < 1e-3 * qd1.abs().max(qd3.abs()) * 10.0, "{:?}", p20.qd_rad_s);
    let later = run(Law::Gauss, Gains::paper_sim1(), 0.1, 5.0);
    assert!(later.qd_rad_s.amax() < 0.1 * p20.qd_rad_s.amax(), "Eq 20 settles");
    let p19_later = run(Law::MinAcceleration, Gains::paper_sim1(), 0.1, 5.0);
    assert!(p19_later.qd_rad_s[0].abs() > 1e-2, "Eq 19 keeps drifting: {:?}", p19_later.qd_rad_s);
    assert!(p19_later.q_rad[0].abs() > p19.q_rad[0].abs() + 0.05, "{} → {}", p19.q_rad[0], p19_later.q_rad[0]);
}
