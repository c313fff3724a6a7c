//! The Damiao profile as two programs in lockstep (`armbus sim` and `armbus control` on a scenario
//! with `[bus] profile = "damiao"`), with the markers of [`super::lockstep`].
//!
//! The simulator owns the bus's timing as it owns the arm: it takes the master's frames of a
//! period, and at `master-done` plays them and the motors' answers on its model of the scenario's
//! bus ([`InProcessBus`], timed or ideal: each motor sees its command at the frame's end, the arm
//! moved there first), exactly as the in-process [`crate::rig::damiao::DamiaoRig`] does. It then
//! sends the answers the master has by its deadline, `sim-replied`, the answers that arrive after
//! the deadline but within the period, and (after the arm moved on and recorded) `sim-polled`.
//! Answers the model delivers after the period's end wait for the next period. So the master sees
//! the in-process run's frames in its order at the same points of its cycle, and the simulator's
//! `trajectory.csv` is byte-identical to `armbus demo`'s.

use std::time::Duration;

use armbus_firmware::runtime::damiao::{DamiaoMaster, DamiaoPhase};
use armbus_protocol::RawFrame;

use super::inproc::{InProcessBus, MasterInbox};
use super::lockstep::{send_all, ControlOutcome, LockstepError, Outbox, SimOutcome};
use super::transport::{Transport, TransportError};
use crate::formats::marker::Marker;
use crate::rig::damiao::deadline_us;
use crate::sim::motors::MotorNode;

/// The simulator's side: serves the motors and the arm until the controller says `bye`.
///
/// # Errors
/// A transport failure, a silent controller for `idle`, markers out of step, the arm's dynamics.
pub fn serve_damiao_lockstep<T: Transport, const N: usize>(
    bus: &mut T,
    sim: &mut MotorNode<N>,
    model: &mut InProcessBus,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    let mut out = SimOutcome::default();
    let mut started = false;
    let mut pending: Vec<RawFrame> = Vec::new();
    // Answers delivered after their period's end, for the next.
    let mut carried = MasterInbox::new();
    loop {
        let got = match bus.recv(idle) {
            Err(TransportError::BusOff) => {
                out.bus_off_reports += 1;
                continue;
            }
            other => other?,
        };
        let Some(f) = got else {
            return Err(LockstepError::Timeout(if started {
                "waiting for the controller"
            } else {
                "waiting for the controller's hello"
            }));
        };
        let wire = match Marker::parse(&f) {
            Some((Marker::Hello, _, _)) if !started => {
                started = true;
                model.faults.t0_us = sim.t0_us;
                sim.poll();
                vec![Marker::SimPolled.frame(sim.t_us, u8::from(sim.recording_done()))]
            }
            Some((Marker::MasterDone, t, _)) if started => {
                if t != sim.t_us {
                    return Err(LockstepError::OutOfStep { marker: "master-done", got_us: t, want_us: sim.t_us });
                }
                let period = sim.period_us;
                for f in pending.drain(..) {
                    model.send(t, None, f);
                }
                let mut inbox = std::mem::take(&mut carried);
                model.run(if model.timed() { t + period } else { t }, sim, &mut inbox);
                sim.advance()?;
                out.periods += 1;
                let deadline = deadline_us(model, t, period);
                let mut w: Vec<RawFrame> = Vec::new();
                let mut after: Vec<RawFrame> = Vec::new();
                for (at, f) in inbox {
                    if at <= deadline {
                        w.push(f);
                    } else if at <= t + period {
                        after.push(f);
                    } else {
                        carried.push_back((at, f));
                    }
                }
                w.push(Marker::SimReplied.frame(t + period, 0));
                w.extend(after);
                model.faults.t0_us = sim.t0_us;
                sim.poll();
                w.push(Marker::SimPolled.frame(sim.t_us, u8::from(sim.recording_done())));
                w
            }
            Some((Marker::Bye, _, _)) => return Ok(out),
            Some(_) => Vec::new(),
            None if started => {
                out.frames_in += 1;
                pending.push(f);
                Vec::new()
            }
            None => Vec::new(),
        };
        out.frames_out += wire.len() as u64;
        send_all(bus, &wire)?;
    }
}

/// Reads until `want` at `want_us`, handing every other frame to the master at `now_us`.
fn read_until<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut DamiaoMaster<f64, N>,
    now_us: u64,
    want: Marker,
    want_us: u64,
    idle: Duration,
) -> Result<u8, LockstepError> {
    loop {
        let got = match bus.recv(idle) {
            Err(TransportError::BusOff) => continue,
            other => other?,
        };
        let f = got.ok_or(LockstepError::Timeout("waiting for the simulator"))?;
        match Marker::parse(&f) {
            Some((m, t, flags)) if m == want => {
                if t != want_us {
                    return Err(LockstepError::OutOfStep { marker: m.name(), got_us: t, want_us });
                }
                return Ok(flags);
            }
            Some(_) => {}
            None => master.handle_frame(now_us, &f),
        }
    }
}

/// The controller's side: the Damiao master with period `period_us` and its deadline
/// `deadline_offset_us` into each period, until the simulator reports its recording complete (or
/// `max_periods` pass).
///
/// # Errors
/// A transport failure, a silent simulator for `idle`, markers out of step, a bring-up that fails
/// or never finishes.
pub fn control_damiao_lockstep<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut DamiaoMaster<f64, N>,
    period_us: u64,
    deadline_offset_us: u64,
    idle: Duration,
    max_periods: u64,
) -> Result<ControlOutcome, LockstepError> {
    let mut out = ControlOutcome::default();
    let mut t = 0u64;
    let since = std::time::Instant::now();
    loop {
        bus.send(&Marker::Hello.frame(0, 0))?;
        match read_until(bus, master, t, Marker::SimPolled, t, Duration::from_millis(200)) {
            Ok(_) => break,
            Err(LockstepError::Timeout(_)) if since.elapsed() < idle => {}
            Err(e) => return Err(e),
        }
    }
    loop {
        master.start_cycle(t);
        let mut ob = Outbox::default();
        master.flush(&mut ob);
        send_all(bus, &ob.0)?;
        bus.send(&Marker::MasterDone.frame(t, 0))?;
        let deadline = t + deadline_offset_us;
        read_until(bus, master, deadline, Marker::SimReplied, t + period_us, idle)?;
        master.end_cycle(deadline);
        t += period_us;
        out.periods += 1;
        let flags = read_until(bus, master, t, Marker::SimPolled, t, idle)?;
        let failed = matches!(master.phase(), DamiaoPhase::Failed);
        if flags & 1 != 0 || failed || out.periods >= max_periods {
            bus.send(&Marker::Bye.frame(t, 0))?;
        }
        if flags & 1 != 0 {
            return Ok(out);
        }
        if failed || out.periods >= max_periods {
            return Err(LockstepError::BringUp(format!(
                "after {} periods the master is in {:?} ({:?})",
                out.periods,
                master.phase(),
                master.stop_reason()
            )));
        }
    }
}
