//! The in-process bus: deterministic, with an ideal mode and a timed mode, and seeded fault
//! injection ([`crate::sim::faults`]) on every frame.
//!
//! * **Ideal** ([`BusMode::Ideal`]): a frame reaches every other node the moment it is sent, in
//!   the order sent (answers after the frame they answer). No bus time.
//! * **Timed** ([`BusMode::Timed`]): each frame occupies the bus for its bit-exact duration (the
//!   protocol crate's bit model, stuff bits included, at the configured bit rates). When the bus
//!   goes idle the pending frame with the lowest identifier wins arbitration; a frame is received
//!   at the end of its transmission; a drive's answer is queued `drive_latency_us` after it
//!   received the frame it answers. A period whose traffic does not finish inside it is an
//!   **overrun** (the rest spills into the next period, delaying its frames); a state frame that
//!   ends after the master's deadline is late and the master counts it missing.
//!
//! The bus also keeps the load account (bus time of every frame) and an optional log of every
//! frame with its reception time.

use std::collections::VecDeque;

use armbus_protocol::timing::bits::{exact_bits, FrameFormat};
use armbus_protocol::timing::BitRates;
use armbus_protocol::RawFrame;

use crate::sim::faults::FaultInjector;
use crate::sim::node::SimulatedNode;

/// How the bus charges time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BusMode {
    /// Instant delivery in send order.
    Ideal,
    /// Bit-exact durations, arbitration by identifier.
    Timed {
        /// Bit rates.
        rates: BitRates,
        /// From the reception of a frame to the drive's answer being queued, µs.
        drive_latency_us: u64,
    },
}

/// Counters of the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct BusStats {
    /// Frames delivered.
    pub frames: u64,
    /// Bus time of the frames delivered, ns (timed mode, or when rates are given for the account).
    pub bus_time_ns: u64,
    /// Periods whose traffic ran past the period's end (timed mode).
    pub overruns: u64,
    /// Longest busy time in one period, ns (timed mode).
    pub max_period_busy_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    ready_ns: u64,
    seq: u64,
    from: Option<usize>,
    frame: RawFrame,
}

/// The sender index of frames from a node that is neither the master nor a drive (a babbler).
pub const ROGUE: usize = usize::MAX;

/// A logged frame: reception time (µs) and the frame.
pub type LoggedFrame = (u64, RawFrame);

/// Where the bus puts frames for the master: (reception time µs, frame), in time order.
pub type MasterInbox = VecDeque<(u64, RawFrame)>;

/// The in-process bus between a master and a [`SimulatedNode`].
#[derive(Debug, Clone)]
pub struct InProcessBus {
    /// Ideal or timed.
    pub mode: BusMode,
    /// Faults injected on every frame.
    pub faults: FaultInjector,
    /// Every frame delivered, when enabled.
    pub log: Option<Vec<LoggedFrame>>,
    /// Counters.
    pub stats: BusStats,
    /// Bit rates for the load account in ideal mode (timed mode uses its own).
    pub account_rates: Option<BitRates>,
    pending: Vec<Pending>,
    seq: u64,
    busy_until_ns: u64,
    period_start_ns: u64,
    period_busy_ns: u64,
}

fn duration_ns(rates: &BitRates, f: &RawFrame) -> u64 {
    let format = if f.fd() {
        FrameFormat::Fd { extended: f.is_extended(), brs: f.brs() }
    } else {
        FrameFormat::Classic { extended: f.is_extended() }
    };
    exact_bits(format, f.raw_id(), f.payload()).map(|b| rates.duration_ns(&b)).unwrap_or(0)
}

/// Arbitration key: a lower key wins (the 11-bit base identifier first, then standard before
/// extended, then the extension bits).
fn arbitration_key(f: &RawFrame) -> u64 {
    if f.is_extended() {
        (u64::from(f.raw_id() >> 18) << 20) | (1 << 19) | u64::from(f.raw_id() & 0x3_FFFF)
    } else {
        u64::from(f.raw_id()) << 20
    }
}

impl InProcessBus {
    /// A bus of `joints` drives with no faults.
    pub fn new(mode: BusMode, joints: usize) -> Self {
        Self {
            mode,
            faults: FaultInjector::new(&[], joints),
            log: None,
            stats: BusStats::default(),
            account_rates: None,
            pending: Vec::new(),
            seq: 0,
            busy_until_ns: 0,
            period_start_ns: 0,
            period_busy_ns: 0,
        }
    }

    /// `true` in timed mode.
    pub fn timed(&self) -> bool {
        matches!(self.mode, BusMode::Timed { .. })
    }

    /// Queues a frame sent by `from` (`None`: the master) at `t_us`, through the faults.
    pub fn send(&mut self, t_us: u64, from: Option<usize>, frame: RawFrame) {
        if self.faults.is_empty() {
            self.seq += 1;
            self.pending.push(Pending { ready_ns: t_us * 1000, seq: self.seq, from, frame });
            return;
        }
        for (delay_us, f) in self.faults.on_send(t_us, from, frame) {
            self.seq += 1;
            self.pending.push(Pending { ready_ns: (t_us + delay_us) * 1000, seq: self.seq, from, frame: f });
        }
    }

    /// Frames still waiting for the bus.
    pub fn backlog(&self) -> usize {
        self.pending.len()
    }

    fn deliver<const N: usize>(
        &mut self,
        at_ns: u64,
        p: Pending,
        sim: &mut impl SimulatedNode<N>,
        master: &mut MasterInbox,
    ) {
        let at_us = at_ns.div_ceil(1000);
        self.stats.frames += 1;
        if let Some(log) = self.log.as_mut() {
            log.push((at_us, p.frame));
        }
        if p.from.is_some() {
            master.push_back((at_us, p.frame));
        }
        let latency_us = match self.mode {
            BusMode::Ideal => 0,
            BusMode::Timed { drive_latency_us, .. } => drive_latency_us,
        };
        // A drive acts on no other drive's frame but the emergency stop (§6.2's table), so drive
        // frames reach the other drives only then; the master's and a rogue node's reach them all.
        let from_drive = p.from.is_some_and(|j| j != ROGUE);
        if from_drive && (p.frame.is_extended() || p.frame.raw_id() != 0x000) {
            return;
        }
        for (j, answer) in sim.receive(at_us, &p.frame, p.from) {
            self.send(at_us + latency_us, Some(j), answer);
        }
    }

    /// Runs the bus up to `until_us`: ideal mode delivers every frame ready by then (and the
    /// answers they cause); timed mode transmits every frame that can start before then.
    pub fn run<const N: usize>(&mut self, until_us: u64, sim: &mut impl SimulatedNode<N>, master: &mut MasterInbox) {
        let until_ns = until_us * 1000;
        match self.mode {
            BusMode::Ideal => loop {
                let next = self
                    .pending
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| p.ready_ns <= until_ns)
                    .min_by_key(|(_, p)| (p.ready_ns, p.seq))
                    .map(|(i, _)| i);
                let Some(i) = next else { break };
                let p = self.pending.swap_remove(i);
                if let Some(r) = self.account_rates {
                    self.stats.bus_time_ns += duration_ns(&r, &p.frame);
                }
                self.deliver(p.ready_ns, p, sim, master);
            },
            BusMode::Timed { rates, .. } => {
                let babbler = self.faults.babble_id(until_us.saturating_sub(sim.period_us()));
                loop {
                    let earliest = self.pending.iter().map(|p| p.ready_ns).min();
                    let start = match (babbler, earliest) {
                        (Some(_), _) => self.busy_until_ns.max(self.period_start_ns),
                        (None, Some(e)) => self.busy_until_ns.max(e),
                        (None, None) => break,
                    };
                    if start >= until_ns {
                        break;
                    }
                    let winner = self
                        .pending
                        .iter()
                        .enumerate()
                        .filter(|(_, p)| p.ready_ns <= start)
                        .min_by_key(|(_, p)| (arbitration_key(&p.frame), p.seq))
                        .map(|(i, p)| (i, arbitration_key(&p.frame)));
                    let babble = babbler.and_then(|id| RawFrame::new_standard(id, &[0xFF; 8], false, false));
                    let p = match (babble, winner) {
                        (Some(b), w) if w.is_none_or(|(_, k)| arbitration_key(&b) < k) => {
                            self.faults.stats.babbled += 1;
                            Pending { ready_ns: start, seq: 0, from: Some(ROGUE), frame: b }
                        }
                        (_, Some((i, _))) => self.pending.swap_remove(i),
                        (_, None) => break,
                    };
                    let d = duration_ns(&rates, &p.frame);
                    self.busy_until_ns = start + d;
                    self.stats.bus_time_ns += d;
                    self.period_busy_ns += d;
                    self.deliver(start + d, p, sim, master);
                }
                self.stats.max_period_busy_ns = self.stats.max_period_busy_ns.max(self.period_busy_ns);
                if self.busy_until_ns > until_ns || self.pending.iter().any(|p| p.ready_ns < until_ns) {
                    self.stats.overruns += 1;
                }
                self.period_start_ns = until_ns;
                self.period_busy_ns = 0;
            }
        }
    }
}

/// The master's deadline in the period starting at `t_us`: [`crate::bus::COMPUTE_US`] before its
/// end on the timed bus, its end on the ideal one.
pub fn deadline_us(bus: &InProcessBus, t_us: u64, period_us: u64) -> u64 {
    if bus.timed() {
        t_us + period_us - crate::bus::COMPUTE_US.min(period_us / 2)
    } else {
        t_us + period_us
    }
}
