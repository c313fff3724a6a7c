//! The gain check's claim, by independent simulation: the paper's Simulation 2 (K = 200·I₆,
//! B = 80·I₆, K_j = 200·e₃e₃ᵀ, B_j = I + 25·e₃e₃ᵀ, 20 N along +z at t = 0.3 s) with the torque held
//! over each control period diverges within milliseconds of the step at 1 kHz and matches the
//! continuous-time closed loop (the law evaluated at every RK4 stage, 20 µs steps) at 10 kHz.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::stability::{check_gains, Verdict};
use armbus_sim::sim::plant::{Plant, PlantError};
use nalgebra::{SVector, Vector3, Vector6};

const STEP_S: f64 = 0.3;

fn q0() -> SVector<f64, 7> {
    SVector::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0])
}

fn force(t: f64) -> Vector6<f64> {
    if t >= STEP_S - 1e-12 {
        Vector6::new(0.0, 0.0, 20.0, 0.0, 0.0, 0.0)
    } else {
        Vector6::zeros()
    }
}

/// Samples every millisecond: (t, tip position, q3).
type Trace = Vec<(f64, Vector3<f64>, f64, SVector<f64, 7>)>;

fn controller(law: Law<f64, 7>) -> (Controller<f64, 7>, Reference<f64, 7>) {
    let mut model = Model::<f64, 7>::r2();
    model.gravity_m_s2 = Vector3::zeros();
    let ctl = Controller::new(model, law, Gains::paper_sim2());
    let reference = Reference::hold(ctl.model(), &mut Data::default(), &q0());
    (ctl, reference)
}

fn sampled(law: Law<f64, 7>, period_s: f64, duration_s: f64) -> (Trace, Option<f64>) {
    sampled_with(controller(law), period_s, duration_s, false, &force)
}

/// `delayed`: the torque computed from cycle k's state takes effect at cycle k + 1 (the bus runtime).
fn sampled_with(
    (ctl, reference): (Controller<f64, 7>, Reference<f64, 7>),
    period_s: f64,
    duration_s: f64,
    delayed: bool,
    force: &impl Fn(f64) -> Vector6<f64>,
) -> (Trace, Option<f64>) {
    let mut held = SVector::<f64, 7>::zeros();
    let mut plant = Plant::new(*ctl.model(), q0());
    let mut data = Data::default();
    let mut trace = Trace::new();
    let cycles = (duration_s / period_s).round() as usize;
    let per_ms = (1e-3 / period_s).round().max(1.0) as usize;
    for k in 0..cycles {
        let t = k as f64 * period_s;
        let diverged = (plant.q_rad - q0()).amax() > 1.0 || plant.qd_rad_s.amax() > 100.0;
        if diverged {
            return (trace, Some(t));
        }
        if k % per_ms == 0 {
            let (p, _) = plant.tip();
            trace.push((t, p, plant.q_rad[2], plant.q_rad));
        }
        let cmd = ctl.step(&mut data, &Measured::state(plant.q_rad, plant.qd_rad_s), &reference);
        let Ok(cmd) = cmd else { return (trace, Some(t)) };
        assert!(cmd.torque_nm.iter().all(|x| x.is_finite()));
        // Divergence also shows as torques driven into the drives' 1000 N·m limit (a saturated
        // limit cycle instead of a runaway).
        if cmd.saturated.iter().any(|s| *s) {
            return (trace, Some(t));
        }
        // The plant sees f; the load-sensor-free law does not measure it.
        plant.t_s = t;
        let apply = if delayed { std::mem::replace(&mut held, cmd.torque_nm) } else { cmd.torque_nm };
        if plant.advance_held(period_s, &apply, force).is_err() {
            return (trace, Some(t));
        }
    }
    (trace, None)
}

fn continuous(law: Law<f64, 7>, duration_s: f64) -> Trace {
    let (ctl, reference) = controller(law);
    let mut plant = Plant::new(*ctl.model(), q0());
    let mut data = Data::default();
    let dt = 2e-5;
    let mut trace = Trace::new();
    let steps = (duration_s / dt).round() as usize;
    for k in 0..steps {
        if k % 50 == 0 {
            let (p, _) = plant.tip();
            trace.push((k as f64 * dt, p, plant.q_rad[2], plant.q_rad));
        }
        plant.t_s = k as f64 * dt;
        plant
            .step_rk4(
                dt,
                |_, q, qd| {
                    let c = ctl
                        .step(&mut data, &Measured::state(*q, *qd), &reference)
                        .map_err(|_| PlantError::NonFinite)?;
                    Ok(c.u_nm + c.eta_nm)
                },
                &force,
            )
            .unwrap();
    }
    trace
}

#[test]
fn gain_check_says_unstable_at_1khz_and_stable_at_10khz() {
    let (ctl, _) = controller(Law::Gauss);
    for law in [Law::Gauss, Law::MinAcceleration] {
        let slow = check_gains(ctl.model(), &law, &ctl.gains, 1e-3, [&q0()]).unwrap();
        let fast = check_gains(ctl.model(), &law, &ctl.gains, 1e-4, [&q0()]).unwrap();
        assert_eq!((slow.verdict, fast.verdict), (Verdict::Unstable, Verdict::Stable));
    }
}

#[test]
fn paper_sim2_diverges_at_1khz_and_matches_continuous_at_10khz() {
    let duration = 0.8;
    for law in [Law::Gauss, Law::MinAcceleration] {
        // 1 kHz: at rest (an equilibrium) until the step, then divergence within milliseconds.
        let (_, diverged_at) = sampled(law, 1e-3, duration);
        let t = diverged_at.expect("1 kHz must diverge");
        assert!(t > STEP_S && t < STEP_S + 0.02, "{law:?}: diverged at {t} s");
        eprintln!("{law:?} at 1 kHz: diverged {:.0} ms after the step", (t - STEP_S) * 1e3);

        // 10 kHz: the continuous result.
        let (fast, diverged_at) = sampled(law, 1e-4, duration);
        assert_eq!(diverged_at, None, "{law:?}");
        let cont = continuous(law, duration);
        assert_eq!(fast.len(), cont.len());
        let mut max_dp = 0.0f64;
        let mut max_dq3 = 0.0f64;
        let mut max_disp = 0.0f64;
        for ((t1, p1, q1, _), (t2, p2, q2, _)) in fast.iter().zip(&cont) {
            assert!((t1 - t2).abs() < 1e-9);
            max_dp = max_dp.max((p1 - p2).norm());
            max_dq3 = max_dq3.max((q1 - q2).abs());
            max_disp = max_disp.max((p2 - Vector3::new(0.55, 0.38, 0.0)).norm());
        }
        eprintln!("{law:?}: max tip displacement {max_disp:.4} m, 10 kHz vs continuous: tip {max_dp:.2e} m, q3 {max_dq3:.2e} rad");
        assert!(max_disp > 0.02, "the force moved the tip");
        assert!(max_dp < 0.01 * max_disp, "{law:?}: tip differs by {max_dp} m");
        assert!(max_dq3 < 1e-3, "{law:?}: q3 differs by {max_dq3} rad");
    }
}

/// The delayed gain check against the delayed simulation: at 10 kHz with the bus runtime's
/// one-period delay the paper's gains diverge; scaled to 0.9 of the largest stable scale the check
/// reports they are stable, and they are. The only unstable mode is the wrist roll about the
/// forearm, which the paper's +z force does not excite by symmetry: the step here adds a 0.05 N·m
/// moment about x.
#[test]
fn one_period_delay_check_matches_the_delayed_simulation() {
    use armbus_firmware::stability::check_gains_delayed;
    let (ctl, reference) = controller(Law::Gauss);
    let r = check_gains_delayed(ctl.model(), &Law::Gauss, &ctl.gains, 1e-4, true, [&q0()]).unwrap();
    assert_eq!(r.verdict, Verdict::Unstable);
    let push = |t: f64| force(t) + Vector6::new(0.0, 0.0, 0.0, if t >= STEP_S - 1e-12 { 0.05 } else { 0.0 }, 0.0, 0.0);
    let (_, diverged) = sampled_with((ctl, reference), 1e-4, 0.4, true, &push);
    let t = diverged.expect("the delayed loop diverges");
    assert!(t > STEP_S && t < STEP_S + 0.05, "{t}");
    eprintln!("delayed 10 kHz: diverged {:.1} ms after the step", (t - STEP_S) * 1e3);
    // The configurations in use: those the arm passes through under this experiment (the
    // undelayed 10 kHz run), every 10 ms.
    let (path, _) = sampled(Law::Gauss, 1e-4, 0.8);
    let configs: Vec<SVector<f64, 7>> = path.iter().step_by(10).map(|x| x.3).collect();
    let over_path = check_gains_delayed(ctl.model(), &Law::Gauss, &ctl.gains, 1e-4, true, configs.iter()).unwrap();
    assert!(over_path.max_gain_scale < r.max_gain_scale, "the start pose is not the worst");
    let mut slow = ctl;
    slow.gains = ctl.gains.scaled(0.9 * over_path.max_gain_scale);
    let ok = check_gains_delayed(slow.model(), &Law::Gauss, &slow.gains, 1e-4, true, configs.iter()).unwrap();
    assert_eq!(ok.verdict, Verdict::Stable);
    let (trace, diverged) = sampled_with((slow, reference), 1e-4, 0.8, true, &push);
    eprintln!(
        "delayed 10 kHz at × {:.3} (largest stable over {} configurations of the path): diverged {diverged:?}",
        0.9 * over_path.max_gain_scale,
        configs.len()
    );
    assert_eq!(diverged, None);
    let (_, p, _, _) = trace.last().unwrap();
    assert!(p.z > 0.02, "the scaled-down impedance still yields to the force: {p:?}");
}
