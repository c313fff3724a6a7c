//! A simulated CiA 402 servo drive on CANopen (`docs/cia402.md`): frames in, frames and a joint
//! torque out, as [`crate::profiles::native::drive::SimDrive`] is for armbus' own protocol and
//! [`crate::profiles::damiao::motor::DamiaoMotor`] for a Damiao motor.
//!
//! * [`dictionary`]: its object dictionary, one definition for the drive and its EDS.
//! * NMT: initialising → boot-up → pre-operational; start, stop, pre-operational, reset node
//!   (stored values back), reset communication (stored 0x1000..=0x1FFF back). SDOs in
//!   pre-operational and operational, PDOs in operational only.
//! * SDO server on 0x600 + node (expedited), with CiA 301's PDO rules: a mapping changes only
//!   while its PDO is invalid (COB-ID bit 31) and its count is 0; a count is accepted only when its
//!   entries are mappable objects of the right size, 64 bits at most, writable ones for an RPDO.
//! * PDOs: RPDOs on their configured COB-IDs, applied at once (transmission type 254/255) or at
//!   the next SYNC (0..=240); TPDOs sampled and sent at every n-th SYNC (type n, 1..=240), or
//!   every event-timer period (254/255 with a timer).
//! * The CiA 402 state machine on the controlword (SDO or RPDO); cyclic synchronous torque (10):
//!   `τ = (target torque + torque offset) ‰ · rated`; cyclic synchronous velocity (9): `τ = K_v
//!   (v_target − v) + torque offset` with `K_v` in 0x2000 (the damping path of `docs/cia402.md`),
//!   both clamped at the max torque 0x6072 and evaluated at the drive's loop rate; quick stop:
//!   the drive's velocity loop ([`QuickStopLoop`]: a PI on the speed, its integral seeded with the
//!   torque the joint carried, so it keeps carrying the load) follows a ramp from the speed at the
//!   stop to rest, then switch on disabled (the joint's brake).
//! * Heartbeat producer (0x1017), consumer (0x1016.1: a missing heartbeat is EMCY 0x8130 and a
//!   fault), EMCY on every fault and its reset, error register 0x1001, error code 0x603F.

pub mod dictionary;

use armbus_protocol::canopen::cia402::{
    next_state, nm_to_permille, objects as o, permille_to_nm, settle, status_bits, Access, Mode, State, SAVE_SIGNATURE,
};
use armbus_protocol::canopen::emcy::{code, EmcyRepr};
use armbus_protocol::canopen::nmt::{NmtCommand, NmtRepr, NmtState};
use armbus_protocol::canopen::sdo::{abort, Address, Data, SdoRequest, SdoResponse};
use armbus_protocol::canopen::sync::SyncRepr;
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::RawFrame;

use self::dictionary::{Dictionary, INCREMENTS_PER_REV, MAPPING_ENTRIES, PDOS};
use crate::sim::drive::JointSense;

/// Below this speed a quick stop has come to rest, rad/s.
pub const STOPPED_RAD_S: f64 = 0.01;

/// The largest position the drive's encoder monitoring takes as a reading, rad (a thousand
/// radians: beyond any joint's travel).
pub const MAX_READING_RAD: f64 = 1.0e3;

/// The largest speed it takes as a reading, rad/s.
pub const MAX_READING_RAD_S: f64 = 1.0e4;

/// The drive's velocity loop in a quick stop (`docs/cia402.md` §18), as a servo drive's: a PI on
/// the speed toward a reference ramped from the speed at the stop to 0 at `decel_rad_s2`,
/// `τ = K_p (v_ref − v) + I`, `İ = K_i (v_ref − v)`, the integral seeded with the torque the drive
/// applied at the stop (the load it carried, gravity included), both clamped at the max torque
/// 0x6072 (the integral too: no wind-up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuickStopLoop {
    /// Proportional gain where the drive's velocity gain 0x2000 is 0, per N·m of rated torque,
    /// N·m·s/rad per N·m (the gain is this times the rated torque).
    pub kp_per_rated_nm: f64,
    /// The integral's corner, 1/s: `K_i = K_p · integral_rad_s`.
    pub integral_rad_s: f64,
    /// The ramp's deceleration, rad/s².
    pub decel_rad_s2: f64,
}

/// The quick stop's loop of the simulated drives: `K_p` 0.5 N·m·s/rad per N·m rated (5 N·m·s/rad
/// for 10 N·m, 20 for 40; the old braking `−D v` had the same D), `K_i = 50 K_p` per s, 10 000 rad/s² (at the torque limit: a loaded joint at 1 rad/s has its reference at rest after one tick).
pub const QUICK_STOP_LOOP: QuickStopLoop =
    QuickStopLoop { kp_per_rated_nm: 0.5, integral_rad_s: 50.0, decel_rad_s2: 10_000.0 };

/// Settings of a simulated drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cia402Options {
    /// Rated torque (0x6076's default), mN·m.
    pub rated_torque_mnm: u32,
    /// Rate of its torque and velocity loop, Hz.
    pub loop_hz: f64,
    /// Time from power-on (or a reset) to its boot-up message, µs.
    pub boot_us: u64,
}

impl Default for Cia402Options {
    fn default() -> Self {
        Self { rated_torque_mnm: 10_000, loop_hz: 10_000.0, boot_us: 1_000 }
    }
}

/// Its NMT state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nmt {
    /// Before the boot-up message.
    Initialising,
    /// SDOs, no PDOs.
    PreOperational,
    /// SDOs and PDOs.
    Operational,
    /// Only NMT and heartbeats.
    Stopped,
}

impl Nmt {
    fn heartbeat(self) -> NmtState {
        match self {
            Self::Initialising => NmtState::BootUp,
            Self::PreOperational => NmtState::PreOperational,
            Self::Operational => NmtState::Operational,
            Self::Stopped => NmtState::Stopped,
        }
    }
}

/// What a drive counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cia402Stats {
    /// SDO requests answered.
    pub sdo: u64,
    /// Of them, aborted.
    pub sdo_aborts: u64,
    /// RPDOs applied.
    pub rpdo: u64,
    /// RPDOs refused for their length (EMCY 0x8210).
    pub rpdo_short: u64,
    /// TPDOs sent.
    pub tpdo: u64,
    /// SYNCs received in operational.
    pub sync: u64,
    /// EMCY frames sent.
    pub emcy: u64,
}

/// One simulated CiA 402 drive.
#[derive(Debug, Clone)]
pub struct Cia402Drive {
    node: u8,
    options: Cia402Options,
    od: Dictionary,
    stored: Dictionary,
    nmt: Nmt,
    boot_at_us: u64,
    state: State,
    prev_cw: u16,
    /// Synchronous RPDOs received since the last SYNC, to apply at the next.
    pending: [Option<RawFrame>; PDOS as usize],
    sync_counts: [u8; PDOS as usize],
    next_event_us: [Option<u64>; PDOS as usize],
    next_heartbeat_us: Option<u64>,
    consumer_deadline_us: Option<u64>,
    torque_nm: f64,
    internal_limit: bool,
    /// The quick stop's velocity reference and integral (torque), while in quick stop active.
    quick_stop: Option<(f64, f64)>,
    next_tick_us: u64,
    outbox: Vec<RawFrame>,
    stats: Cia402Stats,
}

fn at(obj: &armbus_protocol::canopen::cia402::Object) -> Address {
    Address { index: obj.index, sub: obj.sub }
}

fn frame(id: u16, data: &[u8]) -> Option<RawFrame> {
    RawFrame::new_standard(id, data, false, false)
}

impl Cia402Drive {
    /// Node `node` (1..=127), powered on at `now_us`: initialising, its boot-up message due after
    /// `options.boot_us`.
    pub fn new(node: u8, options: Cia402Options, now_us: u64) -> Self {
        let od = Dictionary::new(node, options.rated_torque_mnm);
        Self {
            node,
            options,
            stored: od.clone(),
            od,
            nmt: Nmt::Initialising,
            boot_at_us: now_us.saturating_add(options.boot_us),
            state: State::NotReadyToSwitchOn,
            prev_cw: 0,
            pending: [None; PDOS as usize],
            sync_counts: [0; PDOS as usize],
            next_event_us: [None; PDOS as usize],
            next_heartbeat_us: None,
            consumer_deadline_us: None,
            torque_nm: 0.0,
            internal_limit: false,
            quick_stop: None,
            next_tick_us: now_us,
            outbox: Vec::new(),
            stats: Cia402Stats::default(),
        }
    }

    /// Off and on again: the stored values come back, the rest is as at power-on.
    pub fn power_cycle(&mut self, now_us: u64) {
        let stored = self.stored.clone();
        *self = Self::new(self.node, self.options, now_us);
        self.od = stored.clone();
        self.stored = stored;
    }

    /// Its node id.
    pub fn node(&self) -> u8 {
        self.node
    }

    /// Its NMT state.
    pub fn nmt(&self) -> Nmt {
        self.nmt
    }

    /// Its CiA 402 state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Its dictionary.
    pub fn dictionary(&self) -> &Dictionary {
        &self.od
    }

    /// Its dictionary, to change as a drive's configuration tool (or a test's fault) would.
    pub fn dictionary_mut(&mut self) -> &mut Dictionary {
        &mut self.od
    }

    /// What it counted.
    pub fn stats(&self) -> Cia402Stats {
        self.stats
    }

    /// The torque it applies now (held between its ticks), N·m.
    pub fn torque_nm(&self) -> f64 {
        self.torque_nm
    }

    fn rated_mnm(&self) -> u32 {
        u32::try_from(self.od.value(&o::RATED_TORQUE)).unwrap_or(1).max(1)
    }

    // ---- faults and EMCY -------------------------------------------------------------------

    fn emcy(&mut self, error_code: u16) {
        if matches!(self.nmt, Nmt::Initialising | Nmt::Stopped) {
            return;
        }
        let register = self.od.value(&o::ERROR_REGISTER) as u8;
        let e = EmcyRepr { error_code, error_register: register, manufacturer: [0; 5] };
        if let Some(f) = frame(0x080 + u16::from(self.node), &e.emit()) {
            self.outbox.push(f);
            self.stats.emcy += 1;
        }
    }

    /// A fault with EMCY code `error_code` (a fault injection's, or the drive's own): torque off,
    /// fault reaction, fault; the EMCY is sent. A drive already in fault only sends the EMCY.
    pub fn fault(&mut self, error_code: u16) {
        let communication = error_code & 0xFF00 == 0x8100;
        let register = 0x01 | if communication { 0x10 } else { 0 };
        self.od.set_value(&o::ERROR_REGISTER, self.od.value(&o::ERROR_REGISTER) | register);
        self.od.set_value(&o::ERROR_CODE, i64::from(error_code));
        self.state = settle(next_state(self.state, self.prev_cw, self.prev_cw, true), false);
        self.torque_nm = 0.0;
        self.emcy(error_code);
    }

    fn apply_controlword(&mut self, cw: u16) {
        let before = self.state;
        self.state = settle(next_state(self.state, self.prev_cw, cw, false), false);
        self.prev_cw = cw;
        if before == State::Fault && self.state != State::Fault {
            self.od.set_value(&o::ERROR_REGISTER, 0);
            self.od.set_value(&o::ERROR_CODE, 0);
            self.emcy(0);
        }
        if !self.state.torque() {
            self.torque_nm = 0.0;
        }
    }

    /// Leaving operational while the drive applies torque: a quick stop.
    fn stop_torque(&mut self) {
        if self.state == State::OperationEnabled {
            self.state = State::QuickStopActive;
        }
    }

    // ---- time ------------------------------------------------------------------------------

    /// Time-driven frames up to `now_us` (boot-up, heartbeats, event-timer TPDOs, a missing
    /// heartbeat's EMCY, any pending EMCY) go to `out`.
    pub fn poll(&mut self, now_us: u64, sense: JointSense, out: &mut Vec<RawFrame>) {
        if self.nmt == Nmt::Initialising && now_us >= self.boot_at_us {
            self.nmt = Nmt::PreOperational;
            self.state = settle(self.state, false);
            out.extend(frame(0x700 + u16::from(self.node), &[NmtState::BootUp as u8]));
            self.schedule_heartbeat(now_us);
        }
        if self.nmt != Nmt::Initialising {
            if let Some(t) = self.next_heartbeat_us.filter(|t| now_us >= *t) {
                out.extend(frame(0x700 + u16::from(self.node), &[self.nmt.heartbeat() as u8]));
                let period = self.heartbeat_period_us();
                self.next_heartbeat_us =
                    (period > 0).then(|| t.saturating_add(period).max(now_us.saturating_sub(period) + period));
            }
            if self.consumer_deadline_us.is_some_and(|d| now_us >= d) {
                self.consumer_deadline_us = None;
                self.fault(code::HEARTBEAT);
            }
        }
        if self.nmt == Nmt::Operational {
            for k in 0..PDOS {
                let Some(t) = self.next_event_us[usize::from(k)].filter(|t| now_us >= *t) else { continue };
                let ms = self.od.get(Address { index: 0x1800 + u16::from(k), sub: 5 });
                self.next_event_us[usize::from(k)] = (ms > 0).then(|| t.max(now_us) + u64::from(ms) * 1000);
                self.send_tpdo(k, sense, out);
            }
        }
        out.append(&mut self.outbox);
    }

    fn heartbeat_period_us(&self) -> u64 {
        u64::from(self.od.get(at(&o::PRODUCER_HEARTBEAT))) * 1000
    }

    fn schedule_heartbeat(&mut self, now_us: u64) {
        let p = self.heartbeat_period_us();
        self.next_heartbeat_us = (p > 0).then_some(now_us + p);
    }

    fn schedule_events(&mut self, now_us: u64) {
        for k in 0..PDOS {
            let com = 0x1800 + u16::from(k);
            let tt = self.od.get(Address { index: com, sub: 2 });
            let ms = self.od.get(Address { index: com, sub: 5 });
            self.next_event_us[usize::from(k)] =
                (self.pdo_valid(com) && tt >= 254 && ms > 0).then(|| now_us + u64::from(ms) * 1000);
        }
    }

    /// The torque on the joint at `now_us` (held between the drive's ticks).
    pub fn torque(&mut self, now_us: u64, sense: JointSense) -> f64 {
        if now_us < self.next_tick_us {
            return self.torque_nm;
        }
        let period_us = (1e6 / self.options.loop_hz.max(1.0)).max(1.0) as u64;
        self.next_tick_us = now_us - (now_us - self.next_tick_us) % period_us + period_us;
        // Encoder monitoring, as a real drive's: a reading no encoder gives (not finite, or beyond
        // any joint's travel or speed) is a sensor fault, and the torque goes off.
        let plausible = sense.q_rad.is_finite()
            && sense.qd_rad_s.is_finite()
            && sense.q_rad.abs() <= MAX_READING_RAD
            && sense.qd_rad_s.abs() <= MAX_READING_RAD_S;
        if !plausible && self.state != State::Fault && self.nmt != Nmt::Initialising {
            self.fault(code::ENCODER);
        }
        let rated = self.rated_mnm();
        let max_nm = permille_to_nm(i16::try_from(self.od.value(&o::MAX_TORQUE)).unwrap_or(i16::MAX), rated);
        let offset_nm = permille_to_nm(self.od.value(&o::TORQUE_OFFSET) as i16, rated);
        let gain = self.od.value(&o::VELOCITY_GAIN) as f64 * 1e-6;
        let v = sense.qd_rad_s;
        let demand = match self.state {
            State::OperationEnabled => match Mode::from_raw(self.od.value(&o::MODES_DISPLAY) as u8) {
                Some(Mode::CyclicTorque) => permille_to_nm(self.od.value(&o::TARGET_TORQUE) as i16, rated) + offset_nm,
                Some(Mode::CyclicVelocity) => {
                    let target = self.od.value(&o::TARGET_VELOCITY) as f64 * core::f64::consts::TAU
                        / f64::from(INCREMENTS_PER_REV);
                    gain * (target - v) + offset_nm
                }
                _ => 0.0,
            },
            State::QuickStopActive => {
                let dt = period_us as f64 * 1e-6;
                let l = QUICK_STOP_LOOP;
                let kp = if gain > 0.0 { gain } else { l.kp_per_rated_nm * f64::from(rated) * 1e-3 };
                // Entered now: the ramp from the speed at the stop, the integral the torque carried.
                let (v_ref, integral) = self.quick_stop.unwrap_or((v, self.torque_nm));
                let v_ref = v_ref.signum() * (v_ref.abs() - l.decel_rad_s2 * dt).max(0.0);
                if v_ref == 0.0 && v.abs() < STOPPED_RAD_S {
                    self.state = settle(self.state, true);
                    self.quick_stop = None;
                    0.0
                } else {
                    let e = v_ref - v;
                    let integral = (integral + kp * l.integral_rad_s * e * dt).clamp(-max_nm, max_nm);
                    self.quick_stop = Some((v_ref, integral));
                    kp * e + integral
                }
            }
            _ => 0.0,
        };
        if self.state != State::QuickStopActive {
            self.quick_stop = None;
        }
        let clamped = demand.clamp(-max_nm, max_nm);
        self.internal_limit = clamped != demand;
        self.torque_nm = if clamped.is_finite() { clamped } else { 0.0 };
        self.torque_nm
    }

    // ---- frames ----------------------------------------------------------------------------

    /// A frame from the bus at `now_us`, the joint as the drive senses it then; its answers go to
    /// `out`. Frames it does not take are ignored (CANopen has no negative answer but the SDO
    /// abort).
    pub fn receive(&mut self, now_us: u64, f: &RawFrame, sense: JointSense, out: &mut Vec<RawFrame>) {
        if f.is_extended() || f.fd() {
            return;
        }
        let id = f.raw_id() as u16;
        let data = f.payload();
        if let Some(k) = (0..PDOS).find(|k| self.rpdo_cob(*k) == Some(id)) {
            if self.nmt == Nmt::Operational {
                self.rpdo(k, f);
            }
        } else if let Some(cob) = CobId::classify(id) {
            match cob.function {
                Function::Nmt => {
                    if let Some(n) = NmtRepr::parse(data).filter(|n| n.node == 0 || n.node == self.node) {
                        self.nmt_command(now_us, n.command);
                    }
                }
                Function::Sync if self.nmt == Nmt::Operational && SyncRepr::parse(data).is_some() => {
                    self.sync(sense, out);
                }
                Function::SdoRx
                    if cob.node == self.node && self.nmt != Nmt::Initialising && self.nmt != Nmt::Stopped =>
                {
                    if let Some(r) = SdoRequest::parse(data) {
                        self.sdo(now_us, r, sense, out);
                    }
                }
                Function::Heartbeat => {
                    let c = self.od.get(at(&o::CONSUMER_HEARTBEAT));
                    let (node, ms) = ((c >> 16) as u8, c & 0xFFFF);
                    if ms > 0 && node == cob.node {
                        self.consumer_deadline_us = Some(now_us + u64::from(ms) * 1000);
                    }
                }
                _ => {}
            }
        }
        out.append(&mut self.outbox);
    }

    fn nmt_command(&mut self, now_us: u64, c: NmtCommand) {
        match c {
            NmtCommand::Start => {
                if self.nmt != Nmt::Initialising {
                    self.nmt = Nmt::Operational;
                    self.sync_counts = [0; PDOS as usize];
                    self.schedule_events(now_us);
                }
            }
            NmtCommand::Stop => {
                if self.nmt != Nmt::Initialising {
                    self.stop_torque();
                    self.nmt = Nmt::Stopped;
                }
            }
            NmtCommand::PreOperational => {
                if self.nmt != Nmt::Initialising {
                    self.stop_torque();
                    self.nmt = Nmt::PreOperational;
                }
            }
            NmtCommand::ResetNode => {
                let stored = self.stored.clone();
                *self = Self { stats: self.stats, ..Self::new(self.node, self.options, now_us) };
                self.od = stored.clone();
                self.stored = stored;
            }
            NmtCommand::ResetCommunication => {
                self.stop_torque();
                self.od.restore(&self.stored.clone(), 0x1000, 0x1FFF);
                self.nmt = Nmt::Initialising;
                self.boot_at_us = now_us.saturating_add(self.options.boot_us);
                self.pending = [None; PDOS as usize];
                self.next_heartbeat_us = None;
                self.consumer_deadline_us = None;
            }
        }
    }

    fn sync(&mut self, sense: JointSense, out: &mut Vec<RawFrame>) {
        self.stats.sync += 1;
        for k in 0..PDOS {
            if let Some(f) = self.pending[usize::from(k)].take() {
                self.apply_rpdo(k, &f);
            }
        }
        for k in 0..PDOS {
            let com = 0x1800 + u16::from(k);
            let tt = self.od.get(Address { index: com, sub: 2 });
            if !self.pdo_valid(com) || !(1..=240).contains(&tt) {
                continue;
            }
            let c = &mut self.sync_counts[usize::from(k)];
            *c = c.saturating_add(1);
            if u32::from(*c) >= tt {
                *c = 0;
                self.send_tpdo(k, sense, out);
            }
        }
    }

    fn pdo_valid(&self, com: u16) -> bool {
        self.od.get(Address { index: com, sub: 1 }) & 0x8000_0000 == 0
    }

    fn rpdo_cob(&self, k: u8) -> Option<u16> {
        let com = 0x1400 + u16::from(k);
        self.pdo_valid(com).then(|| (self.od.get(Address { index: com, sub: 1 }) & 0x7FF) as u16)
    }

    /// The mapped objects of the PDO whose mapping parameter is `map`: (address, bytes).
    fn mapping(&self, map: u16) -> Vec<(Address, usize)> {
        let n = self.od.get(Address { index: map, sub: 0 }).min(u32::from(MAPPING_ENTRIES)) as u8;
        (1..=n)
            .map(|j| {
                let e = self.od.get(Address { index: map, sub: j });
                (Address { index: (e >> 16) as u16, sub: (e >> 8) as u8 }, ((e & 0xFF) / 8) as usize)
            })
            .collect()
    }

    fn rpdo(&mut self, k: u8, f: &RawFrame) {
        let need: usize = self.mapping(0x1600 + u16::from(k)).iter().map(|m| m.1).sum();
        if f.payload().len() < need {
            self.stats.rpdo_short += 1;
            self.emcy(code::PDO_LENGTH);
            return;
        }
        let tt = self.od.get(Address { index: 0x1400 + u16::from(k), sub: 2 });
        if tt <= 240 {
            self.pending[usize::from(k)] = Some(*f);
        } else {
            self.apply_rpdo(k, f);
        }
    }

    fn apply_rpdo(&mut self, k: u8, f: &RawFrame) {
        self.stats.rpdo += 1;
        let mut at_byte = 0usize;
        for (a, len) in self.mapping(0x1600 + u16::from(k)) {
            let Some(bytes) = f.payload().get(at_byte..at_byte + len) else { return };
            at_byte += len;
            let mut b = [0u8; 4];
            for (d, s) in b.iter_mut().zip(bytes) {
                *d = *s;
            }
            let raw = u32::from_le_bytes(b);
            self.write_object(a, raw);
        }
    }

    /// A value written by PDO or SDO (after the SDO's checks): the objects with an effect.
    fn write_object(&mut self, a: Address, raw: u32) {
        if a == at(&o::MODES_OF_OPERATION) {
            let m = raw as u8 as i8;
            if m != 0 && Mode::from_raw(m as u8).is_none_or(|m| !self.supports(m)) {
                return;
            }
            self.od.set(a, raw);
            // The display follows at once (a real drive takes a cycle or two).
            self.od.set(at(&o::MODES_DISPLAY), raw);
            return;
        }
        self.od.set(a, raw);
        if a == at(&o::CONTROLWORD) {
            self.apply_controlword(raw as u16);
        }
    }

    fn supports(&self, m: Mode) -> bool {
        self.od.get(at(&o::SUPPORTED_MODES)) & armbus_protocol::canopen::cia402::supported_mode_bit(m) != 0
    }

    /// The live objects, as the drive senses its joint now.
    fn refresh(&mut self, sense: JointSense) {
        let mut sw = self.state.statusword() | status_bits::REMOTE;
        if matches!(
            self.state,
            State::ReadyToSwitchOn | State::SwitchedOn | State::OperationEnabled | State::QuickStopActive
        ) {
            sw |= status_bits::VOLTAGE_ENABLED;
        }
        if self.state == State::OperationEnabled {
            sw |= status_bits::TARGET_REACHED;
        }
        if self.internal_limit {
            sw |= status_bits::INTERNAL_LIMIT;
        }
        self.od.set_value(&o::STATUSWORD, i64::from(sw));
        let per_rad = f64::from(INCREMENTS_PER_REV) / core::f64::consts::TAU;
        let inc = |x: f64| if x.is_finite() { (x * per_rad).round() as i64 } else { 0 };
        self.od.set_value(&o::POSITION_ACTUAL, inc(sense.q_rad));
        self.od.set_value(&o::VELOCITY_ACTUAL, inc(sense.qd_rad_s));
        let permille = nm_to_permille(self.torque_nm, self.rated_mnm(), i16::MAX as u16).map_or(0, |p| p.0);
        self.od.set_value(&o::TORQUE_ACTUAL, i64::from(permille));
    }

    fn send_tpdo(&mut self, k: u8, sense: JointSense, out: &mut Vec<RawFrame>) {
        self.refresh(sense);
        let mut data = Vec::with_capacity(8);
        for (a, len) in self.mapping(0x1A00 + u16::from(k)) {
            data.extend_from_slice(self.od.get(a).to_le_bytes().get(..len.min(4)).unwrap_or(&[]));
        }
        let id = (self.od.get(Address { index: 0x1800 + u16::from(k), sub: 1 }) & 0x7FF) as u16;
        if let Some(f) = frame(id, data.get(..data.len().min(8)).unwrap_or(&[])) {
            out.push(f);
            self.stats.tpdo += 1;
        }
    }

    // ---- SDO -------------------------------------------------------------------------------

    fn sdo(&mut self, now_us: u64, r: SdoRequest, sense: JointSense, out: &mut Vec<RawFrame>) {
        self.stats.sdo += 1;
        let answer = match r {
            SdoRequest::Upload(a) => {
                self.refresh(sense);
                match self.od.upload(a) {
                    Ok(d) => SdoResponse::Upload(a, d),
                    Err(c) => SdoResponse::Abort(a, c),
                }
            }
            SdoRequest::Download(a, d) => match self.download(now_us, a, d) {
                Ok(()) => SdoResponse::Download(a),
                Err(c) => SdoResponse::Abort(a, c),
            },
            // The client gave up: nothing to answer.
            SdoRequest::Abort(..) => return,
        };
        if matches!(answer, SdoResponse::Abort(..)) {
            self.stats.sdo_aborts += 1;
        }
        out.extend(frame(0x580 + u16::from(self.node), &answer.emit()));
    }

    fn download(&mut self, now_us: u64, a: Address, d: Data) -> Result<(), u32> {
        let raw = self.od.check_download(a, d)?;
        match a.index {
            0x1400..=0x1403 | 0x1800..=0x1803 => self.pdo_communication(a, raw)?,
            0x1600..=0x1603 | 0x1A00..=0x1A03 => self.pdo_mapping(a, raw)?,
            0x1010 => {
                if raw != SAVE_SIGNATURE {
                    return Err(abort::TRANSFER);
                }
                self.stored = self.od.clone();
                return Ok(());
            }
            0x6060 => {
                let m = raw as u8 as i8;
                if m != 0 && Mode::from_raw(m as u8).is_none_or(|m| !self.supports(m)) {
                    return Err(abort::RANGE);
                }
            }
            0x6076 if self.state.torque() => return Err(abort::DEVICE_STATE),
            _ => {}
        }
        self.write_object(a, raw);
        if a == at(&o::PRODUCER_HEARTBEAT) {
            self.schedule_heartbeat(now_us);
        }
        if a == at(&o::CONSUMER_HEARTBEAT) {
            self.consumer_deadline_us = None;
        }
        if a.index >= 0x1800 && a.index <= 0x1803 && self.nmt == Nmt::Operational {
            self.schedule_events(now_us);
        }
        Ok(())
    }

    fn pdo_communication(&self, a: Address, raw: u32) -> Result<(), u32> {
        let receive = a.index < 0x1800;
        match a.sub {
            1 => {
                // 11-bit identifiers only (bit 29 clear), and no new identifier while valid.
                let old = self.od.get(a);
                if raw & 0x2000_0000 != 0 || raw & 0x1FFF_F800 != 0 {
                    return Err(abort::RANGE);
                }
                let valid = |v: u32| v & 0x8000_0000 == 0;
                if valid(old) && valid(raw) && (old & 0x7FF) != (raw & 0x7FF) {
                    return Err(abort::DEVICE_STATE);
                }
                Ok(())
            }
            2 => {
                let ok = if receive { raw <= 240 || raw >= 254 } else { (1..=240).contains(&raw) || raw >= 254 };
                if ok {
                    Ok(())
                } else {
                    Err(abort::RANGE)
                }
            }
            _ => Ok(()),
        }
    }

    fn pdo_mapping(&self, a: Address, raw: u32) -> Result<(), u32> {
        let receive = a.index < 0x1A00;
        // 0x1600 + k → 0x1400 + k, 0x1A00 + k → 0x1800 + k.
        let com = a.index - 0x200;
        if self.pdo_valid(com) {
            return Err(abort::DEVICE_STATE);
        }
        if a.sub == 0 {
            if raw > u32::from(MAPPING_ENTRIES) {
                return Err(abort::RANGE);
            }
            let mut bits = 0u32;
            for j in 1..=raw as u8 {
                let e = self.od.get(Address { index: a.index, sub: j });
                self.mappable(e, receive)?;
                bits += e & 0xFF;
            }
            if bits > 64 {
                return Err(abort::PDO_TOO_LONG);
            }
            return Ok(());
        }
        if self.od.get(Address { index: a.index, sub: 0 }) != 0 {
            return Err(abort::DEVICE_STATE);
        }
        if raw == 0 {
            Ok(())
        } else {
            self.mappable(raw, receive)
        }
    }

    fn mappable(&self, e: u32, receive: bool) -> Result<(), u32> {
        let a = Address { index: (e >> 16) as u16, sub: (e >> 8) as u8 };
        let entry = self.od.entry(a).map_err(|_| abort::NOT_MAPPABLE)?;
        let size_ok = e & 0xFF == u32::from(entry.ty.size_bytes()) * 8;
        if !entry.pdo || !size_ok || (receive && entry.access != Access::Rw) {
            return Err(abort::NOT_MAPPABLE);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
