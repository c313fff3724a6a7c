//! A simulated drive put on a bus, whatever its profile: [`ServedDrive`] is the drive sans I/O
//! (frames in, time passing, frames out with the time each is due on the bus); [`serve`] runs it
//! on a transport in real time (`armbus conformance --serve`), [`VirtualBus`] on a virtual clock
//! for the drive checks in one process (`--bus in-process`), where time passes only while the
//! checker waits, so the verdicts do not depend on how busy the machine is.

use std::time::{Duration, Instant};

use armbus_protocol::RawFrame;

use crate::bus::transport::{Transport, TransportError, TransportStats};
use crate::sim::drive::train::Rotor;
use crate::sim::ticked::TickedDrive;

/// How a [`VirtualBus`] lets time pass while the checker waits and nothing is due.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// To the end of the wait at once (a drive whose time-driven frames do not matter to the checks).
    Whole,
    /// In steps of this many µs from the present time.
    By(u64),
    /// To the next multiple of this many µs, or to the next frame due, whichever is first.
    Grid(u64),
}

/// A simulated drive (or several on one bus) that a bus is served with, sans I/O.
pub trait ServedDrive {
    /// How time passes on a [`VirtualBus`].
    const STEP: Step;
    /// Whether [`serve`] runs the drive's time before it waits for a frame (else after the wait,
    /// at the time of the frame).
    const POLL_BEFORE_WAIT: bool;

    /// Time passing to `now_us`: the frames it sends by itself to `out`, each with its due time.
    fn poll(&mut self, now_us: u64, out: &mut Vec<(u64, RawFrame)>);

    /// A frame from the bus at `now_us`: its answers to `out`, each with its due time.
    fn take(&mut self, now_us: u64, f: &RawFrame, out: &mut Vec<(u64, RawFrame)>);
}

/// Serves the drive made by `make` (given the time it is powered on, µs) on `bus` in real time
/// until `stop` passes or the other end closes; its frames go out at their due times.
///
/// # Errors
/// A transport failure.
pub fn serve<T: Transport, D: ServedDrive>(
    bus: &mut T,
    stop: Duration,
    make: impl FnOnce(u64) -> D,
) -> Result<(), TransportError> {
    let start = Instant::now();
    let now = || start.elapsed().as_micros() as u64;
    let mut d = make(now());
    // What the drive has sent, waiting for its due time (in order of due time).
    let mut pending: Vec<(u64, RawFrame)> = Vec::new();
    while start.elapsed() < stop {
        let mut out = Vec::new();
        if D::POLL_BEFORE_WAIT {
            d.poll(now(), &mut out);
        }
        let wait = pending.first().map_or(200, |(due, _)| due.saturating_sub(now()).min(200));
        let got = match bus.recv(Duration::from_micros(wait)) {
            Err(TransportError::Closed) => return Ok(()),
            other => other?,
        };
        if !D::POLL_BEFORE_WAIT {
            d.poll(now(), &mut out);
        }
        if let Some(f) = got {
            d.take(now(), &f, &mut out);
        }
        pending.extend(out);
        pending.sort_by_key(|(due, _)| *due);
        let t = now();
        let ready = pending.iter().take_while(|(due, _)| *due <= t).count();
        for (_, f) in pending.drain(..ready) {
            match bus.send(&f) {
                // The checker is done and gone.
                Err(TransportError::Closed) => return Ok(()),
                other => other?,
            }
        }
    }
    Ok(())
}

/// A served drive and the bus to it on a virtual clock: a frame the checker sends reaches the
/// drive at once; the drive's frames arrive at their due times; time passes (as the drive's
/// [`ServedDrive::STEP`] says) only while the checker waits.
pub struct VirtualBus<D> {
    served: D,
    now_us: u64,
    pending: Vec<(u64, RawFrame)>,
    stats: TransportStats,
}

impl<D: ServedDrive> VirtualBus<D> {
    /// `served` at time `now_us`.
    pub fn serving(served: D, now_us: u64) -> Self {
        Self { served, now_us, pending: Vec::new(), stats: TransportStats::default() }
    }

    /// The served drive.
    pub fn served(&self) -> &D {
        &self.served
    }

    /// The served drive, to change (to break it for a test).
    pub fn served_mut(&mut self) -> &mut D {
        &mut self.served
    }

    fn queue(&mut self, out: Vec<(u64, RawFrame)>) {
        self.pending.extend(out);
        self.pending.sort_by_key(|(due, _)| *due);
    }
}

impl<D: ServedDrive> Transport for VirtualBus<D> {
    fn send(&mut self, frame: &RawFrame) -> Result<(), TransportError> {
        let mut out = Vec::new();
        self.served.take(self.now_us, frame, &mut out);
        self.queue(out);
        self.stats.sent += 1;
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, TransportError> {
        let end = self.now_us.saturating_add(u64::try_from(timeout.as_micros()).unwrap_or(u64::MAX));
        loop {
            if let Some(&(due, f)) = self.pending.first() {
                if due <= self.now_us {
                    self.pending.remove(0);
                    self.stats.received += 1;
                    return Ok(Some(f));
                }
            }
            if self.now_us >= end {
                return Ok(None);
            }
            self.now_us = match D::STEP {
                Step::Whole => end,
                Step::By(us) => self.now_us.saturating_add(us).min(end),
                Step::Grid(us) => {
                    let next_tick = (self.now_us / us + 1) * us;
                    let next_due = self.pending.first().map_or(u64::MAX, |(due, _)| *due);
                    next_tick.min(next_due).min(end)
                }
            };
            let mut out = Vec::new();
            self.served.poll(self.now_us, &mut out);
            self.queue(out);
        }
    }

    fn stats(&self) -> TransportStats {
        self.stats
    }

    fn now(&self) -> Duration {
        Duration::from_micros(self.now_us)
    }
}

/// Served drives, each turning a free shaft, ticked at their own loop rate: the time-driven part
/// every profile's served drives share. Frames in ([`Shafts::receive`]), time passing
/// ([`Shafts::advance`]), frames out.
pub struct Shafts<D> {
    drives: Vec<(D, Rotor)>,
    now_us: u64,
    step_us: u64,
}

impl<D: TickedDrive> Shafts<D> {
    /// Most drive ticks one [`Shafts::advance`] runs: a machine that cannot keep up (an emulated
    /// CPU) lets the shafts' time run slower than the wall clock instead of answering late.
    pub const MAX_TICKS_PER_ADVANCE: u64 = 20;

    /// `drives` on their shafts at time 0, ticked every `step_us` µs.
    pub fn new(drives: Vec<(D, Rotor)>, step_us: u64) -> Self {
        Self { drives, now_us: 0, step_us }
    }

    /// Advances every drive and shaft to `now_us`, one drive tick at a time (at most
    /// [`Shafts::MAX_TICKS_PER_ADVANCE`]; the rest of the time is skipped); the drives'
    /// time-driven frames (boot-up, heartbeats, emergencies) to `out`.
    pub fn advance(&mut self, now_us: u64, out: &mut Vec<RawFrame>) {
        let behind = now_us.saturating_sub(self.now_us);
        let most = self.step_us * Self::MAX_TICKS_PER_ADVANCE;
        if behind > most {
            self.now_us = now_us - most;
        }
        while self.now_us + self.step_us <= now_us {
            self.now_us += self.step_us;
            let dt = self.step_us as f64 * 1e-6;
            for (d, r) in &mut self.drives {
                d.poll(self.now_us, r.sense, out);
                let tau = d.torque(self.now_us, r.sense);
                r.step(tau, dt);
            }
        }
    }

    /// A frame from the bus at the present time; the answers to `out`.
    pub fn receive(&mut self, f: &RawFrame, out: &mut Vec<RawFrame>) {
        for (d, r) in &mut self.drives {
            d.receive(self.now_us, f, r.sense, out);
        }
    }

    /// The drives and their shafts.
    pub fn drives(&self) -> &[(D, Rotor)] {
        &self.drives
    }

    /// The drives and their shafts, to change (a test's fault).
    pub fn drives_mut(&mut self) -> &mut [(D, Rotor)] {
        &mut self.drives
    }
}
