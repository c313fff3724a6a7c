//! Identities of the dynamics and the paper's claims about the laws, at pseudo-random states of
//! the default arm (f64, exact laws: no damped least squares).

use armbus_firmware::dynamics::{coriolis, crba};
use armbus_firmware::kinematics::{axis_angle, forward_kinematics, jacobian, jdot_qd, Data};
use armbus_firmware::law::{
    pose_error, CartesianInertia, Controller, Gains, JointInertia, Law, Loads, Measured, Reference, Terms, Weighting,
};
use armbus_firmware::model::Model;
use armbus_firmware::pose::rotation_log;
use nalgebra::{Matrix6, SMatrix, SVector, Vector3, Vector6};

type V7 = SVector<f64, 7>;
type M7 = SMatrix<f64, 7, 7>;

/// A small deterministic generator (64-bit LCG), uniform in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn v7(&mut self, s: f64) -> V7 {
        V7::from_fn(|_, _| s * self.next())
    }
    fn v6(&mut self, s: f64) -> Vector6<f64> {
        Vector6::from_fn(|_, _| s * self.next())
    }
    fn spd<const D: usize>(&mut self, s: f64) -> SMatrix<f64, D, D> {
        let a = SMatrix::<f64, D, D>::from_fn(|_, _| self.next());
        (a * a.transpose() + SMatrix::identity()) * s
    }
}

fn model() -> Model<f64, 7> {
    Model::r2()
}

fn m_at(q: &V7) -> M7 {
    let mut d = Data::default();
    forward_kinematics(&model(), &mut d, q);
    crba(&model(), &d)
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let mut rng = Rng(1);
    for _ in 0..50 {
        let q = rng.v7(3.0);
        let m = m_at(&q);
        assert!((m - m.transpose()).amax() < 1e-15);
        // Off J2 = ±π etc. the primary model is regular: Cholesky succeeds.
        assert!(m.cholesky().is_some(), "{q:?}");
    }
}

/// C from the Christoffel symbols of finite-differenced M reproduces RNEA's C q̇, and Ṁ − 2C is
/// skew-symmetric.
#[test]
fn christoffel_coriolis_matches_rnea_and_mdot_minus_2c_is_skew() {
    let mut rng = Rng(2);
    let h = 1e-6;
    for _ in 0..10 {
        let q = rng.v7(2.0);
        let qd = rng.v7(1.5);
        let dm: Vec<M7> = (0..7)
            .map(|k| {
                let e = V7::from_fn(|i, _| if i == k { h } else { 0.0 });
                (m_at(&(q + e)) - m_at(&(q - e))) / (2.0 * h)
            })
            .collect();
        let c = M7::from_fn(|i, j| {
            (0..7).map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k]).sum::<f64>()
        });
        let mut d = Data::default();
        forward_kinematics(&model(), &mut d, &q);
        let cqd = coriolis(&model(), &d, &qd);
        let scale = cqd.amax().max(1.0);
        assert!((c * qd - cqd).amax() < 1e-6 * scale, "{:?} vs {:?}", c * qd, cqd);
        let mdot = (m_at(&(q + qd * h)) - m_at(&(q - qd * h))) / (2.0 * h);
        let s = mdot - 2.0 * c;
        assert!((s + s.transpose()).amax() < 1e-6 * mdot.amax().max(1.0));
    }
}

#[test]
fn jacobian_and_jdot_qd_match_finite_differences() {
    let mut rng = Rng(3);
    let h = 1e-6;
    let fk = |q: &V7| {
        let mut d = Data::default();
        forward_kinematics(&model(), &mut d, q);
        d
    };
    for _ in 0..10 {
        let q = rng.v7(3.0);
        let qd = rng.v7(2.0);
        let d = fk(&q);
        let jac = jacobian(&d);
        for i in 0..7 {
            let e = V7::from_fn(|k, _| if k == i { h } else { 0.0 });
            let (a, b) = (fk(&(q + e)), fk(&(q - e)));
            let lin = (a.tip_m - b.tip_m) / (2.0 * h);
            let ang = rotation_log(&(a.tip_rotation * b.tip_rotation.transpose())) / (2.0 * h);
            assert!((lin - jac.fixed_view::<3, 1>(0, i)).amax() < 1e-8);
            assert!((ang - jac.fixed_view::<3, 1>(3, i)).amax() < 1e-8);
        }
        // d/dt (J q̇) along q̇ at fixed q̇.
        let jp = jacobian(&fk(&(q + qd * h)));
        let jm = jacobian(&fk(&(q - qd * h)));
        let fd = (jp - jm) * qd / (2.0 * h);
        assert!((fd - jdot_qd(&d, &qd)).amax() < 1e-7 * fd.amax().max(1.0));
    }
}

struct State {
    q: V7,
    qd: V7,
    reference: Reference<f64, 7>,
    gains: Gains<f64, 7>,
    f: Vector6<f64>,
}

fn state(rng: &mut Rng) -> State {
    let q = rng.v7(1.5) + V7::from_column_slice(&[0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0]);
    let qd = rng.v7(1.0);
    let mut reference = Reference::hold(&model(), &mut Data::default(), &(q + rng.v7(0.2)));
    reference.twist = rng.v6(0.3);
    reference.acceleration = rng.v6(2.0);
    reference.qd_rad_s = rng.v7(0.5);
    let gains = Gains {
        stiffness: rng.spd::<6>(100.0),
        damping: rng.spd::<6>(20.0),
        joint_stiffness: rng.spd::<7>(5.0),
        joint_damping: rng.spd::<7>(1.0),
    };
    State { q, qd, reference, gains, f: rng.v6(20.0) }
}

fn u_of(law: Law<f64, 7>, s: &State, tau: V7) -> V7 {
    let mut ctl = Controller::new(model(), law, s.gains);
    ctl.robustness = None;
    let m = Measured { q_rad: s.q, qd_rad_s: s.qd, wrench: s.f, tau_ext_nm: tau };
    ctl.step(&mut Data::default(), &m, &s.reference).unwrap().u_nm
}

/// Everything the closed forms need, computed with explicit inverses.
struct Closed {
    m: M7,
    j: SMatrix<f64, 6, 7>,
    jdqd: Vector6<f64>,
    lambda: Matrix6<f64>,
    pinv: SMatrix<f64, 7, 6>,
    n_m: M7,
    f_star: Vector6<f64>,
    tau_star: V7,
}

fn closed(s: &State) -> Closed {
    let mut d = Data::default();
    let t = Terms::compute(&model(), &mut d, &s.q, &s.qd, None).unwrap();
    let (m, j) = (t.mass, t.jacobian);
    let minv = m.try_inverse().unwrap();
    let lambda = (j * minv * j.transpose()).try_inverse().unwrap();
    let pinv = j.transpose() * (j * j.transpose()).try_inverse().unwrap();
    let n_m = M7::identity() - minv * j.transpose() * lambda * j;
    let x = pose_error(&d.tip_m, &d.tip_rotation, &s.reference.position_m, &s.reference.rotation);
    let f_star = s.gains.damping * (j * s.qd - s.reference.twist) + s.gains.stiffness * x;
    let tau_star =
        s.gains.joint_damping * (s.qd - s.reference.qd_rad_s) + s.gains.joint_stiffness * (s.q - s.reference.q_rad);
    Closed { m, j, jdqd: t.jdot_qd, lambda, pinv, n_m, f_star, tau_star }
}

fn close(a: &V7, b: &V7, what: &str) {
    let scale = b.amax().max(1.0);
    assert!((a - b).amax() < 1e-9 * scale, "{what}: {a:?} vs {b:?}");
}

#[test]
fn eq12_realises_the_cartesian_impedance_for_any_weighting() {
    let mut rng = Rng(4);
    for _ in 0..20 {
        let s = state(&mut rng);
        let c = closed(&s);
        let omega = rng.spd::<6>(3.0);
        let omega_j = rng.spd::<7>(0.5);
        let tau = c.j.transpose() * s.f + rng.v7(5.0);
        for w in [Weighting::Identity, Weighting::Inertia, Weighting::Matrix(rng.spd::<7>(1.0))] {
            let law = Law::General {
                omega: CartesianInertia::Matrix(omega),
                omega_joint: JointInertia::Matrix(omega_j),
                weighting: w,
                null_space: true,
                loads: Loads::Measured,
            };
            let u = u_of(law, &s, tau);
            // Eq 1: M q̈ = u + τ; Eq 8: J q̈ = ẍ* + Ω⁻¹ (f − f*) − J̇ q̇.
            let qdd = c.m.try_inverse().unwrap() * (u + tau);
            let want = s.reference.acceleration + omega.try_inverse().unwrap() * (s.f - c.f_star) - c.jdqd;
            assert!((c.j * qdd - want).amax() < 1e-9 * want.amax().max(1.0), "{w:?}");
        }
    }
}

#[test]
fn gauss_projector_annihilates_tool_loads() {
    let mut rng = Rng(5);
    for _ in 0..20 {
        let s = state(&mut rng);
        let c = closed(&s);
        let v = c.n_m.transpose() * c.j.transpose() * s.f;
        assert!(v.amax() < 1e-10 * s.f.amax(), "{v:?}");
    }
}

#[test]
fn eq17_instances_are_eq19_and_eq20_and_eq12_passive_is_eq17() {
    let mut rng = Rng(6);
    for _ in 0..20 {
        let s = state(&mut rng);
        let c = closed(&s);
        let jtf = c.j.transpose() * s.f;
        close(
            &u_of(Law::LoadSensorFree { weighting: Weighting::Identity }, &s, jtf),
            &u_of(Law::MinAcceleration, &s, jtf),
            "W=I",
        );
        close(&u_of(Law::LoadSensorFree { weighting: Weighting::Inertia }, &s, jtf), &u_of(Law::Gauss, &s, jtf), "W=M");
        for w in [Weighting::Identity, Weighting::Inertia, Weighting::Matrix(rng.spd::<7>(1.0))] {
            let passive = Law::General {
                omega: CartesianInertia::Passive,
                omega_joint: JointInertia::Passive,
                weighting: w,
                null_space: true,
                loads: Loads::Measured,
            };
            // τ = Jᵀ f: the measured loads cancel out of Eq 12.
            close(&u_of(passive, &s, jtf), &u_of(Law::LoadSensorFree { weighting: w }, &s, jtf), "Eq 12 passive");
        }
        // Eq 19 and Eq 20 as printed (ẍ* = 0).
        let mut s0 = s;
        s0.reference.acceleration = Vector6::zeros();
        let c0 = closed(&s0);
        let minv = c0.m.try_inverse().unwrap();
        let n = M7::identity() - c0.pinv * c0.j;
        let eq19 = -c0.m * c0.pinv * c0.j * minv * c0.j.transpose() * c0.f_star
            - c0.m * c0.pinv * c0.jdqd
            - c0.m * n * minv * c0.tau_star;
        close(&u_of(Law::MinAcceleration, &s0, jtf), &eq19, "Eq 19 closed form");
        let eq20 =
            -c0.j.transpose() * c0.f_star - c0.j.transpose() * c0.lambda * c0.jdqd - c0.n_m.transpose() * c0.tau_star;
        close(&u_of(Law::Gauss, &s0, jtf), &eq20, "Eq 20 closed form");
    }
}

#[test]
fn presets_equal_their_closed_forms() {
    let mut rng = Rng(7);
    for _ in 0..20 {
        let s = state(&mut rng);
        let c = closed(&s);
        let omega = rng.spd::<6>(3.0);
        let oinv = omega.try_inverse().unwrap();
        let xdd = s.reference.acceleration;
        let jtf = c.j.transpose() * s.f;
        let any_tau = rng.v7(3.0); // presets must not read τ
        close(
            &u_of(Law::inverse_dynamics(), &s, any_tau),
            &(c.m * c.pinv * (xdd - c.f_star - c.jdqd)),
            "inverse dynamics",
        );
        close(
            &u_of(Law::khatib(), &s, any_tau),
            &(c.j.transpose() * c.lambda * (xdd - c.f_star - c.jdqd) - c.n_m.transpose() * c.tau_star),
            "Khatib",
        );
        close(
            &u_of(Law::impedance(omega), &s, any_tau),
            &(c.m * c.pinv * (xdd + oinv * (s.f - c.f_star) - c.jdqd) - jtf),
            "Eq 3",
        );
        close(
            &u_of(Law::hogan(omega), &s, any_tau),
            &(c.j.transpose() * c.lambda * (xdd + oinv * (s.f - c.f_star) - c.jdqd) - jtf),
            "Hogan",
        );
    }
}

/// Damped least squares: passing through the straight elbow (J loses rank at q4 = 0) the torques
/// stay finite and bounded, while the exact law blows up next to it and refuses at it.
#[test]
fn singular_elbow_is_passed_with_bounded_torques() {
    let m = model();
    let q_at = |q4: f64| V7::from_column_slice(&[0.1, 0.2, -0.1, q4, 0.2, 0.1, 0.1]);
    let reference = Reference::hold(&m, &mut Data::default(), &q_at(0.05));
    let qd = V7::from_column_slice(&[0.0, 0.0, 0.0, -0.2, 0.0, 0.0, 0.0]);
    for law in [Law::MinAcceleration, Law::Gauss] {
        let robust = Controller::new(m, law, Gains::paper_sim2());
        let mut exact = robust;
        exact.robustness = None;
        let mut peak = 0.0f64;
        let mut damped = 0;
        for k in 0..=600 {
            let q4 = 0.6 - 1.2 * k as f64 / 600.0;
            let meas = Measured::state(q_at(q4), qd);
            let out = robust.step(&mut Data::default(), &meas, &reference).unwrap();
            assert!(out.u_nm.iter().all(|x| x.is_finite()));
            peak = peak.max(out.u_nm.amax());
            damped += usize::from(out.damping > 0.0);
        }
        eprintln!("{law:?}: peak |u| {peak:.0} N·m through the straight elbow, damped in {damped} of 601 poses");
        assert!(peak < 1000.0, "{law:?}: peak |u| {peak}");
        assert!(damped > 0 && damped < 601, "{law:?}: damped in {damped} of 601 poses");
        // Exactly at the singularity the exact law refuses; just beside it, it is huge.
        assert!(exact.step(&mut Data::default(), &Measured::state(q_at(0.0), qd), &reference).is_err());
        let near = exact.step(&mut Data::default(), &Measured::state(q_at(1e-6), qd), &reference).unwrap();
        eprintln!("{law:?}: the exact law 1e-6 rad from the singularity: |u| = {:.3e} N·m", near.u_nm.amax());
        assert!(near.u_nm.amax() > 10.0 * peak, "{law:?}: exact near singularity {}", near.u_nm.amax());
        // Away from it both agree exactly.
        let away = Measured::state(q_at(1.2), qd);
        assert_eq!(
            robust.step(&mut Data::default(), &away, &reference).unwrap().u_nm,
            exact.step(&mut Data::default(), &away, &reference).unwrap().u_nm
        );
    }
}

#[test]
fn non_finite_inputs_are_refused() {
    let ctl = Controller::new(model(), Law::Gauss, Gains::paper_sim2());
    let reference = Reference::hold(&model(), &mut Data::default(), &V7::zeros());
    let mut q = V7::from_element(0.3);
    q[4] = f64::NAN;
    let e = ctl.step(&mut Data::default(), &Measured::state(q, V7::zeros()), &reference).unwrap_err();
    assert_eq!(e, armbus_firmware::law::LawError::NonFiniteInput);
    let mut r = reference;
    r.rotation = axis_angle(&Vector3::new(0.0, 0.0, 1.0), f64::INFINITY);
    let e = ctl.step(&mut Data::default(), &Measured::state(V7::from_element(0.3), V7::zeros()), &r).unwrap_err();
    assert_eq!(e, armbus_firmware::law::LawError::NonFiniteInput);
    // A wrench is an input of Eq 12 with loads only: Eq 20 does not read it.
    let mut m = Measured::state(V7::from_element(0.3), V7::zeros());
    m.wrench[2] = f64::NAN;
    assert!(ctl.step(&mut Data::default(), &m, &reference).is_ok());
    let hogan = Controller::new(model(), Law::hogan(nalgebra::Matrix6::identity() * 5.0), Gains::paper_sim2());
    let e = hogan.step(&mut Data::default(), &m, &reference).unwrap_err();
    assert_eq!(e, armbus_firmware::law::LawError::NonFiniteInput);
}
