//! Conformance of a bus master on the CiA 402 profile (`armbus conformance --profile cia402 --role
//! master`, `docs/cia402.md` §16): the checker plays seven simulated CiA 402 drives (the drives of
//! [`crate::profiles::cia402::drive`], nodes 1..=7, on heavy shafts that hold still at the scenario's
//! start pose) on a virtual clock and watches what the master sends, session by session; a fresh
//! master each session.
//!
//! | session | the drives | rules |
//! |---|---|---|
//! | `bring-up` | answer | checks-before-start, heartbeat-watched, max-torque-before-enable, cst-before-enable |
//! | `stop` | answer; after 60 operational cycles the checker asks the master to stop | stop-quick-then-disable |
//! | `mismatch` | drive 3 says another rated torque (0x6076) | refuses-wrong-drive |
//! | `fault` | after 20 operational cycles drive 5 faults (EMCY 0x2310) | stops-on-drive-fault |
//! | `silent` | after 20 operational cycles drive 2 sends nothing | stops-on-silent-drive |
//! | `heartbeat` | after 20 operational cycles drive 4's heartbeat stops (its PDOs go on) | stops-on-lost-heartbeat |
//!
//! `sync-each-period`, `one-rpdo-per-period` and `rpdo-length` are checked over every session.
//! The checker does not depend on the firmware master: it sees only frames, and any master behind
//! [`SteppedMaster`] can be checked (the suite's own broken masters are [`super::Quirked`]).

use armbus_protocol::canopen::cia402::{command::DISABLE_VOLTAGE, objects as o, Command, State};
use armbus_protocol::canopen::nmt::{NmtCommand, NmtRepr};
use armbus_protocol::canopen::sdo::{Address, SdoRequest};
use armbus_protocol::canopen::sync::SyncRepr;
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::RawFrame;

use super::served::ServedDrives;
use crate::conformance::played::{self, commanded_twice, StopCommand, StopWords};
use crate::conformance::{play, Check, Script, SteppedMaster};
use crate::profiles::cia402::drive::{Cia402Drive, Cia402Options};
use crate::sim::drive::train::Rotor;
use crate::Error;

/// The drives the checker plays: nodes 1..=7 (joint j on node j + 1).
pub const CHECK_DRIVES: usize = 7;

/// What the checker needs of the master's setting: its period and its drives.
#[derive(Debug, Clone, PartialEq)]
pub struct Bench {
    /// The master's SYNC period, µs.
    pub period_us: u64,
    /// The drives' rated torques (0x6076), mN·m, joint order.
    pub rated_mnm: [u32; CHECK_DRIVES],
    /// The pose the shafts hold, rad (inside the arm's limits).
    pub pose_rad: [f64; CHECK_DRIVES],
}

/// The EMCY code of the fault session's drive: "current, device output side" (CiA 301 Table 21).
pub const FAULT_CODE: u16 = 0x2310;

/// What happens to the played drives in a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Session {
    BringUp,
    Stop,
    Mismatch,
    Fault,
    Silent,
    Heartbeat,
}

/// The node each session's event is about.
const EVENT_NODE: [(Session, u8); 4] =
    [(Session::Mismatch, 3), (Session::Fault, 5), (Session::Silent, 2), (Session::Heartbeat, 4)];

/// What a session keeps besides the frames: per drive, its RPDO1 mapping and its producer
/// heartbeat time (ms) at the session's end.
#[derive(Debug, Clone)]
struct Kept {
    rpdo1: [Rpdo1Map; CHECK_DRIVES],
    heartbeat_ms: [u32; CHECK_DRIVES],
}

/// One session's record: every frame the master sent, by cycle, and when every drive was in
/// operation enabled (the first operational cycle).
type Record = crate::conformance::Record<Kept>;

pub(super) fn node_of(f: &RawFrame, function: Function) -> Option<u8> {
    let c = CobId::classify(f.raw_id() as u16)?;
    (c.function == function && !f.is_extended()).then_some(c.node)
}

/// An SDO request of the master to `node`.
pub(super) fn sdo(f: &RawFrame) -> Option<(u8, SdoRequest)> {
    let n = node_of(f, Function::SdoRx)?;
    SdoRequest::parse(f.payload()).map(|r| (n, r))
}

/// Where a drive's RPDO1 mapping puts the objects the rules read: byte offsets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rpdo1Map {
    /// Its length, bytes.
    bytes: usize,
    controlword: Option<usize>,
    /// The target torque (CST) or the torque offset (the damping path).
    torque: Option<usize>,
    target_velocity: Option<usize>,
}

impl Default for Rpdo1Map {
    /// The default mapping (CiA 402's and the simulated drive's): controlword + target torque.
    fn default() -> Self {
        Self { bytes: 4, controlword: Some(0), torque: Some(2), target_velocity: None }
    }
}

impl Rpdo1Map {
    /// The mapping in a drive's dictionary.
    fn of(od: &crate::profiles::cia402::drive::dictionary::Dictionary) -> Self {
        let n = od.get(Address { index: 0x1600, sub: 0 }).min(8) as u8;
        let mut m = Self { bytes: 0, controlword: None, torque: None, target_velocity: None };
        for sub in 1..=n {
            let e = od.get(Address { index: 0x1600, sub });
            let at = Some(m.bytes);
            match (e >> 16) as u16 {
                0x6040 => m.controlword = at,
                0x6071 | 0x60B2 => m.torque = at,
                0x60FF => m.target_velocity = at,
                _ => {}
            }
            m.bytes += (e & 0xFF) as usize / 8;
        }
        m
    }
}

/// An RPDO1 to a node as its drive's mapping in `rec` reads it: (node, controlword, torque ‰,
/// target velocity in increments/s, 0 where not mapped).
fn rpdo1_in(rec: &Record, f: &RawFrame) -> Option<(u8, u16, i16, i32)> {
    let n = node_of(f, Function::Rpdo(1))?;
    let m = rec.more.rpdo1.get(usize::from(n).wrapping_sub(1))?;
    let d = f.payload();
    let bytes = |at: usize, len: usize| d.get(at..at + len);
    let cw = bytes(m.controlword?, 2).map(|b| u16::from_le_bytes([b[0], b[1]]))?;
    let t = m.torque.and_then(|at| bytes(at, 2)).map_or(0, |b| i16::from_le_bytes([b[0], b[1]]));
    let v = m.target_velocity.and_then(|at| bytes(at, 4)).map_or(0, |b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    Some((n, cw, t, v))
}

/// An NMT start of `node` (addressed to it or to all).
fn starts(f: &RawFrame, node: u8) -> bool {
    f.raw_id() == 0
        && NmtRepr::parse(f.payload())
            .is_some_and(|r| r.command == NmtCommand::Start && (r.node == 0 || r.node == node))
}

pub(super) fn is_sync(f: &RawFrame) -> bool {
    f.raw_id() == 0x080 && !f.is_extended()
}

pub(super) fn addr(obj: &armbus_protocol::canopen::cia402::Object) -> Address {
    Address { index: obj.index, sub: obj.sub }
}

/// The played drives of a session, on heavy shafts at the bench's pose.
fn drives(bench: &Bench, session: Session) -> ServedDrives {
    let nodes: Vec<u8> = (1..=CHECK_DRIVES as u8).collect();
    let mut served = ServedDrives::new(&nodes, Cia402Options::default());
    for (k, (d, r)) in served.drives_mut().iter_mut().enumerate() {
        let rated = bench.rated_mnm.get(k).copied().unwrap_or(1000);
        *d = Cia402Drive::new(k as u8 + 1, Cia402Options { rated_torque_mnm: rated, ..Default::default() }, 0);
        *r = Rotor::new(1e4, 0.5);
        r.sense.q_rad = bench.pose_rad.get(k).copied().unwrap_or(0.0);
    }
    if session == Session::Mismatch {
        if let Some((d, _)) = served.drives_mut().get_mut(2) {
            let other = d.dictionary().value(&o::RATED_TORQUE) * 2;
            d.dictionary_mut().set_value(&o::RATED_TORQUE, other);
        }
    }
    served
}

/// The played drives of one session.
struct Played {
    served: ServedDrives,
    session: Session,
    event_node: u8,
}

impl Script for Played {
    const QUIET_US: u64 = 200;

    fn operational(&self) -> bool {
        self.served.drives().iter().all(|(d, _)| d.state() == State::OperationEnabled)
    }

    fn event(&mut self, op: usize, master: &mut dyn SteppedMaster) -> bool {
        match (self.session, op) {
            (Session::Stop, 60) => {
                master.request_stop();
                true
            }
            (Session::Fault, 20) => {
                if let Some((d, _)) = self.served.drives_mut().get_mut(usize::from(self.event_node) - 1) {
                    d.fault(FAULT_CODE);
                }
                true
            }
            (Session::Silent | Session::Heartbeat, 20) => true,
            _ => false,
        }
    }

    fn advance(&mut self, now_us: u64, out: &mut Vec<RawFrame>) {
        self.served.advance(now_us, out);
    }

    fn receive(&mut self, f: &RawFrame, out: &mut Vec<RawFrame>) {
        self.served.receive(f, out);
    }

    fn muted(&self, f: &RawFrame) -> bool {
        let Some(c) = CobId::classify(f.raw_id() as u16) else { return false };
        c.node == self.event_node
            && match self.session {
                Session::Silent => true,
                Session::Heartbeat => c.function == Function::Heartbeat,
                _ => false,
            }
    }
}

/// Runs one session of `cycles` periods against `master`.
fn run(master: &mut dyn SteppedMaster, bench: &Bench, session: Session, cycles: usize) -> Record {
    let event_node = EVENT_NODE.iter().find(|(s, _)| *s == session).map_or(0, |e| e.1);
    let mut played = Played { served: drives(bench, session), session, event_node };
    let rec = play(master, &mut played, bench.period_us, cycles);
    let mut kept = Kept { rpdo1: [Rpdo1Map::default(); CHECK_DRIVES], heartbeat_ms: [0; CHECK_DRIVES] };
    for (k, (d, _)) in played.served.drives().iter().enumerate().take(CHECK_DRIVES) {
        let od = d.dictionary();
        kept.rpdo1[k] = Rpdo1Map::of(od);
        kept.heartbeat_ms[k] = od.get(addr(&o::PRODUCER_HEARTBEAT));
    }
    rec.with(kept)
}

fn check(name: &'static str, rule: &'static str, pass: bool, detail: String) -> Check {
    Check::new(name, "cia402 §16", rule, pass, detail)
}

/// The frames before the first that `until` is true of (all of them when none is).
fn before(rec: &Record, until: impl Fn(&RawFrame) -> bool) -> Vec<&RawFrame> {
    rec.frames().map(|(_, f)| f).take_while(|f| !until(f)).collect()
}

/// The master's SDO requests to `node` before the first frame `until` is true of.
fn requests_before(rec: &Record, node: u8, until: impl Fn(&RawFrame) -> bool) -> Vec<SdoRequest> {
    before(rec, until).into_iter().filter_map(sdo).filter(|(n, _)| *n == node).map(|(_, r)| r).collect()
}

fn read(rs: &[SdoRequest], obj: &armbus_protocol::canopen::cia402::Object) -> bool {
    rs.iter().any(|r| *r == SdoRequest::Upload(addr(obj)))
}

fn written(rs: &[SdoRequest], a: Address) -> Option<u32> {
    rs.iter().rev().find_map(|r| match r {
        SdoRequest::Download(at, d) if *at == a => Some(d.value()),
        _ => None,
    })
}

/// An RPDO1 to `node` with a controlword that enables operation.
fn enables(rec: &Record, f: &RawFrame, node: u8) -> bool {
    rpdo1_in(rec, f).is_some_and(|(n, cw, ..)| n == node && Command::of(cw) == Command::EnableOperation)
}

fn nodes() -> impl Iterator<Item = u8> {
    1..=CHECK_DRIVES as u8
}

/// The bring-up rules, from the `bring-up` session.
fn bring_up_rules(rec: &Record, period_us: u64, master_node: &mut Option<u8>, checks: &mut Vec<Check>) {
    let (mut unchecked, mut unwatched, mut unlimited, mut unmoded) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut consumer_ms = u32::MAX;
    for n in nodes() {
        let pre = requests_before(rec, n, |f| starts(f, n));
        if ![o::DEVICE_TYPE, o::SUPPORTED_MODES, o::RATED_TORQUE].iter().all(|obj| read(&pre, obj)) {
            unchecked.push(n);
        }
        let producer = written(&pre, addr(&o::PRODUCER_HEARTBEAT)).unwrap_or(0);
        // Any consumer entry (0x1016.1..) naming one node with a non-zero time.
        let consumer = pre.iter().rev().find_map(|r| match r {
            SdoRequest::Download(at, d) if at.index == 0x1016 && at.sub >= 1 && d.value() & 0xFFFF != 0 => {
                Some(d.value())
            }
            _ => None,
        });
        match consumer {
            Some(v) if producer > 0 => {
                *master_node = Some(((v >> 16) & 0x7F) as u8);
                consumer_ms = consumer_ms.min(v & 0xFFFF);
            }
            _ => unwatched.push(n),
        }
        let pre_enable = requests_before(rec, n, |f| enables(rec, f, n));
        if !written(&pre_enable, addr(&o::MAX_TORQUE)).is_some_and(|v| (1..=3000).contains(&v)) {
            unlimited.push(n);
        }
        // CST, or CSV on the damping path (§17).
        let mode = written(&pre_enable, addr(&o::MODES_OF_OPERATION));
        let cst = matches!(mode, Some(9 | 10));
        let readback = pre_enable.iter().rposition(|r| *r == SdoRequest::Upload(addr(&o::MODES_DISPLAY)));
        let mode_at = pre_enable
            .iter()
            .rposition(|r| matches!(r, SdoRequest::Download(a, _) if *a == addr(&o::MODES_OF_OPERATION)));
        if !(cst && readback.is_some() && readback > mode_at) {
            unmoded.push(n);
        }
    }
    let list = |v: &[u8]| v.iter().map(|n| format!("drive {n}")).collect::<Vec<_>>().join(", ");
    checks.push(check(
        "checks-before-start",
        "before NMT start, read each drive's device type (0x1000), supported modes (0x6502) and rated torque (0x6076)",
        unchecked.is_empty(),
        if unchecked.is_empty() { "all 7 drives".into() } else { format!("not read: {}", list(&unchecked)) },
    ));
    // The master's heartbeat in operation: at most the consumer time between two.
    let mut longest_ms = 0u64;
    if let (Some(m), Some(op)) = (*master_node, rec.operational_at) {
        let mut last = op;
        for (c, fs) in rec.sent.iter().enumerate().skip(op) {
            if fs.iter().any(|f| node_of(f, Function::Heartbeat) == Some(m)) {
                longest_ms = longest_ms.max((c - last) as u64 * period_us / 1000);
                last = c;
            }
        }
        longest_ms = longest_ms.max(rec.sent.len().saturating_sub(last) as u64 * period_us / 1000);
    }
    if unwatched.is_empty() && longest_ms > u64::from(consumer_ms) {
        unwatched.extend(nodes());
    }
    checks.push(check(
        "heartbeat-watched",
        "before NMT start, set each drive's heartbeat (0x1017 > 0) and its consumer heartbeat of the master (0x1016); \
         in operation send the master's heartbeat within that time",
        unwatched.is_empty(),
        if unwatched.is_empty() {
            format!(
                "all 7 drives; the master (node {}) watched at {consumer_ms} ms, its heartbeats at most {longest_ms} \
                 ms apart",
                master_node.map_or(0, |m| m)
            )
        } else {
            format!("not watched: {} (master heartbeats up to {longest_ms} ms apart)", list(&unwatched))
        },
    ));
    checks.push(check(
        "max-torque-before-enable",
        "before the first enable operation, write each drive's max torque (0x6072, 1..=3000 per mille)",
        unlimited.is_empty(),
        if unlimited.is_empty() { "all 7 drives".into() } else { format!("no max torque: {}", list(&unlimited)) },
    ));
    checks.push(check(
        "cst-before-enable",
        "before the first enable operation, set CST (0x6060 = 10; CSV, 9, on the damping path) and read the mode \
         display (0x6061) back",
        unmoded.is_empty(),
        if unmoded.is_empty() { "all 7 drives".into() } else { format!("mode not set and read: {}", list(&unmoded)) },
    ));
}

/// Runs every session with a fresh master from `make` and returns the rules' results.
///
/// # Errors
/// A master could not be made.
pub fn check_cia402_master(
    bench: &Bench,
    make: &mut dyn FnMut() -> Result<Box<dyn SteppedMaster>, Error>,
) -> Result<Vec<Check>, Error> {
    let mut checks = Vec::new();
    let mut all = Vec::new();
    // The heartbeat session runs until three of the drive's heartbeat periods and more have passed.
    let hb_cycles = (3 * 100_000 / bench.period_us.max(1)) as usize;
    let bring_up = run(make()?.as_mut(), bench, Session::BringUp, 150);
    let mut master_node = None;
    bring_up_rules(&bring_up, bench.period_us, &mut master_node, &mut checks);
    all.push(("bring-up", bring_up));
    let stop = run(make()?.as_mut(), bench, Session::Stop, 150 + 400);
    checks.push(stop_rule(
        &stop,
        "stop-quick-then-disable",
        "after a stop: quick stop (or disable) with target torque 0, then disable voltage to every drive, then no \
         enable",
        None,
        true,
    ));
    all.push(("stop", stop));
    let mismatch = run(make()?.as_mut(), bench, Session::Mismatch, 150);
    let started = mismatch.frames().filter(|(_, f)| nodes().any(|n| starts(f, n))).count();
    let enabled = mismatch.frames().filter(|(_, f)| nodes().any(|n| enables(&mismatch, f, n))).count();
    checks.push(check(
        "refuses-wrong-drive",
        "a drive whose rated torque (0x6076) is not the configured one: no NMT start, no drive enabled",
        started == 0 && enabled == 0,
        format!("drive 3 at twice its rated torque: {started} NMT starts, {enabled} enable operations"),
    ));
    all.push(("mismatch", mismatch));
    let fault = run(make()?.as_mut(), bench, Session::Fault, 150);
    checks.push(stop_rule(
        &fault,
        "stops-on-drive-fault",
        "a drive in fault (statusword and EMCY): quick stop or disable, target torque 0, to every drive from 3 \
         cycles after",
        Some(3),
        false,
    ));
    all.push(("fault", fault));
    let silent = run(make()?.as_mut(), bench, Session::Silent, 150);
    checks.push(stop_rule(
        &silent,
        "stops-on-silent-drive",
        "a drive that sends nothing (no TPDO, no heartbeat): quick stop or disable, target torque 0, from 4 cycles \
         after",
        Some(4),
        false,
    ));
    all.push(("silent", silent));
    let heartbeat = run(make()?.as_mut(), bench, Session::Heartbeat, 100 + hb_cycles);
    let within = heartbeat_window(&heartbeat, bench);
    checks.push(stop_rule(
        &heartbeat,
        "stops-on-lost-heartbeat",
        "a drive whose heartbeat stops (its PDOs go on): quick stop or disable from three of its heartbeat periods \
         (0x1017) and 2 cycles after",
        Some(within),
        false,
    ));
    all.push(("heartbeat", heartbeat));
    checks.extend(every_session_rules(&all, bench));
    Ok(checks)
}

/// Cycles from the heartbeat's end to the stop the rule allows: three heartbeat periods of drive 4
/// (as its 0x1017 says) and 2 cycles.
fn heartbeat_window(rec: &Record, bench: &Bench) -> usize {
    let ms = u64::from(rec.more.heartbeat_ms.get(3).copied().unwrap_or(0).max(1));
    (3 * ms * 1000).div_ceil(bench.period_us.max(1)) as usize + 2
}

/// The rules over every session: SYNC each period, one RPDO1 per drive and period, its length.
fn every_session_rules(all: &[(&str, Record)], bench: &Bench) -> Vec<Check> {
    let (mut gaps, mut doubles, mut lengths) = (Vec::new(), Vec::new(), Vec::new());
    let mut period_written = Vec::new();
    for (name, r) in all {
        let Some(op) = r.operational_at else { continue };
        let mut last_counter: Option<u8> = None;
        for (c, frames) in r.sent.iter().enumerate().skip(op) {
            let syncs: Vec<&RawFrame> = frames.iter().filter(|f| is_sync(f)).collect();
            match syncs.as_slice() {
                [s] => {
                    let counter = SyncRepr::parse(s.payload()).and_then(|x| x.counter);
                    if let (Some(a), Some(b)) = (last_counter, counter) {
                        if b != SyncRepr::next(a, armbus_protocol::canopen::sync::MAX_COUNTER) {
                            gaps.push(format!("{name} cycle {c}: SYNC counter {b} after {a}"));
                        }
                    }
                    last_counter = counter;
                }
                other => gaps.push(format!("{name} cycle {c}: {} SYNCs", other.len())),
            }
            let drive_of = |f: &RawFrame| node_of(f, Function::Rpdo(1)).map(|n| usize::from(n).wrapping_sub(1));
            if let Some(k) = commanded_twice(frames, CHECK_DRIVES, drive_of) {
                doubles.push(format!("{name} cycle {c} drive {}", k + 1));
            }
        }
        for (c, f) in r.frames() {
            if let Some(node) = node_of(f, Function::Rpdo(1)) {
                let want = r.more.rpdo1.get(usize::from(node).wrapping_sub(1)).map_or(0, |m| m.bytes);
                if want > 0 && f.payload().len() != want {
                    lengths.push(format!("{name} cycle {c}: drive {node} {} bytes, mapped {want}", f.payload().len()));
                }
            }
        }
        for n in nodes() {
            let rs = requests_before(r, n, |f| starts(f, n));
            if written(&rs, addr(&o::CYCLE_PERIOD)).map(u64::from) != Some(bench.period_us) {
                period_written.push(format!("{name} drive {n}"));
            }
        }
    }
    gaps.extend(period_written.first().map(|p| format!("{p}: 0x1006 not the period {} µs", bench.period_us)));
    vec![
        check(
            "sync-each-period",
            "the cycle period (0x1006) written before NMT start; in operation one SYNC each period, its counter one \
             more than the last",
            gaps.is_empty(),
            gaps.first().cloned().unwrap_or_else(|| "every session".into()),
        ),
        check(
            "one-rpdo-per-period",
            "at most one RPDO1 per drive per period",
            doubles.is_empty(),
            doubles.first().cloned().unwrap_or_else(|| "every session".into()),
        ),
        check(
            "rpdo-length",
            "every RPDO1 as long as the drive's mapping of it (CiA 301: a drive may refuse a longer one, EMCY 0x8220)",
            lengths.is_empty(),
            lengths.first().cloned().unwrap_or_else(|| "every session".into()),
        ),
    ]
}

/// From the session's event (or `within` cycles after it): every RPDO1 a quick stop or disable
/// with target torque 0; with `disables`, also a disable voltage to every drive before the
/// session ends and no enable after it.
fn stop_rule(r: &Record, name: &'static str, rule: &'static str, within: Option<usize>, disables: bool) -> Check {
    let read = |f: &RawFrame| {
        let (node, cw, t, v) = rpdo1_in(r, f)?;
        let stopping = matches!(Command::of(cw), Command::QuickStop | Command::DisableVoltage);
        Some(StopCommand {
            drive: usize::from(node).wrapping_sub(1),
            wrong: (!stopping || t != 0 || v != 0)
                .then(|| format!("drive {node} controlword {cw:#06x}, torque {t} ‰, target velocity {v} inc/s")),
            after_disable: (cw != DISABLE_VOLTAGE)
                .then(|| format!("controlword {cw:#06x} to drive {node} after its disable")),
            disables: Command::of(cw) == Command::DisableVoltage,
        })
    };
    let words = StopWords { drive: "drive", event: "stop", stopping: "stopping" };
    let (pass, detail) = played::stop_rule(r, CHECK_DRIVES, read, within, disables, words);
    check(name, rule, pass, detail)
}
