//! The profiles whose bus the simulator plays (Damiao, CiA 402) in real time (`--realtime`): the
//! master on the wall clock against the simulated drives, or against real ones (an OpenArm, CiA 402
//! drives on `can0`).
//!
//! The controller ([`control_played_realtime`]): at every period the master's frames (MIT commands,
//! or SYNC and RPDOs, or a bring-up request), the answers collected until the deadline
//! (T − 100 µs), the law, the next period. When the duration is over it stops as after an anomaly
//! (damping-only commands, or quick stop, for `stop_cycles`, then disable) and runs until every
//! drive is off: a real arm is left braked, then off, never with a torque held.
//!
//! The simulator ([`serve_played_realtime`]): the drives answer each frame the moment it arrives,
//! the arm moved to that moment first; between frames the arm moves with the wall clock, period by
//! period (the recording's rows), and the drives' own frames of each period (heartbeats) go out.

use std::time::{Duration, Instant};

use armbus_firmware::runtime::cia402::{Cia402Master, Cia402Phase};
use armbus_firmware::runtime::damiao::{DamiaoMaster, DamiaoPhase};
use armbus_protocol::RawFrame;

use crate::bus::lockstep::{send_all, LockstepError, Outbox, SimOutcome};
use crate::bus::lockstep_damiao::{PlayedMaster, PlayedNode};
use crate::bus::realtime::wait_until;
use crate::bus::stats::{CycleStats, Percentiles};
use crate::bus::transport::{Transport, TransportError};
use crate::formats::marker::Marker;
use crate::sim::motors::MotorNode;

fn recv<T: Transport>(bus: &mut T, timeout: Duration, bus_off: &mut u64) -> Result<Option<RawFrame>, TransportError> {
    match bus.recv(timeout) {
        Err(TransportError::BusOff) => {
            *bus_off += 1;
            Ok(None)
        }
        other => other,
    }
}

/// What the real-time loop needs of a master beyond [`PlayedMaster`].
pub trait RealtimeMaster: PlayedMaster {
    /// `true` once it is done: stopped after a stop, or failed.
    fn finished(&self) -> bool;
    /// `true` while the law commands the drives.
    fn operational(&self) -> bool;
    /// Its count of missing answers so far.
    fn missing(&self) -> u32;
    /// Its phase, for the statistics.
    fn phase_name(&self) -> String;
    /// Its stop reason, for the statistics.
    fn stop_name(&self) -> Option<String>;
}

impl<const N: usize> RealtimeMaster for DamiaoMaster<f64, N> {
    fn finished(&self) -> bool {
        matches!(self.phase(), DamiaoPhase::Stopped | DamiaoPhase::Failed)
    }
    fn operational(&self) -> bool {
        self.phase() == DamiaoPhase::Operational
    }
    fn missing(&self) -> u32 {
        self.diagnostics().missing_replies
    }
    fn phase_name(&self) -> String {
        format!("{:?}", self.phase())
    }
    fn stop_name(&self) -> Option<String> {
        self.stop_reason().map(|s| format!("{s:?}"))
    }
}

impl<const N: usize> RealtimeMaster for Cia402Master<f64, N> {
    fn finished(&self) -> bool {
        matches!(self.phase(), Cia402Phase::Stopped | Cia402Phase::Failed)
    }
    fn operational(&self) -> bool {
        self.phase() == Cia402Phase::Operational
    }
    fn missing(&self) -> u32 {
        self.diagnostics().missing_tpdos
    }
    fn phase_name(&self) -> String {
        format!("{:?}", self.phase())
    }
    fn stop_name(&self) -> Option<String> {
        self.stop_reason().map(|s| format!("{s:?}"))
    }
}

/// [`control_played_realtime`] on the Damiao profile.
///
/// # Errors
/// A transport failure.
pub fn control_damiao_realtime<T: Transport, const N: usize>(
    bus: &mut T,
    master: &mut DamiaoMaster<f64, N>,
    period_us: u64,
    duration: Duration,
    stop_periods: u64,
) -> Result<CycleStats, LockstepError> {
    control_played_realtime(bus, master, period_us, duration, stop_periods)
}

/// The controller in real time for `duration`, then its stop until every drive is off (at most
/// `stop_periods` more periods).
///
/// # Errors
/// A transport failure.
pub fn control_played_realtime<T: Transport, M: RealtimeMaster>(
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

/// [`serve_played_realtime`] on the Damiao profile.
///
/// # Errors
/// A transport failure.
pub fn serve_damiao_realtime<T: Transport, const N: usize>(
    bus: &mut T,
    sim: &mut MotorNode<N>,
    duration: Duration,
    idle: Duration,
) -> Result<SimOutcome, LockstepError> {
    serve_played_realtime(bus, sim, duration, idle)
}

/// The simulator in real time until nothing arrives for `idle` (once something has) or `duration`
/// passes.
///
/// # Errors
/// A transport failure.
pub fn serve_played_realtime<T: Transport, S: PlayedNode>(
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
