//! What each drive quality allows at a 1 kHz CAN FD bus with the bus's one-period delay, on the
//! default arm over the configurations Sim 2 passes through (every 0.25 s of the ideal-bus Eq 20
//! run, 20 configurations: the margins of a real drive's loop change along the path, and the start
//! pose alone overstates them), by the exact discrete-time gain check (`docs/control.md`, the
//! table of drive qualities): for each damping fraction (steps of 0.1), the largest scale of the
//! paper's gains (K = 200, B = 80, Sim 2's joint gains, all scaled together; steps of 0.02, up to
//! one) at which the loop is stable (spectral radius < 1) at every configuration, and the
//! fractions that reach the best. `--print-path` prints the configurations (for a `[gain_check]` table).
//!
//! `cargo run --release -p armbus-sim --example drive_quality`

use armbus_firmware::law::{Controller, Gains, Law};
use armbus_firmware::model::Model;
use armbus_protocol::BusKind;
use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::native::rig::{rig_for, Rig};
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::reports::discrete::{check_at_fixed, DriveLoop};
use armbus_sim::rig::assemble::{builtin_chain, damped_layout_for_kind};
use nalgebra::SVector;

/// The joint configurations of the ideal-bus `paper-sim2` Eq 20 run, every 0.25 s.
pub fn sim2_path() -> Vec<SVector<f64, 7>> {
    let s = Scenario::load("paper-sim2").expect("built-in scenario");
    let mut rig: Rig<7> = rig_for(&s, &builtin_chain(), "gauss").expect("rig");
    let mut path = Vec::new();
    let mut k = 0u64;
    while !rig.sim.recording_done() {
        if rig.sim.t0_us.is_some() {
            if k.is_multiple_of(2500) {
                path.push(rig.sim.plant.q_rad);
            }
            k += 1;
        }
        rig.step().expect("step");
    }
    path
}

fn main() {
    let path = sim2_path();
    if std::env::args().any(|a| a == "--print-path") {
        for q in &path {
            let v: Vec<String> = q.iter().map(|x| format!("{x:.6}")).collect();
            println!("[{}],", v.join(", "));
        }
        return;
    }
    let layout = damped_layout_for_kind(7, BusKind::Fd { brs: true }).expect("layout");
    let qualities = [
        ("exact sensing, no lag", 0u32, 0.0, 0.0),
        ("20-bit encoder, 5 kHz filter, 0.05 ms lag", 1 << 20, 5000.0, 5e-5),
        ("17-bit encoder, 2 kHz filter, 0.2 ms lag", 1 << 17, 2000.0, 2e-4),
        ("14-bit encoder, 1 kHz filter, 0.5 ms lag", 1 << 14, 1000.0, 5e-4),
    ];
    println!("| drive | largest scale of the paper's gains | damping fractions that take it | largest scale at fraction 0 (bus loop only) |");
    println!("|---|---|---|---|");
    for (name, counts, filter, lag) in qualities {
        let mut per_fraction = Vec::new();
        for fi in 0..=10 {
            let fraction = f64::from(fi) * 0.1;
            let drive = DriveLoop {
                local_damping: true,
                local_loop_hz: 20_000.0,
                damping_fraction: fraction,
                encoder_counts_per_rev: counts,
                velocity_filter_hz: filter,
                torque_lag_s: lag,
                ..Default::default()
            };
            let mut largest = 0.0;
            for si in (1..=50).rev() {
                let scale = f64::from(si) * 0.02;
                let mut g = Gains::<f64, 7>::paper_sim2();
                g.stiffness *= scale;
                g.damping *= scale;
                g.joint_stiffness *= scale;
                g.joint_damping *= scale;
                let ctl = Controller::new(Model::<f64, 7>::r2(), Law::Gauss, g);
                let stable = path.iter().all(|q| {
                    check_at_fixed(&ctl, q, 1e-3, 1.0, &drive, Some(&layout), q).is_ok_and(|r| r.spectral_radius < 1.0)
                });
                if stable {
                    largest = scale;
                    break;
                }
            }
            per_fraction.push((fraction, largest));
        }
        let best = per_fraction.iter().map(|x| x.1).fold(0.0f64, f64::max);
        let band: Vec<f64> = per_fraction.iter().filter(|x| x.1 == best).map(|x| x.0).collect();
        let (lo, hi) = (band.first().copied().unwrap_or(0.0), band.last().copied().unwrap_or(0.0));
        println!("| {name} | {best:.2} | {lo:.2} ..= {hi:.2} | {:.2} |", per_fraction[0].1);
    }
}
