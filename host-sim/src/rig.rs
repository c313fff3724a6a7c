//! Controller, drives and arm in one process on an ideal in-process bus, in lockstep: the plant
//! advances exactly one control period per cycle, so a run is deterministic and as fast as the CPU
//! allows.
//!
//! One period of [`Rig::step`] at time t:
//!
//! 1. the drives' timers run (boot, heartbeat, watchdog, limits) with the joint state at t;
//! 2. the master starts the cycle: its frames (cycle frame, bring-up requests) reach every drive,
//!    which answer (heartbeats, parameter responses and — with [`Latch::OnSync`] — state replies);
//! 3. the arm moves from t to t + T under the drives' torques and the external wrench (RK4, at most
//!    0.1 ms per step); until every drive is operational its brakes hold it still;
//! 4. with [`Latch::EndOfPeriod`] (the default here: the collapsed delay of `docs/protocol.md`
//!    §3.3) the drives now sample the arm and reply;
//! 5. the master reads the replies and runs the law ([`Master::end_cycle`]); its torques go out
//!    with the next cycle frame.
//!
//! Every frame is delivered to every other node in order, and can be logged with its time.

use armbus_firmware::bus::{BusError, CanBus};
use armbus_firmware::law::Controller;
use armbus_firmware::law::Reference;
use armbus_firmware::runtime::{Master, RuntimeConfig};
use armbus_protocol::node::NodeState;
use armbus_protocol::params::{ParamId, ParamValue};
use armbus_protocol::{Layout, NodeId, RawFrame};
use nalgebra::{SVector, Vector6};

use crate::drive::{DriveOptions, JointSense, Latch, SimDrive};
use crate::plant::{Plant, PlantError};

/// The master's side of the in-process bus.
#[derive(Debug, Default)]
pub struct MasterPort {
    /// Frames the master sent, not yet delivered.
    pub sent: Vec<RawFrame>,
    /// Frames waiting for the master.
    pub inbox: std::collections::VecDeque<RawFrame>,
    /// Everything the master saw and did, in order, when enabled (for replay on the MCU).
    pub trace: Option<Vec<MasterEvent>>,
    now_us: u64,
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
        let f = self.inbox.pop_front().ok_or(nb::Error::WouldBlock)?;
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

/// A logged frame: time (µs) and the frame.
pub type LoggedFrame = (u64, RawFrame);

/// Controller, N drives and the arm.
pub struct Rig<const N: usize> {
    /// The bus master running the firmware controller.
    pub master: Master<f64, N>,
    /// The drives, joint 1 first.
    pub drives: Vec<SimDrive>,
    /// The arm.
    pub plant: Plant<N>,
    /// The master's bus port.
    pub port: MasterPort,
    /// Simulated time, µs.
    pub t_us: u64,
    /// Control period, µs.
    pub period_us: u64,
    /// Every frame on the bus, when enabled.
    pub log: Option<Vec<LoggedFrame>>,
    /// Bit rates to charge each frame its exact duration (stuff bits included) for the load
    /// account; `None` on the ideal bus.
    pub rates: Option<armbus_protocol::timing::BitRates>,
    /// Bus time used by every frame delivered so far, ns (with `rates`).
    pub bus_time_ns: u64,
    brakes: bool,
}

impl<const N: usize> Rig<N> {
    /// A rig with ideal drives for `layout`, the arm at rest at `q0`, the master configured with
    /// `config`.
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
        let plant = Plant::new(controller.model, q0);
        let master = Master::new(layout, controller, reference, config)?;
        let drives = (1..=N)
            .filter_map(|j| NodeId::new(j as u8))
            .map(|n| {
                SimDrive::new(
                    n,
                    0,
                    DriveOptions { latch, ..Default::default() },
                    &[(ParamId::HeartbeatPeriodMs, ParamValue::U32(100))],
                )
            })
            .collect();
        Ok(Self {
            master,
            drives,
            plant,
            port: MasterPort::default(),
            t_us: 0,
            period_us: u64::from(config.period_us),
            log: None,
            rates: None,
            bus_time_ns: 0,
            brakes: true,
        })
    }

    fn sense(&self, j: usize) -> JointSense {
        JointSense { q_rad: self.plant.q_rad[j], qd_rad_s: self.plant.qd_rad_s[j] }
    }

    /// Delivers `frames` from node `from` (None: the master) to every other node; their answers
    /// are delivered in turn.
    fn deliver(&mut self, frames: Vec<RawFrame>, from: Option<usize>) {
        let mut queue: std::collections::VecDeque<(Option<usize>, RawFrame)> =
            frames.into_iter().map(|f| (from, f)).collect();
        while let Some((src, f)) = queue.pop_front() {
            if let Some(log) = self.log.as_mut() {
                log.push((self.t_us, f));
            }
            if let Some(r) = &self.rates {
                use armbus_protocol::timing::bits::{exact_bits, FrameFormat};
                let format = if f.fd() {
                    FrameFormat::Fd { extended: f.is_extended(), brs: f.brs() }
                } else {
                    FrameFormat::Classic { extended: f.is_extended() }
                };
                if let Ok(b) = exact_bits(format, f.raw_id(), f.payload()) {
                    self.bus_time_ns += r.duration_ns(&b);
                }
            }
            if src.is_some() {
                self.port.inbox.push_back(f);
            }
            for (j, d) in self.drives.iter_mut().enumerate() {
                if src == Some(j) {
                    continue;
                }
                let mut out = Vec::new();
                d.receive(self.t_us, &f, &mut out);
                queue.extend(out.into_iter().map(|o| (Some(j), o)));
            }
        }
    }

    /// One control period (see the module docs).
    ///
    /// # Errors
    /// When the arm's dynamics fail (a singular M, a diverged state).
    pub fn step(&mut self, wrench: &impl Fn(f64) -> Vector6<f64>) -> Result<(), PlantError> {
        let t = self.t_us;
        for j in 0..N {
            let sense = self.sense(j);
            let mut out = Vec::new();
            if let Some(d) = self.drives.get_mut(j) {
                d.poll(t, sense, &mut out);
            }
            self.deliver(out, Some(j));
        }
        self.port.now_us = t;
        self.master.receive_all(t, &mut self.port);
        self.port.event(MasterEvent::Start(t));
        self.master.start_cycle(t);
        self.master.flush(&mut self.port);
        let sent = std::mem::take(&mut self.port.sent);
        self.deliver(sent, None);
        self.master.receive_all(t, &mut self.port);

        // The arm moves under the drives' torques; brakes hold it until all are operational.
        if self.brakes && self.drives.iter().all(|d| d.state() == NodeState::Operational) {
            self.brakes = false;
        }
        let period_s = self.period_us as f64 * 1e-6;
        if !self.brakes {
            let tau = SVector::<f64, N>::from_fn(|j, _| self.drives.get(j).map(|d| d.torque_nm()).unwrap_or(0.0));
            self.plant.t_s = t as f64 * 1e-6;
            self.plant.advance_held(period_s, &tau, wrench)?;
        }
        self.t_us = t + self.period_us;
        self.plant.t_s = self.t_us as f64 * 1e-6;

        for j in 0..N {
            let sense = self.sense(j);
            let mut out = Vec::new();
            if let Some(d) = self.drives.get_mut(j) {
                d.reply_deferred(self.t_us, sense, &mut out);
            }
            self.deliver(out, Some(j));
        }
        self.port.now_us = self.t_us;
        self.master.receive_all(self.t_us, &mut self.port);
        self.port.event(MasterEvent::End(self.t_us));
        self.master.end_cycle(self.t_us);
        Ok(())
    }

    /// `true` while the brakes hold the arm (not every drive operational yet).
    pub fn braked(&self) -> bool {
        self.brakes
    }
}
