//! The armbus controller on an emulated Cortex-M7 (QEMU `mps2-an500`, semihosting).
//!
//! Runs Eq 19 and Eq 20 in f32 on the built-in arm at the eight reference states, compares every
//! actuator torque with the host's f64 value (`vectors.rs`) within `TOL`, measures the instructions
//! per control step (QEMU `-icount shift=0`: one instruction per ns of virtual time; SysTick at
//! 25 MHz ticks once per 40 instructions), and the stack high-water mark (the stack is painted
//! before the first step). Prints the results and exits 0 on success, 1 on any mismatch.
#![no_std]
#![no_main]

mod cia402;
mod common;
mod damiao;
mod measure;
mod motion;
mod replay;
mod replay_types;
mod vectors;

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Measured, Reference, Terms};
use armbus_firmware::model::Model;
use common::{halt, paint_stack, stack_high_water};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use measure::{start_systick, ticks_of, Capture, INSNS_PER_TICK};
use nalgebra::SVector;

/// Replays the frames the host's f64 master received into an f32 master here and checks that it
/// sends the same frames: identical except the cycle frames' torques, which must agree within
/// `TOL · max(1, |τ|)` plus 2 LSB.
fn replay(syst: &mut cortex_m::peripheral::SYST) -> bool {
    use armbus_firmware::runtime::{Master, Phase, RuntimeConfig};
    use armbus_protocol::{BusKind, Layout, Message, NodeId, RawFrame};
    use replay_types::{Ev, F};
    let raw = |f: &F| RawFrame::new_standard(f.id, f.data, f.fd, f.brs);
    let layout = Layout::r2(BusKind::Fd { brs: true });
    let model = Model::<f32, 7>::r2();
    let q0 = SVector::<f32, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let ctl = Controller::new(model, Law::Gauss, Gains::isotropic(50.0, 0.2, 0.05));
    let config = RuntimeConfig { period_us: 1000, command_delay_periods: 1, ..Default::default() };
    let Ok(mut m) = Master::new(layout, ctl, reference, config) else {
        hprintln!("replay: bad layout");
        return false;
    };
    let mut bus = Capture(heapless::Deque::new());
    let (mut frames, mut cycle_frames, mut bad) = (0u32, 0u32, 0u32);
    let mut worst = 0.0f64;
    let mut end_ticks = 0u32;
    let mut end_calls = 0u32;
    for e in replay::EVENTS.iter() {
        match e {
            Ev::Rx(t, f) => {
                if let Some(r) = raw(f) {
                    m.handle_frame(*t, &r);
                }
            }
            Ev::Start(t) => {
                m.start_cycle(*t);
                m.flush(&mut bus);
            }
            Ev::End(t) => {
                let operational = m.phase() == Phase::Operational;
                let dt = ticks_of(syst, || m.end_cycle(*t));
                if operational {
                    end_ticks += dt;
                    end_calls += 1;
                }
                m.flush(&mut bus);
            }
            Ev::Tx(want) => {
                frames += 1;
                let (Some(got), Some(want)) = (bus.0.pop_front(), raw(want)) else {
                    bad += 1;
                    continue;
                };
                let same_kind = got.raw_id() == want.raw_id()
                    && got.fd() == want.fd()
                    && got.payload().len() == want.payload().len();
                match (Message::from_fd_frame(&layout, &got), Message::from_fd_frame(&layout, &want)) {
                    (Ok(Message::Cycle { repr: a, .. }), Ok(Message::Cycle { repr: b, .. })) if same_kind => {
                        cycle_frames += 1;
                        if a.counter != b.counter || a.torques().len() != b.torques().len() {
                            bad += 1;
                        }
                        for (j, (x, y)) in a.torques().iter().zip(b.torques()).enumerate() {
                            let Some(node) = NodeId::new(j as u8 + 1) else { continue };
                            let fx = layout.command_torque(node);
                            let (tx, ty) = (fx.decode::<f64>(i32::from(*x)), fx.decode::<f64>(i32::from(*y)));
                            let lsb = fx.decode::<f64>(1);
                            let d = if tx > ty { tx - ty } else { ty - tx };
                            let scale = 1.0f64.max(if ty < 0.0 { -ty } else { ty });
                            let e = d / scale;
                            if e > worst {
                                worst = e;
                            }
                            if d > vectors::TOL * scale + 2.0 * lsb {
                                bad += 1;
                            }
                        }
                    }
                    _ => {
                        if !same_kind || got.payload() != want.payload() {
                            bad += 1;
                        }
                    }
                }
            }
        }
    }
    let ok = bad == 0 && bus.0.is_empty() && m.phase() == Phase::Operational;
    hprintln!(
        "replay: {} frames compared ({} cycle frames), {} mismatches, worst torque error {:e} (relative), phase {:?}; runtime end_cycle (law included) {} instructions",
        frames,
        cycle_frames,
        bad,
        worst,
        m.phase(),
        end_ticks * INSNS_PER_TICK / end_calls.max(1)
    );
    ok
}

#[entry]
fn main() -> ! {
    let (lo, top) = paint_stack();
    let mut cp = cortex_m::Peripherals::take().unwrap_or_else(|| {
        debug::exit(debug::EXIT_FAILURE);
        halt()
    });
    start_systick(&mut cp.SYST);

    // Calibration: 2 instructions per iteration (subs, bne).
    let n = 100_000u32;
    let t = ticks_of(&mut cp.SYST, || {
        // SAFETY: a register-only countdown loop.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!("1:", "subs {0}, #1", "bne 1b", inout(reg) n => _);
        }
    });
    let measured = (2 * n + t / 2) / t.max(1);
    hprintln!("calibration: {} instructions in {} SysTick ticks: {} instructions per tick", 2 * n, t, measured);
    if measured.abs_diff(INSNS_PER_TICK) > 1 {
        hprintln!("result: FAIL (run under qemu -icount shift=0)");
        debug::exit(debug::EXIT_FAILURE);
    }

    let model = Model::<f32, 7>::r2();
    let q0 = SVector::<f32, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let mut data = Data::<f32, 7>::default();
    let reference = Reference::hold(&model, &mut data, &q0);
    let mut ok = true;
    for (name, law) in [("eq19", Law::MinAcceleration), ("eq20", Law::Gauss)] {
        let ctl = Controller::new(model, law, Gains::paper_sim2());
        let mut worst = 0.0f64;
        let mut ticks_total = 0u32;
        let mut damped_ticks = 0u32;
        let mut step_in_ticks = 0u32;
        let mut terms = Terms::zeroed();
        for case in vectors::CASES.iter() {
            let m = Measured::state(SVector::from_column_slice(&case.q), SVector::from_column_slice(&case.qd));
            let mut out = None;
            let t = ticks_of(&mut cp.SYST, || out = Some(ctl.step(&mut data, &m, &reference)));
            ticks_total += t;
            // The step with the diagonal of the law's velocity gain (what the drives' local
            // damping loops take, issue 17), as the master runs it: one factor for both.
            let mut d = None;
            damped_ticks += ticks_of(&mut cp.SYST, || {
                d = Some(ctl.step_damped_in(&mut data, &mut terms, &m, &reference, Some(1.0)))
            });
            step_in_ticks += ticks_of(&mut cp.SYST, || {
                let _ = ctl.step_in(&mut data, &mut terms, &m, &reference);
            });
            if !matches!(d, Some(Ok((_, Some(v)))) if v.iter().all(|x| x.is_finite() && *x >= 0.0)) {
                ok = false;
                hprintln!("ERROR {} {}: no local damping", name, case.name);
            }
            let want = if name == "eq19" { &case.eq19 } else { &case.eq20 };
            let scale = want.iter().fold(1.0f64, |a, x| a.max(if *x < 0.0 { -*x } else { *x }));
            match out {
                Some(Ok(c)) => {
                    for (got, w) in c.torque_nm.iter().zip(want.iter()) {
                        let e = (f64::from(*got) - w) / scale;
                        let e = if e < 0.0 { -e } else { e };
                        if e > worst {
                            worst = e;
                        }
                        if e > vectors::TOL {
                            ok = false;
                            hprintln!("MISMATCH {} {}: {} vs {}", name, case.name, got, w);
                        }
                    }
                }
                _ => {
                    ok = false;
                    hprintln!("ERROR {} {}: no torque", name, case.name);
                }
            }
        }
        let n = vectors::CASES.len() as u32;
        hprintln!(
            "{}: {} states, worst relative error {:e} (tolerance {:e}); {} instructions per step (mean, ±40)",
            name,
            n,
            worst,
            vectors::TOL,
            ticks_total * INSNS_PER_TICK / n
        );
        hprintln!(
            "{}: step with the velocity-gain diagonal (local damping) {} instructions (mean, ±40); the step alone {}, so the diagonal {}",
            name,
            damped_ticks * INSNS_PER_TICK / n,
            step_in_ticks * INSNS_PER_TICK / n,
            damped_ticks.saturating_sub(step_in_ticks) * INSNS_PER_TICK / n
        );
        // Near a singularity (the straight elbow, J4 = 0.001) the damped least squares is on and
        // Eq 20's diagonal takes its general path instead of J's null line: the worst case.
        let q = SVector::<f32, 7>::from_column_slice(&[0.1, 0.2, 0.0, 0.001, 0.3, 0.2, 0.1]);
        let m = Measured::state(q, SVector::from_element(0.1));
        let mut d = None;
        let near =
            ticks_of(&mut cp.SYST, || d = Some(ctl.step_damped_in(&mut data, &mut terms, &m, &reference, Some(1.0))));
        let alone = ticks_of(&mut cp.SYST, || {
            let _ = ctl.step_in(&mut data, &mut terms, &m, &reference);
        });
        match d {
            Some(Ok((c, Some(v)))) if c.damping > 0.0 && v.iter().all(|x| x.is_finite() && *x >= 0.0) => hprintln!(
                "{}: near a singularity (damped least squares on) the step with the diagonal {} instructions (±40); the step alone {}",
                name,
                near * INSNS_PER_TICK,
                alone * INSNS_PER_TICK
            ),
            _ => {
                ok = false;
                hprintln!("ERROR {}: no damped step with local damping near the singularity", name);
            }
        }
    }
    ok &= replay(&mut cp.SYST);
    ok &= damiao::damiao(&mut cp.SYST);
    ok &= cia402::cia402(&mut cp.SYST);
    ok &= motion::motion(&mut cp.SYST);
    let stack = stack_high_water(lo, top);
    hprintln!("stack high-water mark: {} bytes", stack);
    hprintln!("result: {}", if ok { "PASS" } else { "FAIL" });
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    halt()
}
