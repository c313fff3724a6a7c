//! Real time: the two programs paced by the wall clock (`--realtime`).
//!
//! The controller runs the cycle from a clock ([`control_realtime`]): cycle frame at every
//! period, replies collected until all N are in or the deadline (T − 100 µs), law, next period.
//! The simulator is SYNC-driven ([`serve_realtime`]): at each SYNC the drives latch and reply at
//! once, take the cycle's commands (on receipt), and once the cycle's last frame is in the arm
//! moves one period under them — so the state answering the next SYNC is one period later (one
//! period of command delay, as on a real bus). The drives' timers (watchdog, heartbeat) run on the
//! wall clock.
//!
//! # On a bus the simulator plays
//!
//! The profiles whose bus the simulator plays ([`crate::sim::ticked::TickedNode`]) in real time: the
//! master on the wall clock against the simulated drives, or against real ones (an OpenArm, CiA 402
//! drives on `can0`).
//!
//! The controller ([`control_played_realtime`]): at every period the master's frames (MIT commands,
//! or SYNC and RPDOs, or a bring-up request), the answers collected until the deadline
//! (T − 100 µs), the law, the next period. When the duration is over it stops as after an anomaly
//! (damping-only commands, or quick stop, for `stop_cycles`, then disable) and runs until every
//! drive is off: a real arm is left braked, then off, never with a torque held.
//!
//! [`control_realtime`] and [`serve_realtime`] run over the same traits as these
//! ([`HostMaster`], [`SimulatedNode`]): a master that counts its replies ends a period's wait
//! early ([`HostMaster::all_replied`]), a node whose drives' timers follow the wall clock takes it
//! ([`SimulatedNode::set_clock_us`]).
//!
//! The simulator ([`serve_played_realtime`]): the drives answer each frame the moment it arrives,
//! the arm moved to that moment first; between frames the arm moves with the wall clock, period by
//! period (the recording's rows), and the drives' own frames of each period (heartbeats) go out.

use std::time::{Duration, Instant};

use armbus_protocol::RawFrame;

use crate::bus::lockstep::{send_all, spread_answers, LockstepError, Outbox, SimOutcome};
use crate::bus::master::HostMaster;
use crate::bus::stats::{CycleStats, Percentiles};
use crate::bus::transport::{Transport, TransportError};
use crate::formats::marker::Marker;
use crate::sim::node::SimulatedNode;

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

/// The controller in real time for `duration`: one cycle every `period_us` of the wall clock.
///
/// # Errors
/// A transport failure.
pub fn control_realtime<T: Transport, M: HostMaster>(
    bus: &mut T,
    master: &mut M,
    period_us: u64,
    duration: Duration,
) -> Result<CycleStats, LockstepError> {
    let start = Instant::now();
    let period = Duration::from_micros(period_us);
    let compute = Duration::from_micros(crate::bus::COMPUTE_US.min(period_us / 2));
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
            if cycling && master.all_replied() {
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
        if cycling && !master.all_replied() {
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
        phase: master.phase_name(),
        stop_reason: master.stop_name(),
        bus_off_reports: bus_off,
        transport: bus.stats(),
    })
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

/// The simulator in real time, SYNC-driven, until nothing arrives for `idle` or `duration`
/// passes: every SYNC moves the arm one period, then the drives latch and reply.
///
/// # Errors
/// A transport failure or the arm's dynamics.
pub fn serve_realtime<T: Transport, S: SimulatedNode<N>, const N: usize>(
    bus: &mut T,
    sim: &mut S,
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
        sim.set_clock_us(start.elapsed().as_micros() as u64);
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

fn recv<T: Transport>(bus: &mut T, timeout: Duration, bus_off: &mut u64) -> Result<Option<RawFrame>, TransportError> {
    match bus.recv(timeout) {
        Err(TransportError::BusOff) => {
            *bus_off += 1;
            Ok(None)
        }
        other => other,
    }
}

/// The controller in real time for `duration`, then its stop until every drive is off (at most
/// `stop_periods` more periods).
///
/// # Errors
/// A transport failure.
pub fn control_played_realtime<T: Transport, M: HostMaster>(
    bus: &mut T,
    master: &mut M,
    period_us: u64,
    duration: Duration,
    stop_periods: u64,
) -> Result<CycleStats, LockstepError> {
    let start = Instant::now();
    let period = Duration::from_micros(period_us);
    let compute = Duration::from_micros(crate::bus::COMPUTE_US.min(period_us / 2));
    let us = |i: Instant| i.saturating_duration_since(start).as_micros() as u64;
    let (mut jitter, mut cmd_lat) = (Vec::new(), Vec::new());
    let (mut cycles, mut overruns, mut missed, mut bus_off) = (0u64, 0u64, 0u64, 0u64);
    let mut last_start: Option<Instant> = None;
    let mut release = start;
    let mut stop_at: Option<u64> = None;
    loop {
        if stop_at.is_none() && release >= start + duration {
            master.request_stop();
            stop_at = Some(cycles);
        }
        if master.finished() || stop_at.is_some_and(|c| cycles >= c + stop_periods) {
            // Send what the stop queued (the disables).
            let mut ob = Outbox::default();
            master.flush(&mut ob);
            send_all(bus, &ob.0)?;
            break;
        }
        wait_until(release);
        while let Some(f) = recv(bus, Duration::ZERO, &mut bus_off)? {
            if Marker::parse(&f).is_none() {
                master.handle_frame(us(Instant::now()), &f);
            }
        }
        let missing_before = master.missing();
        let sent = Instant::now();
        master.start_cycle(us(sent));
        let mut ob = Outbox::default();
        master.flush(&mut ob);
        send_all(bus, &ob.0)?;
        if master.operational() {
            if let Some(prev) = last_start {
                jitter.push(sent.duration_since(prev).as_secs_f64() * 1e6 - period_us as f64);
            }
            last_start = Some(sent);
        }
        let deadline = release + period - compute;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            if let Some(f) = recv(bus, left, &mut bus_off)? {
                if Marker::parse(&f).is_none() {
                    master.handle_frame(us(Instant::now()), &f);
                }
            }
        }
        master.end_cycle(us(Instant::now()));
        if master.missing() > missing_before {
            missed += 1;
        }
        if master.operational() {
            cmd_lat.push(Instant::now().duration_since(sent).as_secs_f64() * 1e6);
        }
        cycles += 1;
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
        reply_latency_us: Percentiles::default(),
        command_latency_us: Percentiles::of(&mut cmd_lat),
        phase: master.phase_name(),
        stop_reason: master.stop_name(),
        bus_off_reports: bus_off,
        transport: bus.stats(),
    })
}

/// The simulator in real time until nothing arrives for `idle` (once something has) or `duration`
/// passes.
///
/// # Errors
/// A transport failure.
pub fn serve_played_realtime<T: Transport, S: SimulatedNode<N>, const N: usize>(
    bus: &mut T,
    sim: &mut S,
    duration: Duration,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    let start = Instant::now();
    let mut out = SimOutcome::default();
    let mut last_frame: Option<Instant> = None;
    let mut handling = Vec::new();
    let own = |frames: crate::sim::node::DriveFrames| frames.into_iter().map(|(_, f)| f).collect::<Vec<_>>();
    send_or_gone(bus, &own(sim.poll()))?;
    while start.elapsed() < duration {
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
        let got = match bus.recv(Duration::from_micros(200)) {
            Err(TransportError::Closed) => break,
            Err(TransportError::BusOff) => {
                out.bus_off_reports += 1;
                continue;
            }
            other => other?,
        };
        let Some(f) = got else {
            if last_frame.is_some_and(|t| t.elapsed() > idle) {
                break;
            }
            continue;
        };
        if Marker::parse(&f).is_some() {
            continue;
        }
        out.frames_in += 1;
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
