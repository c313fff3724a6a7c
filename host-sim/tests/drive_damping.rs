//! Drive-local damping (issue 17, `docs/control.md`): the paper's own gains over a 1 kHz CAN FD and
//! a 500 Hz classic bus, with the one-period command delay, against the paper's runs on the ideal
//! 10 kHz bus. Each run goes through the firmware master, every frame encoded and decoded, and the
//! simulated drives' 20 kHz local loops.

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::native::rig::{rig_for, Rig};
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::assemble::builtin_chain;

/// `(t, z, q3)` at every recorded row, and the master's saturated-damping count.
fn run(scenario: &str, law: &str) -> (Vec<(f64, f64, f64)>, u64) {
    let s = Scenario::load(scenario).unwrap();
    let mut rig: Rig<7> = rig_for(&s, &builtin_chain(), law).unwrap();
    while !rig.sim.recording_done() {
        rig.step().unwrap();
    }
    assert_eq!(rig.master.stop_reason(), None, "{scenario}/{law}");
    let csv = rig.sim.recorder.as_ref().unwrap().csv.clone();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (t, z, q3) = (col("t"), col("z"), col("q3"));
    let rows = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[t], v[z], v[q3])
        })
        .collect();
    (rows, rig.master.diagnostics().saturated_dampings)
}

fn at(rows: &[(f64, f64, f64)], t: f64) -> (f64, f64) {
    let r = rows.iter().find(|r| (r.0 - t).abs() < 1e-9).unwrap_or_else(|| panic!("no row at {t} s"));
    (r.1, r.2)
}

/// The "done when" for one bus scenario against its ideal-bus reference.
fn compare(reference: &str, scenario: &str, z_tol: [f64; 3], sim2: bool) {
    for law in ["min-accel", "gauss"] {
        let (ideal, _) = run(reference, law);
        let (bus, saturated) = run(scenario, law);
        assert_eq!(saturated, 0, "{scenario}/{law}: every damping fits its code");
        for (t, tol) in [1.0, 2.0, 5.0].into_iter().zip(z_tol) {
            let (zi, _) = at(&ideal, t);
            let (zb, _) = at(&bus, t);
            eprintln!("{scenario}/{law}: z({t} s) {zb:.6} m, ideal {zi:.6} m, difference {:.1e} m", (zb - zi).abs());
            assert!((zb - zi).abs() < tol, "{scenario}/{law}: z at {t} s differs by {} m", (zb - zi).abs());
        }
        if sim2 {
            let (_, q3i) = at(&ideal, 5.0);
            let (_, q3b) = at(&bus, 5.0);
            eprintln!("{scenario}/{law}: J3(5 s) {q3b:.3e} rad, ideal {q3i:.3e} rad");
            if law == "gauss" {
                assert!(q3b.abs() < 1e-4, "Eq 20 returns J3: {q3b}");
            } else {
                assert!((q3b - q3i).abs() < 0.05 * q3i.abs(), "Eq 19's J3 offset {q3b} against {q3i}");
            }
        }
    }
}

#[test]
fn paper_sim2_at_1khz_fd_follows_the_ideal_bus() {
    compare("paper-sim2", "paper-sim2-fd-1khz", [5e-4; 3], true);
}

#[test]
fn paper_sim2_at_500hz_classic_follows_the_ideal_bus() {
    compare("paper-sim2", "paper-sim2-classic-500hz", [1e-3; 3], true);
}

#[test]
fn paper_sim1_at_1khz_fd_follows_the_ideal_bus() {
    compare("paper-sim1", "paper-sim1-fd-1khz", [2e-3, 1e-3, 1e-3], false);
}

#[test]
fn without_drive_local_damping_the_paper_gains_diverge_at_1khz() {
    // The same scenario with the drives' loops off: the master's bus loop alone cannot take the
    // wrist's damping, and the run stops (a drive limit, the law, or the plant's divergence).
    let text = armbus_sim::profiles::built_in_text("paper-sim2-fd-1khz").unwrap();
    let s = Scenario::parse(&text.replace("local_damping = true", "local_damping = false"), None).unwrap();
    let mut rig: Rig<7> = rig_for(&s, &builtin_chain(), "gauss").unwrap();
    let mut failed = false;
    while !rig.sim.recording_done() {
        if rig.step().is_err() || rig.master.stop_reason().is_some() {
            failed = true;
            break;
        }
    }
    assert!(failed, "the paper's gains at 1 kHz without drive-local damping must not run");
}

/// `paper-sim2-fd-1khz` with its `[drive]` lines replaced.
fn variant(drive: &str) -> Scenario {
    let text = armbus_sim::profiles::built_in_text("paper-sim2-fd-1khz").unwrap();
    Scenario::parse(&text.replace("local_damping = true\nlocal_loop_hz = 20000", drive), None).unwrap()
}

/// Does the nonlinear simulation run its 5 s without stopping or diverging?
fn simulation_runs(s: &Scenario) -> bool {
    let mut rig: Rig<7> = rig_for(s, &builtin_chain(), "gauss").unwrap();
    while !rig.sim.recording_done() {
        if rig.step().is_err() || rig.master.stop_reason().is_some() {
            return false;
        }
    }
    true
}

#[test]
fn the_gain_checks_verdicts_are_what_the_simulation_does() {
    use armbus_sim::reports::inspect::gains_report;
    let settings = [
        ("local_damping = true\nlocal_loop_hz = 20000", true),
        ("local_damping = false", false),
        ("local_damping = true\nlocal_loop_hz = 10000", false),
        ("local_damping = true\nlocal_loop_hz = 10000\ndamping_fraction = 0.75", true),
        ("local_damping = true\nlocal_loop_hz = 20000\ndamping_fraction = 0.2", false),
    ];
    for (drive, want) in settings {
        let s = variant(drive);
        let r = gains_report::<7>(&s, &builtin_chain(), None, None).unwrap();
        let law = r["laws"].as_array().unwrap().iter().find(|l| l["law"] == "gauss").unwrap().clone();
        let stable = law["stable"].as_bool().unwrap();
        let runs = simulation_runs(&s);
        eprintln!("{drive:?}: spectral radius {}, check {stable}, simulation runs {runs}", law["spectral_radius"]);
        assert_eq!(stable, want, "{drive}: the check");
        assert_eq!(runs, stable, "{drive}: the simulation against the check");
    }
}

#[test]
fn a_drive_with_a_17_bit_encoder_runs_the_gains_the_check_chose() {
    // bus-fd-1khz-real-drive: 17-bit encoder differenced at 20 kHz, 2 kHz filter, 0.2 ms lag; the
    // gains the check chose over Sim 2's path (0.8 of its largest stable scale, 0.43 × the paper's).
    use armbus_sim::reports::inspect::gains_report;
    let s = Scenario::load("bus-fd-1khz-real-drive").unwrap();
    let r = gains_report::<7>(&s, &builtin_chain(), None, None).unwrap();
    let law = &r["laws"][0];
    assert_eq!(law["stable"], true, "{law}");
    assert_eq!(r["configurations"], 21, "the start and Sim 2's path");
    let mut rig: Rig<7> = rig_for(&s, &builtin_chain(), "gauss").unwrap();
    while !rig.sim.recording_done() {
        rig.step().unwrap();
    }
    assert_eq!(rig.master.stop_reason(), None);
    let (tip, _) = rig.sim.plant.tip();
    eprintln!("real drive: tip {tip:?} (the 8.6 N step on 86 N/m: 0.1 m up)");
    // The encoder's quantisation noise costs accuracy, not stability: within 2 cm of the target.
    assert!((tip - nalgebra::Vector3::new(0.55, 0.38, 0.1)).norm() < 0.02, "{tip:?}");
}
