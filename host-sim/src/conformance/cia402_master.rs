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
//! [`SteppedMaster`] can be checked (the suite's own broken masters are [`Quirked`]).

use armbus_firmware::runtime::cia402::{Cia402Master, Cia402Phase};
use armbus_protocol::canopen::cia402::{command::DISABLE_VOLTAGE, objects as o, Command, State};
use armbus_protocol::canopen::emcy::EmcyRepr;
use armbus_protocol::canopen::nmt::{NmtCommand, NmtRepr, NmtState};
use armbus_protocol::canopen::sdo::{Address, Data, SdoRequest, SdoResponse};
use armbus_protocol::canopen::sync::SyncRepr;
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::RawFrame;

use super::cia402::ServedDrives;
use super::{Check, SteppedMaster};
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

/// One session's record: every frame the master sent, by cycle, and when every drive was in
/// operation enabled (the first operational cycle).
struct Record {
    sent: Vec<Vec<RawFrame>>,
    operational_at: Option<usize>,
    event_at: Option<usize>,
    /// Per drive: its RPDO1 mapping at the session's end.
    rpdo1: [Rpdo1Map; CHECK_DRIVES],
    /// Per drive: its producer heartbeat time at the session's end, ms.
    heartbeat_ms: [u32; CHECK_DRIVES],
}

fn node_of(f: &RawFrame, function: Function) -> Option<u8> {
    let c = CobId::classify(f.raw_id() as u16)?;
    (c.function == function && !f.is_extended()).then_some(c.node)
}

/// An SDO request of the master to `node`.
fn sdo(f: &RawFrame) -> Option<(u8, SdoRequest)> {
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

/// An RPDO1 to a node: (node, controlword, target torque ‰) as the default mapping has them
/// (the suite's broken masters, around a master whose mapping puts the controlword first).
fn rpdo1(f: &RawFrame) -> Option<(u8, u16, i16)> {
    let n = node_of(f, Function::Rpdo(1))?;
    let d = f.payload();
    let cw = u16::from_le_bytes([*d.first()?, *d.get(1)?]);
    let t = i16::from_le_bytes([*d.get(2)?, *d.get(3)?]);
    Some((n, cw, t))
}

/// An RPDO1 to a node as its drive's mapping in `rec` reads it: (node, controlword, torque ‰,
/// target velocity in increments/s, 0 where not mapped).
fn rpdo1_in(rec: &Record, f: &RawFrame) -> Option<(u8, u16, i16, i32)> {
    let n = node_of(f, Function::Rpdo(1))?;
    let m = rec.rpdo1.get(usize::from(n).wrapping_sub(1))?;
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

fn is_sync(f: &RawFrame) -> bool {
    f.raw_id() == 0x080 && !f.is_extended()
}

fn addr(obj: &armbus_protocol::canopen::cia402::Object) -> Address {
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

/// Runs one session of `cycles` periods against `master`.
fn run(master: &mut dyn SteppedMaster, bench: &Bench, session: Session, cycles: usize) -> Record {
    let period = bench.period_us;
    let mut served = drives(bench, session);
    let event_node = EVENT_NODE.iter().find(|(s, _)| *s == session).map_or(0, |e| e.1);
    let mut rec = Record {
        sent: Vec::new(),
        operational_at: None,
        event_at: None,
        rpdo1: [Rpdo1Map::default(); CHECK_DRIVES],
        heartbeat_ms: [0; CHECK_DRIVES],
    };
    // What the played drives send, filtered by the session's event.
    let muted = |rec: &Record, f: &RawFrame| -> bool {
        let Some(c) = CobId::classify(f.raw_id() as u16) else { return false };
        rec.event_at.is_some()
            && c.node == event_node
            && match session {
                Session::Silent => true,
                Session::Heartbeat => c.function == Function::Heartbeat,
                _ => false,
            }
    };
    let mut pending: Vec<RawFrame> = Vec::new();
    for c in 0..cycles {
        let t = c as u64 * period;
        if rec.operational_at.is_none() && served.drives().iter().all(|(d, _)| d.state() == State::OperationEnabled) {
            rec.operational_at = Some(c);
        }
        match (session, rec.operational_at.map(|o| c - o)) {
            (Session::Stop, Some(60)) => {
                master.request_stop();
                rec.event_at = Some(c);
            }
            (Session::Fault, Some(20)) => {
                if let Some((d, _)) = served.drives_mut().get_mut(usize::from(event_node) - 1) {
                    d.fault(FAULT_CODE);
                }
                rec.event_at = Some(c);
            }
            (Session::Silent | Session::Heartbeat, Some(20)) => rec.event_at = Some(c),
            _ => {}
        }
        // The drives' time-driven frames since the last period's end (heartbeats, EMCY, boot-up).
        served.advance(t, &mut pending);
        for f in std::mem::take(&mut pending).iter().filter(|f| !muted(&rec, f)) {
            master.handle_frame(t, f);
        }
        let frames = master.start_cycle(t);
        let mut answers = Vec::new();
        for f in &frames {
            served.receive(f, &mut answers);
        }
        for a in answers.iter().filter(|a| !muted(&rec, a)) {
            master.handle_frame(t + 100, a);
        }
        let mut now = t;
        while now + 200 < t + period {
            now = (now + 1000).min(t + period - 200);
            served.advance(now, &mut pending);
            for f in std::mem::take(&mut pending).iter().filter(|f| !muted(&rec, f)) {
                master.handle_frame(now, f);
            }
        }
        master.end_cycle(t + period - 100);
        rec.sent.push(frames);
    }
    for (k, (d, _)) in served.drives().iter().enumerate().take(CHECK_DRIVES) {
        let od = d.dictionary();
        rec.rpdo1[k] = Rpdo1Map::of(od);
        rec.heartbeat_ms[k] = od.get(addr(&o::PRODUCER_HEARTBEAT));
    }
    rec
}

fn check(name: &'static str, rule: &'static str, pass: bool, detail: String) -> Check {
    Check { name, section: "cia402 §16", rule, pass, detail }
}

/// The frames the master sent in a session, in order, with their cycle.
fn flat(rec: &Record) -> impl Iterator<Item = (usize, &RawFrame)> {
    rec.sent.iter().enumerate().flat_map(|(c, fs)| fs.iter().map(move |f| (c, f)))
}

/// The frames before the first that `until` is true of (all of them when none is).
fn before(rec: &Record, until: impl Fn(&RawFrame) -> bool) -> Vec<&RawFrame> {
    flat(rec).map(|(_, f)| f).take_while(|f| !until(f)).collect()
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
    let started = flat(&mismatch).filter(|(_, f)| nodes().any(|n| starts(f, n))).count();
    let enabled = flat(&mismatch).filter(|(_, f)| nodes().any(|n| enables(&mismatch, f, n))).count();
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
    let ms = u64::from(rec.heartbeat_ms.get(3).copied().unwrap_or(0).max(1));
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
            let mut n = [0u8; CHECK_DRIVES];
            for node in frames.iter().filter_map(|f| node_of(f, Function::Rpdo(1))) {
                if let Some(x) = n.get_mut(usize::from(node).wrapping_sub(1)) {
                    *x += 1;
                }
            }
            if let Some(k) = n.iter().position(|x| *x > 1) {
                doubles.push(format!("{name} cycle {c} drive {}", k + 1));
            }
        }
        for (c, f) in flat(r) {
            if let Some(node) = node_of(f, Function::Rpdo(1)) {
                let want = r.rpdo1.get(usize::from(node).wrapping_sub(1)).map_or(0, |m| m.bytes);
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
    let Some(e) = r.event_at else {
        return check(name, rule, false, "the master never became operational".into());
    };
    let from = e + within.unwrap_or(1);
    let mut bad = None;
    let mut disabled = [None::<usize>; CHECK_DRIVES];
    for (c, frames) in r.sent.iter().enumerate().skip(from) {
        for (node, cw, t, v) in frames.iter().filter_map(|f| rpdo1_in(r, f)) {
            let k = usize::from(node).wrapping_sub(1);
            let stopping = matches!(Command::of(cw), Command::QuickStop | Command::DisableVoltage);
            if disabled.get(k).copied().flatten().is_some() && cw != DISABLE_VOLTAGE {
                bad = bad.or(Some(format!("cycle {c}: controlword {cw:#06x} to drive {node} after its disable")));
            } else if !stopping || t != 0 || v != 0 {
                bad = bad.or(Some(format!(
                    "cycle {c}: drive {node} controlword {cw:#06x}, torque {t} ‰, target velocity {v} inc/s"
                )));
            }
            if Command::of(cw) == Command::DisableVoltage {
                if let Some(d) = disabled.get_mut(k) {
                    *d = d.or(Some(c));
                }
            }
        }
    }
    let missing: Vec<usize> = if disables {
        (0..CHECK_DRIVES).filter(|k| disabled[*k].is_none()).map(|k| k + 1).collect()
    } else {
        Vec::new()
    };
    let pass = bad.is_none() && missing.is_empty();
    let detail = match (&bad, missing.is_empty()) {
        (Some(b), _) => b.clone(),
        (None, false) => format!("never disabled: drives {missing:?}"),
        (None, true) if disables => format!(
            "stop at cycle {e}; every drive disabled by cycle {}",
            disabled.iter().flatten().max().copied().unwrap_or(0)
        ),
        (None, true) => format!("event at cycle {e}; stopping from cycle {from}"),
    };
    check(name, rule, pass, detail)
}

/// A master broken one rule at a time (the suite's own test doubles), around the firmware's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Cia402MasterQuirk {
    /// The firmware master as it is.
    None,
    /// Never reads the device type (answers itself with profile 402; fails checks-before-start).
    SkipsDeviceType,
    /// Never writes the consumer heartbeat (answers the write itself; fails heartbeat-watched).
    SkipsHeartbeat,
    /// Never writes the max torque (answers itself; fails max-torque-before-enable).
    SkipsMaxTorque,
    /// Never reads the mode display back (answers itself with CST; fails cst-before-enable).
    SkipsModeReadback,
    /// Believes every drive's rated torque is the configured one (fails refuses-wrong-drive).
    IgnoresRatedTorque,
    /// Never sends the disable voltage after a stop (fails stop-quick-then-disable).
    NoDisable,
    /// Drops every 50th SYNC (fails sync-each-period).
    DropsSync,
    /// Sends every RPDO1 twice (fails one-rpdo-per-period).
    DoubleCommand,
    /// Sends every RPDO1 with two bytes more than mapped (fails rpdo-length; in CST only: the
    /// damping path's RPDO1 has 8 bytes already).
    LongRpdo,
    /// Sees every statusword as operation enabled and no EMCY (fails stops-on-drive-fault).
    IgnoresFaults,
    /// Stands in a drive's last TPDOs for missing ones, for ever (fails stops-on-silent-drive).
    IgnoresSilence,
    /// Stands in a heartbeat for every drive each cycle (fails stops-on-lost-heartbeat).
    IgnoresHeartbeat,
}

/// The firmware's CiA 402 master with a [`Cia402MasterQuirk`].
pub struct Quirked<const N: usize> {
    master: Cia402Master<f64, N>,
    quirk: Cia402MasterQuirk,
    syncs: u32,
    /// Per drive: its last TPDO1 and TPDO2, and whether they came this cycle.
    last: [[Option<RawFrame>; 2]; N],
    got: [[bool; 2]; N],
}

impl<const N: usize> Quirked<N> {
    /// `master` broken as `quirk` says.
    pub fn new(master: Cia402Master<f64, N>, quirk: Cia402MasterQuirk) -> Self {
        Self { master, quirk, syncs: 0, last: [[None; 2]; N], got: [[false; 2]; N] }
    }

    /// Takes out the master's SDO requests `drop` is true of and answers each itself with `answer`.
    fn forge(
        &mut self,
        now_us: u64,
        frames: &mut Vec<RawFrame>,
        drop: impl Fn(&SdoRequest) -> bool,
        answer: impl Fn(&SdoRequest) -> Option<SdoResponse>,
    ) {
        let mut forged = Vec::new();
        frames.retain(|f| match sdo(f) {
            Some((n, r)) if drop(&r) => {
                forged.extend(
                    answer(&r).and_then(|a| RawFrame::new_standard(0x580 + u16::from(n), &a.emit(), false, false)),
                );
                false
            }
            _ => true,
        });
        for f in forged {
            SteppedMaster::handle_frame(&mut self.master, now_us, &f);
        }
    }
}

impl<const N: usize> SteppedMaster for Quirked<N> {
    fn start_cycle(&mut self, now_us: u64) -> Vec<RawFrame> {
        use Cia402MasterQuirk as Q;
        self.got = [[false; 2]; N];
        let mut frames = SteppedMaster::start_cycle(&mut self.master, now_us);
        let ack = |r: &SdoRequest| match r {
            SdoRequest::Download(a, _) => Some(SdoResponse::Download(*a)),
            _ => None,
        };
        let mode = if self.master.config().damping_path { 9 } else { 10 };
        match self.quirk {
            Q::SkipsDeviceType => self.forge(
                now_us,
                &mut frames,
                |r| *r == SdoRequest::Upload(addr(&o::DEVICE_TYPE)),
                |_| Some(SdoResponse::Upload(addr(&o::DEVICE_TYPE), Data::of(402, 4))),
            ),
            Q::SkipsHeartbeat => {
                self.forge(now_us, &mut frames, |r| matches!(r, SdoRequest::Download(a, _) if a.index == 0x1016), ack);
            }
            Q::SkipsMaxTorque => self.forge(
                now_us,
                &mut frames,
                |r| matches!(r, SdoRequest::Download(a, _) if *a == addr(&o::MAX_TORQUE)),
                ack,
            ),
            Q::SkipsModeReadback => self.forge(
                now_us,
                &mut frames,
                |r| *r == SdoRequest::Upload(addr(&o::MODES_DISPLAY)),
                |_| Some(SdoResponse::Upload(addr(&o::MODES_DISPLAY), Data::of(mode, 1))),
            ),
            Q::NoDisable => frames.retain(|f| rpdo1(f).is_none_or(|(_, cw, _)| cw != DISABLE_VOLTAGE)),
            Q::DropsSync => {
                let syncs = &mut self.syncs;
                frames.retain(|f| {
                    if !is_sync(f) {
                        return true;
                    }
                    *syncs += 1;
                    !(*syncs).is_multiple_of(50)
                });
            }
            Q::DoubleCommand => {
                let twice: Vec<RawFrame> = frames.iter().filter(|f| rpdo1(f).is_some()).copied().collect();
                frames.extend(twice);
            }
            Q::LongRpdo => {
                for f in frames.iter_mut() {
                    if rpdo1(f).is_some() {
                        let mut d = f.payload().to_vec();
                        d.extend([0, 0]);
                        *f = RawFrame::new_standard(f.raw_id() as u16, &d, false, false).unwrap_or(*f);
                    }
                }
            }
            _ => {}
        }
        frames
    }

    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        use Cia402MasterQuirk as Q;
        let Some(c) = CobId::classify(f.raw_id() as u16) else {
            return SteppedMaster::handle_frame(&mut self.master, now_us, f);
        };
        let k = usize::from(c.node).wrapping_sub(1);
        let mut f = *f;
        match (self.quirk, c.function) {
            (Q::IgnoresRatedTorque, Function::SdoTx) => {
                if let (Some(SdoResponse::Upload(a, _)), Some(d)) =
                    (SdoResponse::parse(f.payload()), self.master.drives().get(k))
                {
                    if a == addr(&o::RATED_TORQUE) {
                        let r = SdoResponse::Upload(a, Data::of(d.rated_torque_mnm, 4));
                        f = RawFrame::new_standard(f.raw_id() as u16, &r.emit(), false, false).unwrap_or(f);
                    }
                }
            }
            (Q::IgnoresFaults, Function::Emcy) if EmcyRepr::parse(f.payload()).is_some_and(|e| !e.is_reset()) => {
                return;
            }
            (Q::IgnoresFaults, Function::Tpdo(1)) => {
                let mut d = f.payload().to_vec();
                if let Some(sw) = d.get_mut(..2) {
                    let s = u16::from_le_bytes([sw[0], sw[1]]);
                    if State::from_statusword(s) == Some(State::Fault) {
                        sw.copy_from_slice(&State::OperationEnabled.statusword().to_le_bytes());
                    }
                }
                f = RawFrame::new_standard(f.raw_id() as u16, &d, false, false).unwrap_or(f);
            }
            _ => {}
        }
        if let Function::Tpdo(p @ 1..=2) = c.function {
            if let (Some(last), Some(got)) = (self.last.get_mut(k), self.got.get_mut(k)) {
                last[usize::from(p) - 1] = Some(f);
                got[usize::from(p) - 1] = true;
            }
        }
        SteppedMaster::handle_frame(&mut self.master, now_us, &f);
    }

    fn end_cycle(&mut self, now_us: u64) {
        use Cia402MasterQuirk as Q;
        if self.master.phase() == Cia402Phase::Operational {
            match self.quirk {
                Q::IgnoresSilence => {
                    for k in 0..N {
                        for p in 0..2 {
                            if let (false, Some(f)) = (self.got[k][p], self.last[k][p]) {
                                SteppedMaster::handle_frame(&mut self.master, now_us, &f);
                            }
                        }
                    }
                }
                Q::IgnoresHeartbeat => {
                    for d in self.master.drives() {
                        if let Some(f) = RawFrame::new_standard(
                            0x700 + u16::from(d.node),
                            &[NmtState::Operational as u8],
                            false,
                            false,
                        ) {
                            SteppedMaster::handle_frame(&mut self.master, now_us, &f);
                        }
                    }
                }
                _ => {}
            }
        }
        SteppedMaster::end_cycle(&mut self.master, now_us);
    }

    fn request_stop(&mut self) {
        SteppedMaster::request_stop(&mut self.master);
    }
}
