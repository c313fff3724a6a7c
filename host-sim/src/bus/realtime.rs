//! Real time: the two programs paced by the wall clock (`--realtime`); one loop on each side,
//! over [`HostMaster`] and [`SimulatedNode`], whatever the profile.
//!
//! The controller ([`control_realtime`]): at every period the master's frames (a cycle's frames,
//! or a bring-up request), the answers collected until the deadline (T − 100 µs; earlier once all
//! N are in, for a master that counts its replies: [`HostMaster::all_replied`]), the law, the next
//! period. A master may send what handling a frame queued at once
//! ([`HostMaster::FLUSH_EACH_FRAME`]). When the duration is over a master that stops at the end
//! ([`HostMaster::STOP_AT_END`]) stops as after an anomaly (damping-only commands, or quick stop,
//! for `stop_cycles`, then disable) and runs until every drive is off: a real arm is left braked,
//! then off, never with a torque held. The periods that run a cycle ([`HostMaster::runs_cycle`])
//! give the cycle statistics.
//!
//! The simulator ([`serve_realtime`]), on a node that plays the bus
//! ([`SimulatedNode::PLAYS_BUS`], [`crate::sim::ticked::TickedNode`]: the master on the wall clock
//! against the simulated drives, or against real ones on `can0`):
//! the drives answer each frame the moment it arrives, the arm moved to that moment first; between
//! frames the arm moves with the wall clock, period by period (the recording's rows), and the
//! drives' own frames of each period (heartbeats) go out. On a node that does not (the native
//! node) the master's cycle drives it ([`SimulatedNode::cycle_mark`]): at each SYNC the drives
//! latch and reply at once, take the cycle's commands (on receipt), and once the cycle's last frame
//! is in the arm moves one period under them — so the state answering the next SYNC is one period
//! later (one period of command delay, as on a real bus). The drives' timers (watchdog,
//! heartbeat) run on the wall clock ([`SimulatedNode::set_clock_us`]).

use std::time::{Duration, Instant};

use armbus_protocol::RawFrame;

use crate::bus::lockstep::{send_all, spread_answers, LockstepError, Outbox, SimOutcome};
use crate::bus::master::HostMaster;
use crate::bus::stats::{CycleStats, Percentiles};
use crate::bus::transport::{Transport, TransportError};
use crate::formats::marker::Marker;
use crate::sim::node::{CycleMark, SimulatedNode};

/// Waits until `at` (sleeps to about 200 µs before, then spins).
pub(crate) fn wait_until(at: Instant) {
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
/// stop ([`HostMaster::bus_off`]) and the loop goes on (sends fail until the controller is back).
fn recv_rt<T: Transport, M: HostMaster>(
    bus: &mut T,
    master: &mut M,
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
fn flush_now<T: Transport, M: HostMaster>(bus: &mut T, master: &mut M) -> Result<(), TransportError> {
    let mut ob = Outbox::default();
    master.flush(&mut ob);
    send_all(bus, &ob.0)
}

/// One period of the arm in real time. An arm whose dynamics fail (a loop made unstable by
/// lateness diverges) stays where it was: the run goes on, so the controller's reaction is seen,
/// and the time is reported.
fn advance_rt<S: SimulatedNode<N>, const N: usize>(sim: &mut S, out: &mut SimOutcome) -> Result<(), LockstepError> {
    if out.diverged_at_s.is_some() {
        return Ok(());
    }
    match sim.advance() {
        Ok(_) => out.periods += 1,
        Err(e) => {
            out.diverged_at_s =
                Some(sim.t0_us().map(|t0| sim.t_us().saturating_sub(t0)).unwrap_or(sim.t_us()) as f64 * 1e-6);
            out.divergence = Some(format!("{e}"));
        }
    }
    Ok(())
}

/// [`serve_realtime`] on a node that does not play the bus: SYNC-driven; the drives' timers
/// follow the wall clock (polled every millisecond).
fn serve_by_cycle<T: Transport, S: SimulatedNode<N>, const N: usize>(
    run: Serve<'_, T, S>,
) -> Result<SimOutcome, LockstepError> {
    let Serve { bus, sim, until, idle } = run;
    let start = Instant::now();
    let mut out = SimOutcome::default();
    let mut next_poll = Instant::now();
    let mut synced = false;
    let mut last_frame = Instant::now();
    let mut owe = false;
    let (mut drive_us, mut send_us, mut advance_us) = (Vec::new(), Vec::new(), Vec::new());
    while Instant::now() < until {
        sim.set_clock_us(start.elapsed().as_micros() as u64);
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
        let f = match read(bus, Duration::from_micros(500), &mut out)? {
            Read::Frame(f) => f,
            Read::Closed => break,
            Read::Skip => continue,
            Read::Quiet => {
                if synced && last_frame.elapsed() > idle {
                    break;
                }
                continue;
            }
        };
        sim.set_clock_us(start.elapsed().as_micros() as u64);
        last_frame = Instant::now();
        let CycleMark { starts: is_sync, ends: last_of_cycle } = sim.cycle_mark(&f);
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

/// Hands a frame from the bus to the master at `now_us`, unless it is a lockstep marker.
fn hand<M: HostMaster>(master: &mut M, now_us: u64, f: &RawFrame) {
    if Marker::parse(f).is_none() {
        master.handle_frame(now_us, f);
    }
}

/// The controller in real time for `duration`: one cycle every `period_us` of the wall clock;
/// then, if the master stops at the end ([`HostMaster::STOP_AT_END`]), its stop until it is done
/// (at most `stop_periods` more periods).
///
/// A period: the frames that arrived between periods are handed over; the master starts its cycle
/// and its frames go out; the answers are handed over as they arrive until the deadline
/// (T − 100 µs, or once every drive replied: [`HostMaster::all_replied`]), what handling one queued
/// sent at once if the master wants it so ([`HostMaster::FLUSH_EACH_FRAME`]); the law runs. The
/// periods that run a cycle ([`HostMaster::runs_cycle`]) give the statistics.
///
/// # Errors
/// A transport failure.
pub fn control_realtime<T: Transport, M: HostMaster>(
    bus: &mut T,
    master: &mut M,
    period_us: u64,
    duration: Duration,
    stop_periods: u64,
) -> Result<CycleStats, LockstepError> {
    let start = Instant::now();
    let period = Duration::from_micros(period_us);
    let compute = Duration::from_micros(crate::bus::COMPUTE_US.min(period_us / 2));
    let end = start + duration;
    let us = |i: Instant| i.saturating_duration_since(start).as_micros() as u64;
    let (mut jitter, mut reply_lat, mut cmd_lat) = (Vec::new(), Vec::new(), Vec::new());
    let (mut cycles, mut overruns, mut missed, mut bus_off) = (0u64, 0u64, 0u64, 0u64);
    let mut last_start: Option<Instant> = None;
    let mut release = start;
    let mut stop_at: Option<u64> = None;
    loop {
        if !M::STOP_AT_END {
            if release >= end {
                break;
            }
        } else {
            if stop_at.is_none() && release >= end {
                master.request_stop();
                stop_at = Some(cycles);
            }
            if master.finished() || stop_at.is_some_and(|c| cycles >= c + stop_periods) {
                // Send what the stop queued (the disables).
                flush_now(bus, master)?;
                break;
            }
        }
        wait_until(release);
        // Frames that arrived between cycles (heartbeats, late replies).
        while let Some(f) = recv_rt(bus, master, Duration::ZERO, &mut bus_off)? {
            hand(master, us(Instant::now()), &f);
        }
        if M::FLUSH_EACH_FRAME {
            flush_now(bus, master)?;
        }
        let missing_before = master.missing();
        master.start_cycle(us(Instant::now()));
        let mut ob = Outbox::default();
        master.flush(&mut ob);
        let sent = Instant::now();
        send_all(bus, &ob.0)?;
        if master.runs_cycle(&ob.0) {
            if let Some(prev) = last_start {
                jitter.push(sent.duration_since(prev).as_secs_f64() * 1e6 - period_us as f64);
            }
            last_start = Some(sent);
        }
        let deadline = release + period - compute;
        let mut last_reply = None;
        loop {
            if master.runs_cycle(&ob.0) && master.all_replied() {
                break;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            if let Some(f) = recv_rt(bus, master, left, &mut bus_off)? {
                hand(master, us(Instant::now()), &f);
                if master.is_reply(&f) {
                    last_reply = Some(Instant::now());
                }
                if M::FLUSH_EACH_FRAME {
                    flush_now(bus, master)?;
                }
            }
        }
        let replied = master.all_replied();
        master.end_cycle(us(Instant::now()));
        if master.missed_replies(master.runs_cycle(&ob.0), replied, missing_before) {
            missed += 1;
        }
        if master.runs_cycle(&ob.0) {
            if let Some(r) = last_reply {
                reply_lat.push(r.duration_since(sent).as_secs_f64() * 1e6);
            }
            cmd_lat.push(Instant::now().duration_since(sent).as_secs_f64() * 1e6);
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
        phase: master.phase_name(),
        stop_reason: master.stop_name(),
        bus_off_reports: bus_off,
        transport: bus.stats(),
    })
}

/// [`control_realtime`] by the name the profiles whose bus the simulator plays first had.
pub use control_realtime as control_played_realtime;

/// The simulator in real time until nothing arrives for `idle` (once something has) or `duration`
/// passes: on a node that plays the bus ([`SimulatedNode::PLAYS_BUS`]) the drives answer each
/// frame the moment it arrives and the arm follows the wall clock; on one that does not (the
/// native node) the master's cycle frames drive it ([`SimulatedNode::cycle_mark`]): at a cycle's
/// start the drives latch and reply, after its last frame the arm moves one period.
///
/// # Errors
/// A transport failure, or the arm's dynamics on a node that does not play the bus.
pub fn serve_realtime<T: Transport, S: SimulatedNode<N>, const N: usize>(
    bus: &mut T,
    sim: &mut S,
    duration: Duration,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    let run = Serve { bus, sim, until: Instant::now() + duration, idle };
    if S::PLAYS_BUS {
        serve_by_clock(run)
    } else {
        serve_by_cycle(run)
    }
}

/// A real-time run of the simulator, for its pacing ([`serve_realtime`]): the transport, the node,
/// when the run ends, and how long a silence (once the controller has begun) ends it early.
struct Serve<'a, T, S> {
    bus: &'a mut T,
    sim: &'a mut S,
    until: Instant,
    idle: Duration,
}

/// [`serve_realtime`] by the name the profiles whose bus the simulator plays first had.
pub use serve_realtime as serve_played_realtime;

/// What [`read`] got.
enum Read {
    /// A protocol frame (counted in [`SimOutcome::frames_in`]).
    Frame(RawFrame),
    /// Nothing for the timeout.
    Quiet,
    /// A bus-off report (counted) or a lockstep marker: nothing to do.
    Skip,
    /// The controller's end is closed.
    Closed,
}

/// The simulator's next read in real time. A bus-off report does not end the run: the drives'
/// host lost the bus for a while, they cannot send, their watchdogs run.
fn read<T: Transport>(bus: &mut T, timeout: Duration, out: &mut SimOutcome) -> Result<Read, TransportError> {
    Ok(match bus.recv(timeout) {
        Err(TransportError::Closed) => Read::Closed,
        Err(TransportError::BusOff) => {
            out.bus_off_reports += 1;
            Read::Skip
        }
        Err(e) => return Err(e),
        Ok(None) => Read::Quiet,
        Ok(Some(f)) if Marker::parse(&f).is_some() => Read::Skip,
        Ok(Some(f)) => {
            out.frames_in += 1;
            Read::Frame(f)
        }
    })
}

/// [`serve_realtime`] on a node that plays the bus.
fn serve_by_clock<T: Transport, S: SimulatedNode<N>, const N: usize>(
    run: Serve<'_, T, S>,
) -> Result<SimOutcome, LockstepError> {
    let Serve { bus, sim, until, idle } = run;
    let start = Instant::now();
    let mut out = SimOutcome::default();
    let mut last_frame: Option<Instant> = None;
    let mut handling = Vec::new();
    let own = |frames: crate::sim::node::DriveFrames| frames.into_iter().map(|(_, f)| f).collect::<Vec<_>>();
    send_or_gone(bus, &own(sim.poll()))?;
    while Instant::now() < until {
        // The arm keeps up with the wall clock, period by period.
        let now_us = start.elapsed().as_micros() as u64;
        while out.diverged_at_s.is_none() && sim.t_us() + sim.period_us() <= now_us {
            if let Err(e) = sim.advance() {
                out.diverged_at_s = Some(sim.t_us() as f64 * 1e-6);
                out.divergence = Some(format!("{e}"));
                break;
            }
            out.periods += 1;
            send_or_gone(bus, &own(sim.poll()))?;
        }
        let f = match read(bus, Duration::from_micros(200), &mut out)? {
            Read::Frame(f) => f,
            Read::Closed => break,
            Read::Skip => continue,
            Read::Quiet => {
                if last_frame.is_some_and(|t| t.elapsed() > idle) {
                    break;
                }
                continue;
            }
        };
        last_frame = Some(Instant::now());
        let t_rx = Instant::now();
        // Never behind the arm (a frame read late is handled at the arm's time).
        let at = (start.elapsed().as_micros() as u64).max(sim.t_us());
        let answers: Vec<RawFrame> = sim.receive(at, &f, None).into_iter().map(|(_, a)| a).collect();
        out.frames_out += answers.len() as u64;
        send_or_gone(bus, &answers)?;
        handling.push(t_rx.elapsed().as_secs_f64() * 1e6);
    }
    out.sync_handling_us = Some(Percentiles::of(&mut handling));
    Ok(out)
}

/// Sends `frames`; a closed transport is not an error here: the controller is gone, and what it
/// sent before still reaches the drives (its last disables), then the receive side reports it.
fn send_or_gone<T: Transport>(bus: &mut T, frames: &[RawFrame]) -> Result<(), TransportError> {
    match send_all(bus, frames) {
        Err(TransportError::Closed) => Ok(()),
        other => other,
    }
}
