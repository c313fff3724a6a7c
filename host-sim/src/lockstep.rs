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
//! # Real time
//!
//! The controller runs the cycle from a clock ([`control_realtime`]): cycle frame at every
//! period, replies collected until all N are in or the deadline (T − 100 µs), law, next period.
//! The simulator is SYNC-driven ([`serve_realtime`]): at each SYNC the drives latch and reply at
//! once, take the cycle's commands (on receipt), and once the cycle's last frame is in the arm
//! moves one period under them — so the state answering the next SYNC is one period later (one
//! period of command delay, as on a real bus). The drives' timers (watchdog, heartbeat) run on the
//! wall clock.

use std::time::{Duration, Instant};

use armbus_firmware::bus::{BusError, CanBus};
use armbus_firmware::runtime::{Master, Phase};
use armbus_protocol::RawFrame;
use serde::Serialize;

use crate::plant::PlantError;
use crate::sim::{DriveFrames, SimNode};
use crate::transport::{Transport, TransportError};

/// Base of the lockstep markers' 29-bit identifiers.
pub const MARKER_BASE: u32 = 0x1FFF_FF00;

/// A lockstep marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// Controller: start.
    Hello = 0,
    /// Controller: the period's frames are sent.
    MasterDone = 1,
    /// Simulator: the arm moved, replies sent.
    SimReplied = 2,
    /// Simulator: timers ran.
    SimPolled = 3,
    /// Controller: the run is over.
    Bye = 4,
}

impl Marker {
    /// The marker's name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Hello => "hello",
            Self::MasterDone => "master-done",
            Self::SimReplied => "sim-replied",
            Self::SimPolled => "sim-polled",
            Self::Bye => "bye",
        }
    }

    /// The frame of this marker at `t_us` with `flags`.
    pub fn frame(self, t_us: u64, flags: u8) -> RawFrame {
        use armbus_protocol::FdFrame as _;
        let mut data = [0u8; 8];
        data[..7].copy_from_slice(&t_us.to_le_bytes()[..7]);
        data[7] = flags;
        let id = embedded_can::ExtendedId::new(MARKER_BASE + self as u32).map(embedded_can::Id::Extended);
        id.and_then(|id| RawFrame::new_frame(id, &data, false, false)).unwrap_or_else(|| {
            // Unreachable: the identifier and length are valid by construction.
            RawFrame::new_standard(0, &[], false, false).unwrap_or_else(|| unreachable!())
        })
    }

    /// A marker frame's kind, time and flags; `None` for any other frame.
    pub fn parse(f: &RawFrame) -> Option<(Marker, u64, u8)> {
        if !f.is_extended() || f.fd() || f.payload().len() != 8 {
            return None;
        }
        let kind = match f.raw_id().checked_sub(MARKER_BASE)? {
            0 => Self::Hello,
            1 => Self::MasterDone,
            2 => Self::SimReplied,
            3 => Self::SimPolled,
            4 => Self::Bye,
            _ => return None,
        };
        let p = f.payload();
        let mut t = [0u8; 8];
        t[..7].copy_from_slice(&p[..7]);
        Some((kind, u64::from_le_bytes(t), p[7]))
    }
}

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
/// frame for the wire, in order. Of what a drive sends, the other drives act only on an emergency
/// stop (the rest is ignored by §6.2's table), so only that is delivered here: the same outcome,
/// without parsing every reply six times.
fn spread<const N: usize>(sim: &mut SimNode<N>, now_us: u64, frames: DriveFrames) -> Vec<RawFrame> {
    let mut queue: std::collections::VecDeque<(usize, RawFrame)> = frames.into_iter().collect();
    let mut wire = Vec::new();
    while let Some((from, f)) = queue.pop_front() {
        wire.push(f);
        if !f.is_extended() && f.raw_id() == 0x000 {
            queue.extend(sim.receive(now_us, &f, Some(from)));
        }
    }
    wire
}

fn send_all<T: Transport>(t: &mut T, frames: &[RawFrame]) -> Result<(), TransportError> {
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

/// The simulator's side of a lockstep run: serves until the controller says `bye`.
///
/// # Errors
/// A transport failure, a silent controller for `idle`, markers out of step, the arm's dynamics.
pub fn serve_lockstep<T: Transport, const N: usize>(
    bus: &mut T,
    sim: &mut SimNode<N>,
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
                let polled = sim.poll();
                let mut w = spread(sim, sim.t_us, polled);
                w.push(Marker::SimPolled.frame(sim.t_us, u8::from(sim.recording_done())));
                w
            }
            Some((Marker::MasterDone, t, _)) if started => {
                if t != sim.t_us {
                    return Err(LockstepError::OutOfStep { marker: "master-done", got_us: t, want_us: sim.t_us });
                }
                let replies = sim.advance()?;
                out.periods += 1;
                let mut w = spread(sim, sim.t_us, replies);
                w.push(Marker::SimReplied.frame(sim.t_us, 0));
                let polled = sim.poll();
                w.extend(spread(sim, sim.t_us, polled));
                w.push(Marker::SimPolled.frame(sim.t_us, u8::from(sim.recording_done())));
                w
            }
            Some((Marker::Bye, _, _)) => return Ok(out),
            Some(_) => Vec::new(),
            None if started => {
                out.frames_in += 1;
                let answers = sim.receive(sim.t_us, &f, None);
                spread_answers(sim, answers)
            }
            None => Vec::new(),
        };
        out.frames_out += wire.len() as u64;
        send_all(bus, &wire)?;
    }
}

fn spread_answers<const N: usize>(sim: &mut SimNode<N>, answers: DriveFrames) -> Vec<RawFrame> {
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

fn read_until<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut Master<f64, N>,
    now_us: u64,
    want: Marker,
    want_us: u64,
    idle: Duration,
) -> Result<u8, LockstepError> {
    loop {
        let got = match bus.recv(idle) {
            // The controller went bus-off: the master stops (and the run goes on).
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

/// The controller's side of a lockstep run with period `period_us`: runs until the simulator
/// reports its recording complete (or `max_bring_up` periods pass without the arm released).
///
/// # Errors
/// A transport failure, a silent simulator for `idle`, markers out of step, a bring-up that
/// never finishes.
pub fn control_lockstep<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut Master<f64, N>,
    period_us: u64,
    idle: Duration,
    max_periods: u64,
) -> Result<ControlOutcome, LockstepError> {
    let mut out = ControlOutcome::default();
    let mut t = 0u64;
    // Hello until the simulator answers: it may not have its socket open yet (a frame sent before
    // a receiver exists is gone). The simulator answers only the first.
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
        read_until(bus, master, t, Marker::SimReplied, t + period_us, idle)?;
        master.end_cycle(t + period_us);
        t += period_us;
        out.periods += 1;
        let flags = read_until(bus, master, t, Marker::SimPolled, t, idle)?;
        if flags & 1 != 0 {
            bus.send(&Marker::Bye.frame(t, 0))?;
            return Ok(out);
        }
        if out.periods >= max_periods {
            bus.send(&Marker::Bye.frame(t, 0))?;
            return Err(LockstepError::BringUp(format!(
                "{} periods without a complete run; master in {:?} ({:?})",
                out.periods,
                master.phase(),
                master.stop_reason()
            )));
        }
        if matches!(master.phase(), Phase::Failed) {
            bus.send(&Marker::Bye.frame(t, 0))?;
            return Err(LockstepError::BringUp(format!("master failed: {:?}", master.stop_reason())));
        }
    }
}

/// Percentiles of a sample, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
}

impl Percentiles {
    /// Of `v` (sorted in place); zeros when empty.
    pub fn of(v: &mut [f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Self { p50: at(0.5), p99: at(0.99), max: v[v.len() - 1], min: v[0] }
    }
}

/// Cycle statistics of a real-time run (`--stats FILE`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleStats {
    /// The measurement's caveat.
    pub note: String,
    /// Control period, µs.
    pub period_us: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles in which not every state reply arrived before the deadline.
    pub missed_cycles: u64,
    /// Cycles that ran past the next release (the releases missed are skipped, not caught up).
    pub overruns: u64,
    /// Interval between consecutive cycle frames minus the period, µs.
    pub cycle_period_jitter_us: Percentiles,
    /// From sending the cycle frame(s) to the last state reply of the cycle, µs.
    pub reply_latency_us: Percentiles,
    /// From sending the cycle frame to the torque command computed from its replies (sent with
    /// the next cycle frame), µs.
    pub command_latency_us: Percentiles,
    /// The master's phase at the end.
    pub phase: String,
    /// Why it stopped, if it did.
    pub stop_reason: Option<String>,
    /// Bus-off reports from the CAN controller (each made the master stop; the run went on).
    pub bus_off_reports: u64,
    /// Transport counters.
    pub transport: crate::transport::TransportStats,
}

/// Waits until `at` (sleeps to about 200 µs before, then spins).
fn wait_until(at: Instant) {
    loop {
        let now = Instant::now();
        if now >= at {
            return;
        }
        let left = at - now;
        if left > Duration::from_micros(300) {
            std::thread::sleep(left - Duration::from_micros(200));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// The next frame in real time. A bus-off report does not end the run: the master makes its safe
/// stop ([`Master::bus_off`]) and the loop goes on (sends fail until the controller is back).
fn recv_rt<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut Master<f64, N>,
    timeout: Duration,
    bus_off: &mut u64,
) -> Result<Option<RawFrame>, TransportError> {
    match bus.recv(timeout) {
        Err(TransportError::BusOff) => {
            *bus_off += 1;
            master.bus_off();
            Ok(None)
        }
        other => other,
    }
}

/// Sends what the master has queued.
fn flush_now<T: Transport, const N: usize>(bus: &mut T, master: &mut Master<f64, N>) -> Result<(), TransportError> {
    let mut ob = Outbox::default();
    master.flush(&mut ob);
    send_all(bus, &ob.0)
}

/// The controller in real time for `duration`: one cycle every `period_us` of the wall clock.
///
/// # Errors
/// A transport failure.
pub fn control_realtime<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut Master<f64, N>,
    period_us: u64,
    duration: Duration,
) -> Result<CycleStats, LockstepError> {
    let start = Instant::now();
    let period = Duration::from_micros(period_us);
    let compute = Duration::from_micros(crate::rig::COMPUTE_US.min(period_us / 2));
    let end = start + duration;
    let us = |i: Instant| i.saturating_duration_since(start).as_micros() as u64;
    let (mut jitter, mut reply_lat, mut cmd_lat) = (Vec::new(), Vec::new(), Vec::new());
    let mut last_sync: Option<Instant> = None;
    let mut missed = 0;
    let (mut cycles, mut overruns) = (0u64, 0u64);
    let mut release = start;
    let mut bus_off = 0u64;
    while release < end {
        wait_until(release);
        let now = Instant::now();
        // Frames that arrived between cycles (heartbeats, late replies).
        while let Some(f) = recv_rt(bus, master, Duration::ZERO, &mut bus_off)? {
            master.handle_frame(us(Instant::now()), &f);
        }
        flush_now(bus, master)?;
        master.start_cycle(us(now));
        let mut ob = Outbox::default();
        master.flush(&mut ob);
        let sync_sent = Instant::now();
        send_all(bus, &ob.0)?;
        let cycling = ob.0.iter().any(|f| !f.is_extended() && (0x080..0x100).contains(&f.raw_id()));
        if cycling {
            if let Some(prev) = last_sync {
                jitter.push(sync_sent.duration_since(prev).as_secs_f64() * 1e6 - period_us as f64);
            }
            last_sync = Some(sync_sent);
        }
        let deadline = release + period - compute;
        let mut last_reply = None;
        loop {
            if cycling && master.replies_received() == N {
                break;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            if let Some(f) = recv_rt(bus, master, left, &mut bus_off)? {
                master.handle_frame(us(Instant::now()), &f);
                if !f.is_extended() && (0x101..0x180).contains(&f.raw_id()) {
                    last_reply = Some(Instant::now());
                }
                // What handling it queued (the next parameter request at bring-up, the stop on a
                // fault frame) goes out at once, not a period later.
                flush_now(bus, master)?;
            }
        }
        if cycling && master.replies_received() < N {
            missed += 1;
        }
        master.end_cycle(us(Instant::now()));
        if cycling {
            if let Some(r) = last_reply {
                reply_lat.push(r.duration_since(sync_sent).as_secs_f64() * 1e6);
            }
            cmd_lat.push(Instant::now().duration_since(sync_sent).as_secs_f64() * 1e6);
        }
        cycles += 1;
        // The next release; a cycle that ran past it skips the releases it missed (no burst of
        // back-to-back cycles to catch up, which would flood the bus with stale work).
        release += period;
        let now = Instant::now();
        if now > release {
            let behind = (now - release).as_micros() / u128::from(period_us.max(1)) + 1;
            overruns += 1;
            release += period * (behind as u32);
        }
    }
    Ok(CycleStats {
        note: "wall-clock figures of this machine; measured in an emulated VM they are trends, not real-time claims"
            .into(),
        period_us,
        cycles,
        missed_cycles: missed,
        overruns,
        cycle_period_jitter_us: Percentiles::of(&mut jitter),
        reply_latency_us: Percentiles::of(&mut reply_lat),
        command_latency_us: Percentiles::of(&mut cmd_lat),
        phase: format!("{:?}", master.phase()),
        stop_reason: master.stop_reason().map(|s| format!("{s:?}")),
        bus_off_reports: bus_off,
        transport: bus.stats(),
    })
}

/// One period of the arm in real time. An arm whose dynamics fail (a loop made unstable by
/// lateness diverges) stays where it was: the run goes on, so the controller's reaction is seen,
/// and the time is reported.
fn advance_rt<const N: usize>(sim: &mut SimNode<N>, out: &mut SimOutcome) -> Result<(), LockstepError> {
    if out.diverged_at_s.is_some() {
        return Ok(());
    }
    match sim.advance() {
        Ok(_) => out.periods += 1,
        Err(e) => {
            out.diverged_at_s = Some(sim.t0_us.map(|t0| sim.t_us.saturating_sub(t0)).unwrap_or(sim.t_us) as f64 * 1e-6);
            out.divergence = Some(format!("{e}"));
        }
    }
    Ok(())
}

/// The simulator in real time, SYNC-driven, until nothing arrives for `idle` or `duration`
/// passes: every SYNC moves the arm one period, then the drives latch and reply.
///
/// # Errors
/// A transport failure or the arm's dynamics.
pub fn serve_realtime<T: Transport, const N: usize>(
    bus: &mut T,
    sim: &mut SimNode<N>,
    duration: Duration,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    let start = Instant::now();
    let mut out = SimOutcome::default();
    let mut next_poll = Instant::now();
    let mut synced = false;
    let mut last_frame = Instant::now();
    let mut owe = false;
    let (mut drive_us, mut send_us, mut advance_us) = (Vec::new(), Vec::new(), Vec::new());
    while start.elapsed() < duration {
        sim.clock_us = Some(start.elapsed().as_micros() as u64);
        if Instant::now() >= next_poll {
            let polled = sim.poll();
            let w = spread_answers(sim, polled);
            out.frames_out += w.len() as u64;
            // The controller is done and gone (its end closed between two reads): the run is over.
            match send_all(bus, &w) {
                Err(TransportError::Closed) => break,
                other => other?,
            }
            next_poll += Duration::from_millis(1);
        }
        let got = match bus.recv(Duration::from_micros(500)) {
            Err(TransportError::Closed) => break,
            // The drives' host lost the bus for a while: they cannot send, their watchdogs run.
            Err(TransportError::BusOff) => {
                out.bus_off_reports += 1;
                continue;
            }
            other => other?,
        };
        let Some(f) = got else {
            if synced && last_frame.elapsed() > idle {
                break;
            }
            continue;
        };
        if Marker::parse(&f).is_some() {
            continue;
        }
        out.frames_in += 1;
        sim.clock_us = Some(start.elapsed().as_micros() as u64);
        last_frame = Instant::now();
        let id = if f.is_extended() { u32::MAX } else { f.raw_id() };
        let is_sync = id == 0x080 || id == 0x081;
        let last_of_cycle = id == 0x080 || id == 0x081 + (N as u32).div_ceil(3) - 1;
        if is_sync {
            synced = true;
            if owe {
                // The rest of the last cycle never came: the arm still moves one period.
                advance_rt(sim, &mut out)?;
            }
            owe = true;
        }
        let t_rx = Instant::now();
        let answers = sim.receive(sim.now_us(), &f, None);
        let w = spread_answers(sim, answers);
        let t_built = Instant::now();
        out.frames_out += w.len() as u64;
        match send_all(bus, &w) {
            Err(TransportError::Closed) => break,
            other => other?,
        }
        if is_sync {
            drive_us.push(t_built.duration_since(t_rx).as_secs_f64() * 1e6);
            send_us.push(t_built.elapsed().as_secs_f64() * 1e6);
        }
        if owe && last_of_cycle {
            // Replies are out; the commands of the cycle are in: move the arm to the next SYNC,
            // after letting the controller (on one CPU, at the same priority) read the replies.
            std::thread::yield_now();
            let t_adv = Instant::now();
            advance_rt(sim, &mut out)?;
            advance_us.push(t_adv.elapsed().as_secs_f64() * 1e6);
            owe = false;
        }
    }
    out.sync_handling_us = Some(Percentiles::of(&mut drive_us));
    out.reply_send_us = Some(Percentiles::of(&mut send_us));
    out.advance_us = Some(Percentiles::of(&mut advance_us));
    Ok(out)
}
