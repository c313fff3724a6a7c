//! The controller and the simulator as two programs on one bus (`armbus control` and
//! `armbus sim`, e.g. on `vcan0`), in lockstep or in real time.
//!
//! # Lockstep
//!
//! The in-process rig's period ([`crate::rig`]) split across a transport. Each side ends its part
//! of a period with a **lockstep marker**, a classic frame with a 29-bit identifier
//! `0x1FFFFF00 + kind` (outside the protocol, which uses 11-bit identifiers only; `armbus decode`
//! names them, drives and the master never see them) whose 8 bytes are the sender's simulated
//! time in µs (7 bytes, little-endian) and a flags byte:
//!
//! | kind | sender | meaning |
//! |---|---|---|
//! | 0 `hello` | controller | start: the simulator polls its drives at t = 0 |
//! | 1 `master-done` | controller | the master's frames of the period starting at t are all sent |
//! | 2 `sim-replied` | simulator | the arm moved to t (= previous t + T) and the replies are sent |
//! | 3 `sim-polled` | simulator | the drives' timers ran at t; flags bit 0: the recording is complete |
//! | 4 `bye` | controller | the run is over |
//!
//! So the frames, their order and every computation are those of the in-process run, and
//! `trajectory.csv` is byte-identical whatever carries the frames; the bus's own timing plays no
//! part. Frames among the drives (a drive's emergency stop) are delivered inside the simulator, as
//! on the in-process bus.
//!
//! # On a bus the simulator plays
//!
//! Two programs in lockstep on a bus the simulator plays (the profiles whose drives act on a frame
//! as it arrives: [`crate::sim::ticked::TickedNode`]), with the same markers.
//!
//! The simulator owns the bus's timing as it owns the arm: it takes the master's frames of a
//! period, and at `master-done` plays them, the drives' own frames of the period (heartbeats) and
//! the drives' answers on its model of the scenario's bus ([`InProcessBus`], timed or ideal: each
//! drive sees a frame at its end, the arm moved there first), exactly as the in-process rigs of these
//! profiles do. It then sends the answers the master has by its deadline, `sim-replied`, the answers that arrive after the
//! deadline but within the period, and (after the arm moved on and recorded) `sim-polled`. Answers
//! the model delivers after the period's end wait for the next period. So the master sees the
//! in-process run's frames in its order at the same points of its cycle, and the simulator's
//! `trajectory.csv` is byte-identical to `armbus demo`'s.
//!
//! # One loop on each side
//!
//! [`serve_lockstep`] is the simulator's side of both, over [`SimulatedNode`] (the simulator's
//! node) and a [`LockstepBus`]: [`Played`] (the profiles whose bus the simulator plays, on its
//! model) or [`Direct`] (armbus' own drives: their frames straight out, the frames they act on
//! among themselves delivered in the simulator).
//!
//! # One controller's side
//!
//! [`control_played_lockstep`] is the controller's side of both: a master's own ways are its
//! [`HostMaster`] items (when it reads a period's replies, [`HostMaster::REPLIES_AT_PERIOD_START`];
//! what it does on bus-off, [`HostMaster::bus_off`]; how it says why a run failed,
//! [`HostMaster::run_failure`]). The native master reads its replies at its period's end, so its
//! deadline offset is the period.

use std::time::Duration;

use armbus_firmware::bus::{BusError, CanBus};
use armbus_protocol::RawFrame;
use serde::Serialize;

use crate::bus::inproc::{deadline_us, InProcessBus, MasterInbox};
use crate::bus::master::HostMaster;
use crate::bus::stats::Percentiles;
use crate::bus::transport::{Transport, TransportError};
use crate::formats::marker::Marker;
use crate::sim::node::{DriveFrames, SimulatedNode};
use crate::sim::plant::PlantError;

/// Why a two-program run stopped early.
#[derive(Debug)]
pub enum LockstepError {
    /// The transport failed.
    Transport(TransportError),
    /// Nothing arrived for the idle timeout.
    Timeout(&'static str),
    /// A marker with an unexpected time: the two sides are not running the same scenario.
    OutOfStep {
        /// The marker.
        marker: &'static str,
        /// Its time, µs.
        got_us: u64,
        /// The time expected, µs.
        want_us: u64,
    },
    /// The arm's dynamics failed.
    Plant(PlantError),
    /// Bring-up did not finish.
    BringUp(String),
}

impl std::fmt::Display for LockstepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Transport(e) => write!(f, "transport: {e}"),
            Self::Timeout(what) => write!(f, "timed out {what}"),
            Self::OutOfStep { marker, got_us, want_us } => {
                write!(f, "out of step: `{marker}` at {got_us} µs, expected {want_us} µs (same scenario and law on both sides?)")
            }
            Self::Plant(e) => write!(f, "the arm's dynamics failed: {e}"),
            Self::BringUp(why) => write!(f, "bring-up failed: {why}"),
        }
    }
}

impl std::error::Error for LockstepError {}

impl From<TransportError> for LockstepError {
    fn from(e: TransportError) -> Self {
        Self::Transport(e)
    }
}

impl From<PlantError> for LockstepError {
    fn from(e: PlantError) -> Self {
        Self::Plant(e)
    }
}

/// Delivers drive frames among the drives, as the in-process ideal bus does, and returns every
/// frame for the wire, in order. Only the frames the other drives act on ([`SimulatedNode::relays`])
/// are delivered: the same outcome, without parsing every reply six times.
fn spread<S: SimulatedNode<N>, const N: usize>(sim: &mut S, now_us: u64, frames: DriveFrames) -> Vec<RawFrame> {
    let mut queue: std::collections::VecDeque<(usize, RawFrame)> = frames.into_iter().collect();
    let mut wire = Vec::new();
    while let Some((from, f)) = queue.pop_front() {
        wire.push(f);
        if sim.relays(&f) {
            queue.extend(sim.receive(now_us, &f, Some(from)));
        }
    }
    wire
}

pub(crate) fn send_all<T: Transport>(t: &mut T, frames: &[RawFrame]) -> Result<(), TransportError> {
    frames.iter().try_for_each(|f| t.send(f))
}

/// What the simulator saw of a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct SimOutcome {
    /// Periods simulated.
    pub periods: u64,
    /// Protocol frames received from the controller.
    pub frames_in: u64,
    /// Frames sent (protocol and markers).
    pub frames_out: u64,
    /// Real time: from a SYNC's reception to the drives' replies built, µs.
    pub sync_handling_us: Option<Percentiles>,
    /// Real time: sending the replies, µs.
    pub reply_send_us: Option<Percentiles>,
    /// Real time: moving the arm one period, µs.
    pub advance_us: Option<Percentiles>,
    /// Real time: when the arm's dynamics failed (s after the first operational cycle), if they did.
    pub diverged_at_s: Option<f64>,
    /// Real time: how they failed.
    pub divergence: Option<String>,
    /// Bus-off reports from the CAN controller (the run went on).
    pub bus_off_reports: u64,
}

pub(crate) fn spread_answers<S: SimulatedNode<N>, const N: usize>(sim: &mut S, answers: DriveFrames) -> Vec<RawFrame> {
    let now = sim.now_us();
    spread(sim, now, answers)
}

/// The master's transmit queue on a host: frames collected, then sent over a [`Transport`].
#[derive(Debug, Default)]
pub struct Outbox(pub Vec<RawFrame>);

impl CanBus for Outbox {
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        self.0.push(*frame);
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        Err(nb::Error::WouldBlock)
    }
}

/// What the controller saw of a lockstep run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ControlOutcome {
    /// Periods run.
    pub periods: u64,
    /// Frames received that were neither protocol frames for the master nor markers.
    pub foreign_frames: u64,
}

/// The simulator's bus in a lockstep run ([`serve_lockstep`]): what becomes of the master's frames
/// and the drives' between the markers. [`Played`]: the simulator plays them on its model of the
/// scenario's bus; [`Direct`]: they go straight out.
pub trait LockstepBus<S: SimulatedNode<N>, const N: usize> {
    /// The start of a period (at `hello`, and after `sim-replied`): the drives' poll; the frames
    /// that go out before `sim-polled`.
    fn poll(&mut self, sim: &mut S) -> Vec<RawFrame>;
    /// A frame of the master's during a period: the frames that go out now.
    fn frame(&mut self, sim: &mut S, f: RawFrame) -> Vec<RawFrame>;
    /// `master-done` at `t`: the period's frames played and the arm moved to t + T; the frames that
    /// go out before `sim-replied` and those that go out after it.
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn period(&mut self, sim: &mut S, t: u64) -> Result<(Vec<RawFrame>, Vec<RawFrame>), PlantError>;
}

/// No bus model: every frame goes out as it is made, the master's frames reach the drives as they
/// arrive, the replies deferred to a period's end go out at its end; of what a drive sends, the
/// frames its fellows act on ([`SimulatedNode::relays`]) are delivered among them here.
#[derive(Debug, Clone, Copy, Default)]
pub struct Direct;

impl<S: SimulatedNode<N>, const N: usize> LockstepBus<S, N> for Direct {
    fn poll(&mut self, sim: &mut S) -> Vec<RawFrame> {
        let polled = sim.poll();
        spread(sim, sim.t_us(), polled)
    }
    fn frame(&mut self, sim: &mut S, f: RawFrame) -> Vec<RawFrame> {
        let answers = sim.receive(sim.t_us(), &f, None);
        spread_answers(sim, answers)
    }
    fn period(&mut self, sim: &mut S, _t: u64) -> Result<(Vec<RawFrame>, Vec<RawFrame>), PlantError> {
        let replies = sim.advance()?;
        Ok((spread(sim, sim.t_us(), replies), Vec::new()))
    }
}

/// The simulator plays the bus on its model of the scenario's ([`InProcessBus`]; see the module
/// docs): the master's frames of a period and the drives' own are played at `master-done`.
pub struct Played<'a> {
    model: &'a mut InProcessBus,
    /// The master's frames of the present period.
    pending: Vec<RawFrame>,
    /// The drives' own frames of the coming period (from its poll).
    polled: DriveFrames,
    /// Answers delivered after their period's end, for the next.
    carried: MasterInbox,
}

impl<'a> Played<'a> {
    /// Plays the frames on `model`.
    pub fn new(model: &'a mut InProcessBus) -> Self {
        Self { model, pending: Vec::new(), polled: Vec::new(), carried: MasterInbox::new() }
    }
}

impl<S: SimulatedNode<N>, const N: usize> LockstepBus<S, N> for Played<'_> {
    fn poll(&mut self, sim: &mut S) -> Vec<RawFrame> {
        self.model.faults.t0_us = sim.t0_us();
        self.polled = sim.poll();
        Vec::new()
    }
    fn frame(&mut self, _sim: &mut S, f: RawFrame) -> Vec<RawFrame> {
        self.pending.push(f);
        Vec::new()
    }
    fn period(&mut self, sim: &mut S, t: u64) -> Result<(Vec<RawFrame>, Vec<RawFrame>), PlantError> {
        let period = sim.period_us();
        let model = &mut *self.model;
        for (j, f) in self.polled.drain(..) {
            model.send(t, Some(j), f);
        }
        for f in self.pending.drain(..) {
            model.send(t, None, f);
        }
        let mut inbox = std::mem::take(&mut self.carried);
        model.run(if model.timed() { t + period } else { t }, sim, &mut inbox);
        sim.advance()?;
        let deadline = deadline_us(model, t, period);
        let mut w: Vec<RawFrame> = Vec::new();
        let mut after: Vec<RawFrame> = Vec::new();
        for (at, f) in inbox {
            if at <= deadline {
                w.push(f);
            } else if at <= t + period {
                after.push(f);
            } else {
                self.carried.push_back((at, f));
            }
        }
        Ok((w, after))
    }
}

/// The simulator's side: serves the drives and the arm on `model` until the controller says `bye`.
///
/// # Errors
/// A transport failure, a silent controller for `idle`, markers out of step, the arm's dynamics.
pub fn serve_lockstep<T: Transport, S: SimulatedNode<N>, B: LockstepBus<S, N>, const N: usize>(
    bus: &mut T,
    sim: &mut S,
    model: &mut B,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    let mut out = SimOutcome::default();
    let mut started = false;
    loop {
        let got = match bus.recv(idle) {
            // The drives' host lost the bus for a while: they cannot send, their watchdogs run.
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
                let mut w = model.poll(sim);
                w.push(Marker::SimPolled.frame(sim.t_us(), u8::from(sim.recording_done())));
                w
            }
            Some((Marker::MasterDone, t, _)) if started => {
                if t != sim.t_us() {
                    return Err(LockstepError::OutOfStep { marker: "master-done", got_us: t, want_us: sim.t_us() });
                }
                let period = sim.period_us();
                let (mut w, after) = model.period(sim, t)?;
                out.periods += 1;
                w.push(Marker::SimReplied.frame(t + period, 0));
                w.extend(after);
                w.extend(model.poll(sim));
                w.push(Marker::SimPolled.frame(sim.t_us(), u8::from(sim.recording_done())));
                w
            }
            Some((Marker::Bye, _, _)) => return Ok(out),
            Some(_) => Vec::new(),
            None if started => {
                out.frames_in += 1;
                model.frame(sim, f)
            }
            None => Vec::new(),
        };
        out.frames_out += wire.len() as u64;
        send_all(bus, &wire)?;
    }
}

/// Reads until `want` at `want_us`, handing every other frame to the master at `now_us`.
fn read_until_played<T: Transport, M: HostMaster>(
    bus: &mut T,
    master: &mut M,
    now_us: u64,
    want: Marker,
    want_us: u64,
    idle: Duration,
) -> Result<u8, LockstepError> {
    loop {
        let got = match bus.recv(idle) {
            // The controller went bus-off: the master does what it does then (and the run goes on).
            Err(TransportError::BusOff) => {
                master.bus_off();
                continue;
            }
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

/// The controller's side: the master with period `period_us` and its deadline
/// `deadline_offset_us` into each period, until the simulator reports its recording complete (or
/// `max_periods` pass).
///
/// # Errors
/// A transport failure, a silent simulator for `idle`, markers out of step, a bring-up that fails
/// or never finishes.
pub fn control_played_lockstep<T: Transport, M: HostMaster>(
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
        match read_until_played(bus, master, t, Marker::SimPolled, t, Duration::from_millis(200)) {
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
        let replies_at = if M::REPLIES_AT_PERIOD_START { t } else { deadline };
        read_until_played(bus, master, replies_at, Marker::SimReplied, t + period_us, idle)?;
        master.end_cycle(deadline);
        t += period_us;
        out.periods += 1;
        let flags = read_until_played(bus, master, t, Marker::SimPolled, t, idle)?;
        let failed = master.failed();
        let exhausted = out.periods >= max_periods;
        if flags & 1 != 0 || failed || exhausted {
            bus.send(&Marker::Bye.frame(t, 0))?;
        }
        if flags & 1 != 0 {
            return Ok(out);
        }
        if failed || exhausted {
            return Err(LockstepError::BringUp(master.run_failure(out.periods, exhausted)));
        }
    }
}
