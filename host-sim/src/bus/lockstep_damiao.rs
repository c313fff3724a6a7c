//! Two programs in lockstep on a bus the simulator plays (`armbus sim` and `armbus control` on a
//! scenario with `[bus] profile = "damiao"` or `"cia402"`), with the markers of [`super::lockstep`].
//!
//! The simulator owns the bus's timing as it owns the arm: it takes the master's frames of a
//! period, and at `master-done` plays them, the drives' own frames of the period (heartbeats) and
//! the drives' answers on its model of the scenario's bus ([`InProcessBus`], timed or ideal: each
//! drive sees a frame at its end, the arm moved there first), exactly as the in-process rigs
//! ([`crate::rig::damiao::DamiaoRig`], [`crate::rig::cia402::Cia402Rig`]) do. It then sends the
//! answers the master has by its deadline, `sim-replied`, the answers that arrive after the
//! deadline but within the period, and (after the arm moved on and recorded) `sim-polled`. Answers
//! the model delivers after the period's end wait for the next period. So the master sees the
//! in-process run's frames in its order at the same points of its cycle, and the simulator's
//! `trajectory.csv` is byte-identical to `armbus demo`'s.
//!
//! One pair of functions for every such profile, over [`PlayedNode`] (the simulator's node) and
//! [`PlayedMaster`] (the firmware master).

use std::time::Duration;

use armbus_firmware::runtime::cia402::{Cia402Master, Cia402Phase};
use armbus_firmware::runtime::damiao::{DamiaoMaster, DamiaoPhase};
use armbus_protocol::RawFrame;

use super::inproc::{BusNode, InProcessBus, MasterInbox};
use super::lockstep::{send_all, ControlOutcome, LockstepError, Outbox, SimOutcome};
use super::transport::{Transport, TransportError};
use crate::formats::marker::Marker;
use crate::rig::damiao::deadline_us;
use crate::sim::drives402::Cia402Node;
use crate::sim::motors::MotorNode;
use crate::sim::node::DriveFrames;
use crate::sim::plant::PlantError;

/// The simulator's node on a played bus: its period's start, its end, its clock.
pub trait PlayedNode: BusNode {
    /// The start of a period: the drives' own frames of it (heartbeats; none on Damiao motors), a
    /// row of the recording.
    fn poll(&mut self) -> DriveFrames;
    /// Moves the arm to the period's end.
    ///
    /// # Errors
    /// The arm's dynamics.
    fn advance(&mut self) -> Result<(), PlantError>;
    /// Simulated time at the present period's start, µs.
    fn t_us(&self) -> u64;
    /// Scenario time 0, µs, once the arm is released.
    fn t0_us(&self) -> Option<u64>;
    /// `true` once the recorder has its last row.
    fn recording_done(&self) -> bool;
}

impl<const N: usize> PlayedNode for MotorNode<N> {
    fn poll(&mut self) -> DriveFrames {
        MotorNode::poll(self)
    }
    fn advance(&mut self) -> Result<(), PlantError> {
        MotorNode::advance(self)
    }
    fn t_us(&self) -> u64 {
        self.t_us
    }
    fn t0_us(&self) -> Option<u64> {
        self.t0_us
    }
    fn recording_done(&self) -> bool {
        MotorNode::recording_done(self)
    }
}

impl<const N: usize> PlayedNode for Cia402Node<N> {
    fn poll(&mut self) -> DriveFrames {
        Cia402Node::poll(self)
    }
    fn advance(&mut self) -> Result<(), PlantError> {
        Cia402Node::advance(self)
    }
    fn t_us(&self) -> u64 {
        self.t_us
    }
    fn t0_us(&self) -> Option<u64> {
        self.t0_us
    }
    fn recording_done(&self) -> bool {
        self.recorder.as_ref().is_some_and(|r| r.done())
    }
}

/// The firmware master of a played bus, as the lockstep drives it.
pub trait PlayedMaster {
    /// The start of a period.
    fn start_cycle(&mut self, now_us: u64);
    /// A frame from the bus.
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame);
    /// The period's deadline.
    fn end_cycle(&mut self, now_us: u64);
    /// Its queued frames.
    fn flush(&mut self, bus: &mut Outbox);
    /// `true` once its bring-up failed.
    fn failed(&self) -> bool;
    /// Its phase and stop reason, for a message.
    fn describe(&self) -> String;
    /// Stops as after an anomaly (the operator's stop).
    fn request_stop(&mut self);
}

impl<const N: usize> PlayedMaster for DamiaoMaster<f64, N> {
    fn start_cycle(&mut self, now_us: u64) {
        DamiaoMaster::start_cycle(self, now_us);
    }
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        DamiaoMaster::handle_frame(self, now_us, f);
    }
    fn end_cycle(&mut self, now_us: u64) {
        DamiaoMaster::end_cycle(self, now_us);
    }
    fn flush(&mut self, bus: &mut Outbox) {
        DamiaoMaster::flush(self, bus);
    }
    fn request_stop(&mut self) {
        DamiaoMaster::request_stop(self);
    }
    fn failed(&self) -> bool {
        matches!(self.phase(), DamiaoPhase::Failed)
    }
    fn describe(&self) -> String {
        format!("{:?} ({:?})", self.phase(), self.stop_reason())
    }
}

impl<const N: usize> PlayedMaster for Cia402Master<f64, N> {
    fn start_cycle(&mut self, now_us: u64) {
        Cia402Master::start_cycle(self, now_us);
    }
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        Cia402Master::handle_frame(self, now_us, f);
    }
    fn end_cycle(&mut self, now_us: u64) {
        Cia402Master::end_cycle(self, now_us);
    }
    fn flush(&mut self, bus: &mut Outbox) {
        Cia402Master::flush(self, bus);
    }
    fn request_stop(&mut self) {
        Cia402Master::request_stop(self);
    }
    fn failed(&self) -> bool {
        matches!(self.phase(), Cia402Phase::Failed)
    }
    fn describe(&self) -> String {
        format!("{:?} ({:?})", self.phase(), self.stop_reason())
    }
}

/// The simulator's side: serves the drives and the arm until the controller says `bye`.
///
/// # Errors
/// A transport failure, a silent controller for `idle`, markers out of step, the arm's dynamics.
pub fn serve_played_lockstep<T: Transport, S: PlayedNode>(
    bus: &mut T,
    sim: &mut S,
    model: &mut InProcessBus,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    let mut out = SimOutcome::default();
    let mut started = false;
    let mut pending: Vec<RawFrame> = Vec::new();
    // The drives' own frames of the coming period (from its poll).
    let mut polled: DriveFrames = Vec::new();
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
                model.faults.t0_us = sim.t0_us();
                polled = sim.poll();
                vec![Marker::SimPolled.frame(sim.t_us(), u8::from(sim.recording_done()))]
            }
            Some((Marker::MasterDone, t, _)) if started => {
                if t != sim.t_us() {
                    return Err(LockstepError::OutOfStep { marker: "master-done", got_us: t, want_us: sim.t_us() });
                }
                let period = sim.period_us();
                for (j, f) in polled.drain(..) {
                    model.send(t, Some(j), f);
                }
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
                model.faults.t0_us = sim.t0_us();
                polled = sim.poll();
                w.push(Marker::SimPolled.frame(sim.t_us(), u8::from(sim.recording_done())));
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
fn read_until<T: Transport, M: PlayedMaster>(
    bus: &mut T,
    master: &mut M,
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

/// The simulator's side on the Damiao profile ([`serve_played_lockstep`]).
///
/// # Errors
/// As [`serve_played_lockstep`].
pub fn serve_damiao_lockstep<T: Transport, const N: usize>(
    bus: &mut T,
    sim: &mut MotorNode<N>,
    model: &mut InProcessBus,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    serve_played_lockstep(bus, sim, model, idle)
}

/// The controller's side on the Damiao profile ([`control_played_lockstep`]).
///
/// # Errors
/// As [`control_played_lockstep`].
pub fn control_damiao_lockstep<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut DamiaoMaster<f64, N>,
    period_us: u64,
    deadline_offset_us: u64,
    idle: Duration,
    max_periods: u64,
) -> Result<ControlOutcome, LockstepError> {
    control_played_lockstep(bus, master, period_us, deadline_offset_us, idle, max_periods)
}

/// The controller's side: the master with period `period_us` and its deadline
/// `deadline_offset_us` into each period, until the simulator reports its recording complete (or
/// `max_periods` pass).
///
/// # Errors
/// A transport failure, a silent simulator for `idle`, markers out of step, a bring-up that fails
/// or never finishes.
pub fn control_played_lockstep<T: Transport, M: PlayedMaster>(
    bus: &mut T,
    master: &mut M,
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
        let failed = master.failed();
        if flags & 1 != 0 || failed || out.periods >= max_periods {
            bus.send(&Marker::Bye.frame(t, 0))?;
        }
        if flags & 1 != 0 {
            return Ok(out);
        }
        if failed || out.periods >= max_periods {
            return Err(LockstepError::BringUp(format!(
                "after {} periods the master is in {}",
                out.periods,
                master.describe()
            )));
        }
    }
}
