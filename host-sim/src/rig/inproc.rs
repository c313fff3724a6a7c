//! Controller, drives and arm in one process on the in-process bus ([`crate::bus::inproc`]), in
//! lockstep: the plant advances exactly one control period per cycle, so a run is deterministic
//! and as fast as the CPU allows.
//!
//! One period of [`Rig::step`] at time t (the simulator's steps are those of [`crate::sim::node`]):
//!
//! 1. the drives' timers run ([`SimNode::poll`]); on the ideal bus their frames reach the master
//!    now;
//! 2. the master starts the cycle ([`Master::start_cycle`]): its frames (cycle frames, bring-up
//!    requests) go on the bus; on the ideal bus they and the drives' answers are delivered at
//!    once, on the timed bus the period's traffic is arbitrated and timed;
//! 3. the arm moves from t to t + T ([`SimNode::advance`]); with [`Latch::EndOfPeriod`] (the
//!    ideal bus's default in `armbus demo`: the collapsed delay of `docs/protocol.md` §3.3) the
//!    drives then sample the arm and reply;
//! 4. at its deadline (t + T on the ideal bus, t + T − 100 µs on the timed one) the master reads
//!    the replies that have arrived and runs the law ([`Master::end_cycle`]); its torques go out
//!    with the next cycle frame.
//!
//! The same sequence runs across two processes over SocketCAN in [`crate::bus::lockstep`].

use armbus_firmware::bus::{BusError, CanBus};
use armbus_firmware::law::Controller;
use armbus_firmware::law::Reference;
use armbus_firmware::runtime::{Master, RuntimeConfig};
use armbus_protocol::{Layout, RawFrame};
use nalgebra::SVector;

use crate::bus::inproc::{BusMode, InProcessBus, MasterInbox};
use crate::profiles::native::node::SimNode;
use crate::sim::drive::{DriveOptions, Latch};
use crate::sim::plant::{Plant, PlantError};

/// The master's side of the in-process bus.
#[derive(Debug, Default)]
pub struct MasterPort {
    /// Frames the master sent, not yet delivered.
    pub sent: Vec<RawFrame>,
    /// Frames delivered to the master, with their reception time (µs).
    pub inbox: MasterInbox,
    /// Everything the master saw and did, in order, when enabled (for replay on the MCU).
    pub trace: Option<Vec<MasterEvent>>,
    pub(crate) now_us: u64,
}

/// One event of the master's life, for replaying it elsewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MasterEvent {
    /// A frame handed to the master at a time (µs).
    Rx(u64, RawFrame),
    /// `start_cycle` at a time.
    Start(u64),
    /// A frame the master transmitted.
    Tx(RawFrame),
    /// `end_cycle` at a time.
    End(u64),
}

impl CanBus for MasterPort {
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        self.sent.push(*frame);
        if let Some(t) = self.trace.as_mut() {
            t.push(MasterEvent::Tx(*frame));
        }
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        // Only what has arrived by the master's present.
        if self.inbox.front().is_none_or(|(t, _)| *t > self.now_us) {
            return Err(nb::Error::WouldBlock);
        }
        let (_, f) = self.inbox.pop_front().ok_or(nb::Error::WouldBlock)?;
        if let Some(t) = self.trace.as_mut() {
            t.push(MasterEvent::Rx(self.now_us, f));
        }
        Ok(f)
    }
}

impl MasterPort {
    fn event(&mut self, e: MasterEvent) {
        if let Some(t) = self.trace.as_mut() {
            t.push(e);
        }
    }
}

pub use crate::bus::inproc::LoggedFrame;

pub use crate::bus::COMPUTE_US;

/// Controller, N drives and the arm.
pub struct Rig<const N: usize> {
    /// The bus master running the firmware controller.
    pub master: Master<f64, N>,
    /// The drives and the arm.
    pub sim: SimNode<N>,
    /// The in-process bus.
    pub bus: InProcessBus,
    /// The master's bus port.
    pub port: MasterPort,
}

impl<const N: usize> Rig<N> {
    /// A rig with ideal drives for `layout` on the ideal bus, the arm at rest at `q0`, the master
    /// configured with `config`.
    ///
    /// # Errors
    /// When the layout does not have N joints.
    pub fn new(
        layout: Layout,
        controller: Controller<f64, N>,
        reference: Reference<f64, N>,
        config: RuntimeConfig,
        q0: SVector<f64, N>,
        latch: Latch,
    ) -> Result<Self, armbus_protocol::Error> {
        Self::with_drives(layout, controller, reference, config, q0, DriveOptions { latch, ..Default::default() })
    }

    /// A rig whose drives have `options`.
    ///
    /// # Errors
    /// When the layout does not have N joints.
    pub fn with_drives(
        layout: Layout,
        controller: Controller<f64, N>,
        reference: Reference<f64, N>,
        config: RuntimeConfig,
        q0: SVector<f64, N>,
        options: DriveOptions,
    ) -> Result<Self, armbus_protocol::Error> {
        let plant = Plant::new(*controller.model(), q0);
        let master = Master::new(layout, controller, reference, config)?;
        Ok(Self {
            master,
            sim: SimNode::new(plant, options, config.period().clock_us()),
            bus: InProcessBus::new(BusMode::Ideal, N),
            port: MasterPort::default(),
        })
    }

    /// Simulated time, µs.
    pub fn t_us(&self) -> u64 {
        self.sim.t_us
    }

    /// The master's side of one period: reads what has arrived, starts the cycle, puts its
    /// frames on the bus.
    fn master_start(&mut self, t: u64) {
        self.port.now_us = t;
        self.master.receive_all(t, &mut self.port);
        self.port.event(MasterEvent::Start(t));
        self.master.start_cycle(t);
        self.master.flush(&mut self.port);
        for f in std::mem::take(&mut self.port.sent) {
            self.bus.send(t, None, f);
        }
    }

    /// One control period (see the module docs).
    ///
    /// # Errors
    /// When the arm's dynamics fail (a singular M, a diverged state).
    pub fn step(&mut self) -> Result<(), PlantError> {
        let t = self.sim.t_us;
        let period = self.sim.period_us;
        self.bus.faults.t0_us = self.sim.t0_us;
        for (j, f) in self.sim.poll() {
            self.bus.send(t, Some(j), f);
        }
        if !self.bus.timed() {
            if let Some(id) = self.bus.faults.babble_id(t) {
                if let Some(f) = RawFrame::new_standard(id, &[0xFF; 8], false, false) {
                    for _ in 0..crate::sim::faults::IDEAL_BABBLE_FRAMES {
                        self.bus.send(t, Some(crate::bus::inproc::ROGUE), f);
                    }
                    self.bus.faults.stats.babbled += crate::sim::faults::IDEAL_BABBLE_FRAMES as u64;
                }
            }
            self.bus.run(t, &mut self.sim, &mut self.port.inbox);
        }
        self.master_start(t);
        let deadline = if self.bus.timed() {
            self.bus.run(t + period, &mut self.sim, &mut self.port.inbox);
            t + period - COMPUTE_US.min(period / 2)
        } else {
            self.bus.run(t, &mut self.sim, &mut self.port.inbox);
            self.port.now_us = t;
            self.master.receive_all(t, &mut self.port);
            t + period
        };
        let replies = self.sim.advance()?;
        let t1 = self.sim.t_us;
        for (j, f) in replies {
            self.bus.send(t1, Some(j), f);
        }
        if !self.bus.timed() {
            self.bus.run(t1, &mut self.sim, &mut self.port.inbox);
        }
        self.bus.faults.t0_us = self.sim.t0_us;
        self.port.now_us = deadline;
        self.master.receive_all(deadline, &mut self.port);
        self.port.event(MasterEvent::End(t1));
        self.master.end_cycle(t1);
        Ok(())
    }

    /// `true` while the brakes hold the arm (not every drive operational yet).
    pub fn braked(&self) -> bool {
        self.sim.braked()
    }
}
