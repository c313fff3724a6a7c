//! The analytic diagonal of each law's velocity gain `∂u/∂q̇` against the law itself: with the arm's
//! terms held, every law is affine in q̇, so `u(q̇ + e_k) − u(q̇)` is the gain's column k exactly
//! (up to rounding). The host test may difference; the firmware computes it from the terms.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{
    CartesianInertia, Controller, Gains, JointInertia, Law, Loads, Measured, Reference, Terms, Weighting,
};
use armbus_firmware::model::Model;
use nalgebra::{Matrix6, SMatrix, SVector, Vector6};

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

fn spd<const D: usize>(rng: &mut Rng, scale: f64) -> SMatrix<f64, D, D> {
    let a = SMatrix::<f64, D, D>::from_fn(|_, _| rng.f());
    (a * a.transpose() + SMatrix::identity() * D as f64) * scale
}

fn laws(rng: &mut Rng) -> Vec<(&'static str, Law<f64, 7>)> {
    vec![
        ("Eq 19 (min-accel)", Law::MinAcceleration),
        ("Eq 20 (Gauss)", Law::Gauss),
        ("Eq 17, W = I", Law::LoadSensorFree { weighting: Weighting::Identity }),
        ("Eq 17, W = M", Law::LoadSensorFree { weighting: Weighting::Inertia }),
        ("Eq 17, W SPD", Law::LoadSensorFree { weighting: Weighting::Matrix(spd(rng, 0.1)) }),
        ("inverse dynamics", Law::inverse_dynamics()),
        ("Khatib", Law::khatib()),
        ("impedance (Eq 3)", Law::impedance(Matrix6::identity() * 2.0)),
        ("Hogan", Law::hogan(Matrix6::identity() * 3.0)),
        (
            "Eq 12, Ω and Ω_j given, W SPD",
            Law::General {
                omega: CartesianInertia::Matrix(spd(rng, 0.5)),
                omega_joint: JointInertia::Matrix(spd(rng, 0.05)),
                weighting: Weighting::Matrix(spd(rng, 0.1)),
                null_space: true,
                loads: Loads::Measured,
            },
        ),
    ]
}

#[test]
fn the_analytic_diagonal_is_the_laws_own_velocity_gain() {
    let mut rng = Rng(20261215);
    let model = Model::<f64, 7>::r2();
    let mut worst = 0.0f64;
    for (name, law) in laws(&mut rng) {
        for (gname, gains) in [
            ("paper sim 2", Gains::<f64, 7>::paper_sim2()),
            ("full B, B_j", {
                let mut g = Gains::paper_sim2();
                g.damping = spd(&mut rng, 10.0);
                g.joint_damping = spd(&mut rng, 0.5);
                g
            }),
        ] {
            let ctl = Controller::new(model, law, gains);
            for _ in 0..5 {
                let q = SVector::<f64, 7>::from_fn(|_, _| rng.f() * 1.5);
                let qd = SVector::<f64, 7>::from_fn(|_, _| rng.f());
                let terms = Terms::compute(&model, &mut Data::default(), &q, &qd, ctl.robustness.as_ref()).unwrap();
                let reference = Reference::hold(&model, &mut Data::default(), &(q * 0.9));
                let mut m = Measured::state(q, qd);
                m.wrench = Vector6::from_fn(|_, _| rng.f());
                let x_err = Vector6::from_fn(|_, _| rng.f() * 0.01);
                let u0 = ctl.command(&terms, &m, &reference, &x_err).unwrap().0;
                let diag = ctl.velocity_gain_diagonal(&terms).unwrap();
                for k in 0..7 {
                    let mut mk = m;
                    mk.qd_rad_s[k] += 1.0;
                    let column = ctl.command(&terms, &mk, &reference, &x_err).unwrap().0 - u0;
                    let scale = column.amax().max(1.0);
                    let err = (column[k] - diag[k]).abs() / scale;
                    worst = worst.max(err);
                    assert!(
                        err < 1e-9,
                        "{name}, {gname}: ∂u_{k}/∂q̇_{k} {} vs analytic {} (rel {err:e})",
                        column[k],
                        diag[k]
                    );
                }
                // What a drive takes: the damping part only, scaled, never negative.
                let d = ctl.local_damping(&terms, 0.75).unwrap();
                for k in 0..7 {
                    assert!(d[k] >= 0.0);
                    assert!((d[k] - 0.75 * (-diag[k]).max(0.0)).abs() <= 1e-12 * (1.0 + d[k]));
                }
                assert_eq!(ctl.local_damping(&terms, f64::NAN).unwrap(), SVector::<f64, 7>::zeros());
            }
        }
    }
    eprintln!("worst relative error of the analytic diagonal: {worst:e}");
}

#[test]
fn the_paper_gains_ask_a_joint_for_a_rate_no_bus_loop_can_sample() {
    // The premise, measured here: with the paper's B = 80·I₆ at the start pose one joint's
    // diagonal gain over its inertia is 14 184 s⁻¹ (the mode a 1 kHz bus loop cannot take).
    let model = Model::<f64, 7>::r2();
    let ctl = Controller::new(model, Law::Gauss, Gains::paper_sim2());
    let q = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let terms = Terms::compute(&model, &mut Data::default(), &q, &SVector::zeros(), ctl.robustness.as_ref()).unwrap();
    let d = ctl.local_damping(&terms, 1.0).unwrap();
    let rate = SVector::<f64, 7>::from_fn(|k, _| d[k] / terms.mass[(k, k)]);
    eprintln!("d_j (N·m·s/rad) {:.3?}; d_j / M_jj (1/s) {:.0?}", d.as_slice(), rate.as_slice());
    assert!(d.iter().all(|x| *x > 0.0), "every joint is damped: {d:?}");
    assert!((rate.max() - 14_184.0).abs() < 15.0, "the fastest joint's rate {} 1/s", rate.max());
}

#[test]
fn near_a_singularity_the_diagonal_is_still_the_laws_own_velocity_gain() {
    // Where the damped least squares is active, Eq 20's diagonal cannot use J's null line (A is
    // Λ⁻¹ + λ² I there) and takes its general path: it must still be the damped law's own gain.
    let model = Model::<f64, 7>::r2();
    let mut rng = Rng(20261220);
    let mut damped = 0;
    for gains in [Gains::<f64, 7>::paper_sim2(), {
        let mut g = Gains::paper_sim2();
        g.damping = spd(&mut rng, 10.0);
        g.joint_damping = spd(&mut rng, 0.5);
        g
    }] {
        let ctl = Controller::new(model, Law::Gauss, gains);
        for k in 0..20 {
            // The straight elbow (J4 → 0), approached.
            let q = SVector::<f64, 7>::from_fn(|i, _| if i == 3 { 1e-3 * k as f64 } else { 0.4 * rng.f() });
            let qd = SVector::<f64, 7>::from_fn(|_, _| rng.f());
            let terms = Terms::compute(&model, &mut Data::default(), &q, &qd, ctl.robustness.as_ref()).unwrap();
            let reference = Reference::hold(&model, &mut Data::default(), &(q * 0.9));
            let m = Measured::state(q, qd);
            let x_err = Vector6::from_fn(|_, _| rng.f() * 0.01);
            let (u0, lambda2) = ctl.command(&terms, &m, &reference, &x_err).unwrap();
            if lambda2 > 0.0 {
                damped += 1;
            }
            let diag = ctl.velocity_gain_diagonal(&terms).unwrap();
            for j in 0..7 {
                let mut mj = m;
                mj.qd_rad_s[j] += 1.0;
                let column = ctl.command(&terms, &mj, &reference, &x_err).unwrap().0 - u0;
                let err = (column[j] - diag[j]).abs() / column.amax().max(1.0);
                assert!(err < 1e-8, "q4 = {}: ∂u_{j}/∂q̇_{j} {} vs analytic {} (rel {err:e})", q[3], column[j], diag[j]);
            }
        }
    }
    assert!(damped >= 10, "the damped least squares was active at {damped} of 40 poses");
}
