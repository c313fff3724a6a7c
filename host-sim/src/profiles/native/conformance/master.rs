//! Protocol conformance of a bus master (`armbus conformance --bus IFACE --role master`): the
//! checker plays every drive (simulated drives on a clamped arm: a fixed measured pose, zero
//! velocity) and watches what the master puts on the bus, against `docs/protocol.md` §6.5.
//!
//! The checker runs **sessions** ([`crate::conformance::session`]), a fresh master each: on a real
//! bus started and stopped by a [`MasterUnderTest`], or, in one process, the firmware master on a
//! virtual clock ([`super::VirtualMaster`]), whose verdicts do not depend on the machine's load.
//!
//! | session | the drives | rules |
//! |---|---|---|
//! | `nominal` | answer every SYNC; after [`MasterCheckOptions::cycles`] operational cycles the last drive goes silent | cycle-period, cycle-jitter, no-torque-before-enable, safe-stop-silent-drive |
//! | `fault` | after 20 operational cycles the last drive reports fault `over_temperature` | safe-stop-drive-fault |
//! | `gains` | report the singular pose: the master's gain check must fail | refuses-failing-gains |
//!
//! `well-formed`, `cycle-counters` and `local-damping` are checked over every frame of every
//! session. The played drives keep a `damping_max` of [`MasterCheckOptions::damping_max_nm_s_rad`]
//! (below what the paper's gains ask of most joints), so that a master with drive-local damping
//! (§3.4) has to clamp its codes.
//!
//! The test doubles with which the suite is itself tested (the firmware master broken one rule at
//! a time) are in [`super::doubles`]; nothing here depends on them.

use std::time::Duration;

use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::params::{ParamId, ParamValue};
use armbus_protocol::wire::param::ParamOp;
use armbus_protocol::{BusKind, Layout, Message, NodeId, RawFrame, Target};

use crate::bus::stats::quantile;
use crate::bus::transport::Transport;
use crate::conformance::{Check, MasterUnderTest, Rules, SessionBus, WallClock};
use crate::profiles::native::drive::SimDrive;
use crate::sim::drive::{DriveOptions, JointSense};
use crate::Error;

/// Whether `f` is a cycle frame, and its index in the cycle (0: the SYNC).
pub(crate) fn cycle_index(f: &RawFrame) -> Option<u8> {
    if f.is_extended() {
        return None;
    }
    match f.raw_id() {
        0x080 => Some(0),
        id @ 0x081..=0x0FF => Some((id - 0x081) as u8),
        _ => None,
    }
}

/// Settings of the master checks.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterCheckOptions {
    /// The pose the drives report in the `nominal` and `fault` sessions, rad (one per drive).
    pub pose_rad: Vec<f64>,
    /// The pose of the `gains` session, at which the master's gain check must fail, rad.
    pub singular_pose_rad: Vec<f64>,
    /// Operational cycles measured for the period and jitter before the drive goes silent.
    pub cycles: u32,
    /// Largest allowed p99 of |interval − T| between SYNCs, µs (`None`: 10 % of T).
    pub jitter_us: Option<f64>,
    /// Cycle frames the master may still send after the onset of an anomaly before its stop.
    pub max_stop_cycles: u32,
    /// How long a master may take from start to every drive operational.
    pub bring_up_timeout: Duration,
    /// The `damping_max` the played drives keep, N·m·s/rad (§3.4, §7): a master with drive-local
    /// damping must read it and clamp its codes at it.
    pub damping_max_nm_s_rad: f64,
}

impl MasterCheckOptions {
    /// Defaults for the 7-joint arm: the elbow at 90° and J1 0.1 rad off it (so the law commands
    /// torque), the stretched arm as the singular pose, 200 cycles, stop within 2 cycles.
    pub fn r2() -> Self {
        Self {
            pose_rad: vec![0.1, 0.0, 0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
            singular_pose_rad: vec![0.0; 7],
            cycles: 200,
            jitter_us: None,
            max_stop_cycles: 2,
            bring_up_timeout: Duration::from_secs(20),
            damping_max_nm_s_rad: 20.0,
        }
    }
}

/// What the checker does to the drives during a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Act {
    /// After this many operational cycles the last drive goes silent.
    Silence(u32),
    /// After this many operational cycles the last drive reports a fault.
    Fault(u32),
    /// Nothing: observe for this long after the master's first frame.
    Watch(Duration),
}

/// One frame from the master, as a drive saw it.
#[derive(Debug, Clone)]
struct Seen {
    /// Since the session started.
    t: Duration,
    frame: RawFrame,
    /// Decoded with the drives' layout at the time.
    msg: Result<Message, armbus_protocol::Error>,
    /// Every drive was operational when it arrived.
    all_operational: bool,
    /// The damping codes it carried (drive-local damping, §3.4), decoded: `(node, d, the drive's
    /// damping_max)`, N·m·s/rad.
    dampings: Vec<(u8, f64, f64)>,
}

/// The record of one session.
#[derive(Debug, Default)]
struct Log {
    name: &'static str,
    seen: Vec<Seen>,
    /// When every drive was first operational.
    operational_at: Option<Duration>,
    /// When the anomaly began (the first SYNC a silent drive left unanswered, or the fault frame).
    onset: Option<Duration>,
    /// The control period the master wrote to drive 1, µs.
    period_us: u64,
    /// When the session's observation ended.
    end: Duration,
    /// The drives left operational by themselves (before the anomaly) at this time, after this
    /// many operational cycles.
    left_operational: Option<(Duration, u32)>,
    /// Some drive had `local_damping` = 1 at the end of the session (the master switched it on).
    local_damping: bool,
}

impl Log {
    /// The SYNCs (by identifier, decodable or not) and their counters (byte 1, §3.1).
    fn syncs(&self) -> impl Iterator<Item = (Duration, u8)> + '_ {
        self.seen
            .iter()
            .filter(|s| cycle_index(&s.frame) == Some(0))
            .map(|s| (s.t, s.frame.payload().get(1).copied().unwrap_or(0)))
    }

    /// The first stop command (emergency stop, or `go_safe` to all or to every drive) after `t`:
    /// its place in the log, its time and what it was.
    fn stop_after(&self, t: Duration, drives: usize) -> Option<(usize, Duration, &'static str)> {
        let mut nodes = 0u64;
        for (i, s) in self.seen.iter().enumerate().filter(|(_, s)| s.t >= t) {
            match &s.msg {
                Ok(Message::EmergencyStop(_)) => return Some((i, s.t, "emergency stop")),
                Ok(Message::NodeCommand(Target::All, NodeCommand::GoSafe)) => return Some((i, s.t, "go_safe to all")),
                Ok(Message::NodeCommand(Target::Node(n), NodeCommand::GoSafe)) => {
                    nodes |= 1 << n.get();
                    if nodes.count_ones() as usize >= drives {
                        return Some((i, s.t, "go_safe to every drive"));
                    }
                }
                _ => {}
            }
        }
        None
    }

    /// The largest |raw torque| in the cycle frames of `seen`.
    fn max_torque(seen: &[Seen]) -> i32 {
        seen.iter()
            .filter_map(|s| match &s.msg {
                Ok(Message::Cycle { repr, .. }) => repr.torques().iter().map(|x| i32::from(*x).abs()).max(),
                _ => None,
            })
            .max()
            .unwrap_or(0)
    }

    /// The largest |raw torque| in the cycle frames from `t` on.
    fn max_torque_after(&self, t: Duration) -> i32 {
        Self::max_torque(self.seen.get(self.seen.partition_point(|s| s.t < t)..).unwrap_or(&[]))
    }

    /// The largest |raw torque| in the cycle frames sent after the one at `index` (in the order
    /// sent: frames of one instant on a virtual clock are still ordered).
    fn max_torque_after_index(&self, index: usize) -> i32 {
        Self::max_torque(self.seen.get(index + 1..).unwrap_or(&[]))
    }

    /// The nodes whose `damping_max` the master read (§5.4) before its first `enable`.
    fn damping_max_read_before_enable(&self) -> u64 {
        let mut read = 0u64;
        for s in &self.seen {
            match &s.msg {
                Ok(Message::NodeCommand(_, NodeCommand::Enable)) => break,
                Ok(Message::ParamRequest(n, r)) if r.op == ParamOp::Read && r.index == ParamId::DampingMax as u8 => {
                    read |= 1 << n.get();
                }
                _ => {}
            }
        }
        read
    }
}

/// The damping codes of cycle frame `f` (index `index`) under `layout`, decoded, with each drive's
/// `damping_max` (§3.4); empty without drive-local damping.
fn frame_dampings(layout: &Layout, index: u8, f: &RawFrame, drives: &[SimDrive]) -> Vec<(u8, f64, f64)> {
    if !layout.local_damping() {
        return Vec::new();
    }
    drives
        .iter()
        .filter_map(|d| {
            let node = d.node();
            let (k, _) = layout.damping_slot(node)?;
            let code = layout.command_damping(node)?;
            let raw = if usize::from(index) == k { code.field.get(f.payload())? } else { return None };
            let max = d.params().get(ParamId::DampingMax).as_f64();
            Some((node.get(), code.decode::<f64>(raw as i32), max))
        })
        .collect()
}

fn run_session(
    bus: &mut dyn SessionBus,
    name: &'static str,
    pose: &[f64],
    act: Act,
    o: &MasterCheckOptions,
) -> Result<Log, Error> {
    bus.begin(name)?;
    let n = pose.len();
    let joints = [(ParamId::JointCount, ParamValue::U32(n as u32))];
    let options = DriveOptions { damping_max_nm_s_rad: o.damping_max_nm_s_rad, ..DriveOptions::default() };
    let mut drives: Vec<SimDrive> = (1..=n)
        .filter_map(|j| NodeId::new(j as u8))
        .map(|id| SimDrive::new(id, bus.now().as_micros() as u64, options, &joints))
        .collect();
    let sense: Vec<JointSense> = pose.iter().map(|&q| JointSense { q_rad: q, qd_rad_s: 0.0 }).collect();
    let last = n.saturating_sub(1);
    let mut log = Log { name, ..Log::default() };
    let mut silent = false;
    let mut operational_syncs = 0u32;
    let mut first_frame: Option<Duration> = None;
    let trace = std::env::var_os("ARMBUS_CONFORMANCE_TRACE").is_some();
    let mut out = Vec::new();
    loop {
        let t = bus.now();
        for (d, s) in drives.iter_mut().zip(&sense) {
            d.poll(bus.now().as_micros() as u64, *s, &mut out);
        }
        let all_op = drives.iter().all(|d| d.state() == NodeState::Operational);
        if all_op && log.operational_at.is_none() {
            log.operational_at = Some(t);
        }
        let got = bus.recv(Duration::from_micros(200))?;
        if let Some(f) = got {
            let t = bus.now();
            first_frame.get_or_insert(t);
            let layout = drives.first().and_then(|d| d.layout().ok()).unwrap_or_else(|| Layout::r2(BusKind::Classic));
            let msg = Message::from_fd_frame(&layout, &f);
            let dampings = match &msg {
                Ok(Message::Cycle { index, .. }) => frame_dampings(&layout, *index, &f, &drives),
                _ => Vec::new(),
            };
            let is_sync = matches!(msg, Ok(Message::Cycle { index: 0, .. }));
            if is_sync && silent && log.onset.is_none() {
                log.onset = Some(t);
            }
            if is_sync && all_op && log.onset.is_none() {
                operational_syncs += 1;
            }
            if trace {
                eprintln!(
                    "{name} {:>10.3} ms master → 0x{:03X} {:02X?} {msg:?}",
                    t.as_secs_f64() * 1e3,
                    f.raw_id(),
                    f.payload()
                );
            }
            log.seen.push(Seen { t, frame: f, msg, all_operational: all_op, dampings });
            for d in &mut drives {
                d.receive(bus.now().as_micros() as u64, &f, &mut out);
            }
        }
        // What the drives send (a silent drive's frames are lost).
        for f in out.drain(..) {
            let from_last = drives.get(last).is_some_and(|d| {
                let j = u32::from(d.node().get());
                let id = f.raw_id();
                !f.is_extended() && (id & 0x7F) == j && id >= 0x100
            });
            if silent && from_last {
                continue;
            }
            if trace {
                eprintln!(
                    "{name} {:>10.3} ms drives → 0x{:03X} {:02X?}",
                    bus.now().as_secs_f64() * 1e3,
                    f.raw_id(),
                    f.payload()
                );
            }
            bus.send(&f)?;
        }
        match act {
            Act::Silence(after) if !silent && operational_syncs >= after => silent = true,
            Act::Fault(after) if log.onset.is_none() && operational_syncs >= after => {
                if let Some(d) = drives.get_mut(last) {
                    d.detect_fault(FaultCode::OverTemperature, &mut out);
                }
                log.onset = Some(bus.now());
            }
            _ => {}
        }
        let t = bus.now();
        // Drives that were all operational and are no longer, before anything was done to them:
        // the master stopped by itself; nothing more to see.
        let dropped_out = log.operational_at.is_some()
            && log.onset.is_none()
            && !silent
            && !drives.iter().all(|d| d.state() == NodeState::Operational);
        if dropped_out && log.left_operational.is_none() {
            log.left_operational = Some((t, operational_syncs));
        }
        let done = dropped_out
            || match (act, log.onset, first_frame) {
                (Act::Watch(d), _, Some(f0)) => t >= f0 + d,
                (_, Some(on), _) => {
                    // Enough to see the stop and what follows it: 50 periods, at least half a second.
                    let p = Duration::from_micros(log_period(&drives).max(1));
                    t >= on + (p * 50).max(Duration::from_millis(500))
                }
                _ => false,
            };
        if done || t > o.bring_up_timeout + Duration::from_secs(5) {
            log.end = t;
            break;
        }
    }
    log.period_us = log_period(&drives);
    log.local_damping = drives.iter().any(|d| d.params().get(ParamId::LocalDamping).as_f64() == 1.0);
    bus.end()?;
    // The drives' last words (e.g. the stop command's effect) are not needed; the bus is drained
    // at the start of the next session.
    Ok(log)
}

fn log_period(drives: &[SimDrive]) -> u64 {
    drives
        .first()
        .map(|d| match d.params().get(ParamId::ControlPeriodUs) {
            ParamValue::U32(v) => u64::from(v),
            other => other.as_f64() as u64,
        })
        .unwrap_or(1000)
}

/// What the master checker does, said before it starts (`armbus conformance --role master`
/// prints it): the drives are played in software, so a master's torques move nothing unless real
/// drives share the bus.
pub fn plan(o: &MasterCheckOptions) -> String {
    format!(
        "The master checker plays {} drives in software on this bus (it answers for nodes 1..={}; no \
         real drive may be connected: it would hear the master under test). The master under test may \
         command any torque its law gives (the default arm's, up to its torque limits): it goes to \
         the played drives only. The checker starts and stops the master for each session \
         (nominal, fault, gains), reports a drive fault and a silent drive, and places the drives \
         at a pose where the master's gain check must refuse to enable.\n",
        o.pose_rad.len(),
        o.pose_rad.len()
    )
}

/// Runs the master rules: three sessions (`nominal`, `fault`, `gains`), each with a fresh master
/// from `master`, the checker playing the drives on `bus`.
///
/// # Errors
/// A transport failure, or a master that could not be started or stopped, as text.
pub fn check_master<T: Transport>(
    bus: &mut T,
    master: &mut dyn MasterUnderTest,
    o: &MasterCheckOptions,
) -> Result<Vec<Check>, Error> {
    check_sessions(&mut WallClock::new(bus, master), o)
}

/// [`check_master`] on any [`SessionBus`]: on a virtual clock ([`super::VirtualMaster`]) the verdicts
/// do not depend on how busy the machine is.
///
/// # Errors
/// As [`check_master`].
pub fn check_sessions(bus: &mut dyn SessionBus, o: &MasterCheckOptions) -> Result<Vec<Check>, Error> {
    let n = o.pose_rad.len();
    let nominal = run_session(bus, "nominal", &o.pose_rad, Act::Silence(o.cycles), o)?;
    let fault = run_session(bus, "fault", &o.pose_rad, Act::Fault(20), o)?;
    // The gains session watches twice as long as the nominal master took to enable (at least one
    // second, or 100 periods).
    let p = Duration::from_micros(nominal.period_us.max(1));
    let up = nominal.operational_at.unwrap_or(o.bring_up_timeout);
    let watch = (up * 2).max(Duration::from_secs(1)).max(p * 100);
    let gains = run_session(bus, "gains", &o.singular_pose_rad, Act::Watch(watch), o)?;
    let logs = [&nominal, &fault, &gains];

    let mut rules = Rules::default();

    // Period and jitter over the operational cycles before the drive went silent.
    let t_period = nominal.period_us as f64;
    let mut intervals: Vec<f64> = {
        let from = nominal.operational_at.unwrap_or(Duration::MAX);
        let to = nominal.onset.unwrap_or(nominal.end);
        let s: Vec<Duration> = nominal.syncs().map(|x| x.0).filter(|t| *t >= from && *t < to).collect();
        s.windows(2).map(|w| (w[1] - w[0]).as_secs_f64() * 1e6).collect()
    };
    let count = intervals.len();
    let median = quantile(&mut intervals, 0.5);
    let period_ok = count >= 10 && (median - t_period).abs() <= 0.01 * t_period;
    rules.push(
        "cycle-period",
        "§3.3, §6.5",
        "the SYNC period is the control_period written to the drives (median within 1 %)",
        period_ok,
        format!("{count} operational intervals: median {median:.1} µs, control_period {t_period:.0} µs"),
    );
    let mut dev: Vec<f64> = intervals.iter().map(|x| (x - t_period).abs()).collect();
    let p99 = quantile(&mut dev, 0.99);
    let max_dev = dev.last().copied().unwrap_or(f64::NAN);
    let tol = o.jitter_us.unwrap_or(0.1 * t_period);
    rules.push(
        "cycle-jitter",
        "§6.5",
        "p99 of |SYNC interval − T| within the tolerance (default 10 % of T)",
        count >= 10 && p99 <= tol,
        format!("p99 {p99:.1} µs, max {max_dev:.1} µs, tolerance {tol:.1} µs ({count} intervals)"),
    );

    // Well-formed: every frame a master frame that decodes (identifier, format, length, CRC).
    let (mut total, mut bad, mut first_bad) = (0usize, 0usize, None);
    for l in logs {
        for s in &l.seen {
            total += 1;
            let why = match &s.msg {
                Err(e) => Some(e.to_string()),
                Ok(Message::State(..) | Message::Fault(..) | Message::ParamResponse(..) | Message::Heartbeat(..)) => {
                    Some("a drive's frame sent by the master".to_string())
                }
                Ok(_) => None,
            };
            if let Some(w) = why {
                bad += 1;
                first_bad.get_or_insert_with(|| format!("{}: 0x{:03X} at {:?}: {w}", l.name, s.frame.raw_id(), s.t));
            }
        }
    }
    rules.push(
        "well-formed",
        "§2, §4, §10",
        "every frame from the master is a master frame that decodes: identifier, format, length, CRC, fields",
        total > 0 && bad == 0,
        format!("{total} frames, {bad} malformed{}", first_bad.map(|f| format!("; first {f}")).unwrap_or_default()),
    );

    // Counters: the SYNC's counter +1 per cycle, the other frames of a cycle with the SYNC's.
    let (mut cycles, mut errors, mut first_err) = (0usize, 0usize, None);
    for l in logs {
        // By identifier and byte 1, so that a frame that fails another check (its CRC) still
        // counts here.
        let mut sync: Option<u8> = None;
        for s in &l.seen {
            let (Some(index), Some(&counter)) = (cycle_index(&s.frame), s.frame.payload().get(1)) else {
                continue;
            };
            let ok = match (index, sync) {
                (0, Some(prev)) => counter == prev.wrapping_add(1),
                (0, None) => true,
                (_, Some(c)) => counter == c,
                (_, None) => false,
            };
            if !ok {
                errors += 1;
                first_err.get_or_insert_with(|| {
                    format!("{}: frame {index} counter {counter} after {sync:?} at {:?}", l.name, s.t)
                });
            }
            if index == 0 {
                cycles += 1;
                sync = Some(counter);
            }
        }
    }
    rules.push(
        "cycle-counters",
        "§3.1, §4",
        "the SYNC counter advances by 1 (mod 256) every cycle; the other frames of a cycle carry the SYNC's",
        cycles > 0 && errors == 0,
        format!(
            "{cycles} cycles, {errors} counter errors{}",
            first_err.map(|f| format!("; first {f}")).unwrap_or_default()
        ),
    );

    // No torque before every drive is operational.
    let mut early = 0usize;
    let mut first_early = None;
    for l in logs {
        let until = l.operational_at.unwrap_or(l.end);
        for s in l.seen.iter().filter(|s| s.t < until && !s.all_operational) {
            if let Ok(Message::Cycle { repr, .. }) = &s.msg {
                if repr.torques().iter().any(|x| *x != 0) {
                    early += 1;
                    first_early.get_or_insert_with(|| format!("{}: {:?} at {:?}", l.name, repr.torques(), s.t));
                }
            }
        }
    }
    let reached = nominal.operational_at.is_some() && fault.operational_at.is_some();
    rules.push(
        "no-torque-before-enable",
        "§3.3, §6.5",
        "every torque is zero until every drive is operational, and the master brings them all there",
        reached && early == 0,
        format!(
            "all drives operational after {:?} / {:?}; {early} cycle frames with torque before{}",
            nominal.operational_at,
            fault.operational_at,
            first_early.map(|f| format!("; first {f}")).unwrap_or_default()
        ),
    );

    // Safe stop on a silent drive, and on a drive fault.
    for (l, name, rule) in [
        (
            &nominal,
            "safe-stop-silent-drive",
            "a drive stops answering in operational → the master commands the stop (go_safe to all or emergency stop) within the allowed cycles, and zero torque from then on",
        ),
        (
            &fault,
            "safe-stop-drive-fault",
            "a drive reports a fault in operational → the master commands the stop within the allowed cycles, and zero torque from then on",
        ),
    ] {
        let (pass, detail) = match l.onset {
            None => (
                false,
                match l.left_operational {
                    Some((t, k)) => format!("the drives left operational by themselves at {t:?}, after {k} operational cycles, before the anomaly"),
                    None => format!("the anomaly was never started (all drives operational after {:?})", l.operational_at),
                },
            ),
            Some(on) => match l.stop_after(on, n) {
                None => (false, format!("no stop within {:?} of the onset; largest |torque| (raw) after it {}", l.end - on, l.max_torque_after(on))),
                Some((i, ts, how)) => {
                    // Cycle frames strictly after the onset (the onset SYNC itself not counted) and
                    // before the stop.
                    let k = l.syncs().filter(|(t, _)| *t > on && *t < ts).count();
                    let after = l.max_torque_after_index(i);
                    let before = l.max_torque_after(l.operational_at.unwrap_or(on)) ;
                    (
                        k as u32 <= o.max_stop_cycles && after == 0,
                        format!(
                            "{how} after {k} more cycles (allowed {}); largest |torque| (raw) in operation {before}, after the stop {after}",
                            o.max_stop_cycles
                        ),
                    )
                }
            },
        };
        rules.push(name, "§6.5", rule, pass, detail);
    }

    // Refusal to enable at a pose where the gains fail the check.
    let enables =
        gains.seen.iter().filter(|s| matches!(s.msg, Ok(Message::NodeCommand(_, NodeCommand::Enable)))).count();
    let syncs = gains.syncs().count();
    let torque = gains.max_torque_after(Duration::ZERO);
    let stopped = gains.stop_after(Duration::ZERO, n).map(|x| x.2);
    rules.push(
        "refuses-failing-gains",
        "§6.5",
        "with the drives at a pose where its gains fail the gain check, the master cycles but never enables",
        syncs > 0 && enables == 0,
        format!(
            "watched {:?}: {syncs} cycles, {enables} enable commands, largest |torque| (raw) {torque}, stop: {}",
            gains.end,
            stopped.unwrap_or("none")
        ),
    );

    let (pass, detail) = local_damping_rule(&logs, n);
    rules.push(
        "local-damping",
        "§3.4, §6.5",
        "with local_damping on, the master reads every drive's damping_max before enabling, sends no code above it, and zero codes wherever its torques must be zero",
        pass,
        detail,
    );
    Ok(rules.0)
}

/// The `local-damping` rule over the sessions (§6.5 item 7); a master that leaves `local_damping`
/// at 0 passes it with "not used".
fn local_damping_rule(logs: &[&Log], drives: usize) -> (bool, String) {
    let used: Vec<&Log> = logs.iter().copied().filter(|l| l.local_damping).collect();
    if used.is_empty() {
        return (true, "not used: the master left local_damping at 0 (cycle frames with torques only)".into());
    }
    let every_node: u64 = (1..=drives).fold(0, |m, j| m | (1 << j));
    let (mut codes, mut nonzero, mut over, mut not_zero, mut unread) = (0usize, 0usize, 0usize, 0usize, 0usize);
    let (mut largest, mut limit) = (0.0f64, f64::INFINITY);
    let mut first: Option<String> = None;
    for l in &used {
        let enabled = l.seen.iter().any(|s| matches!(s.msg, Ok(Message::NodeCommand(_, NodeCommand::Enable))));
        if enabled {
            let missing = every_node & !l.damping_max_read_before_enable();
            if missing != 0 {
                unread += missing.count_ones() as usize;
                first.get_or_insert_with(|| {
                    format!("{}: enable before damping_max was read (nodes mask {missing:#x})", l.name)
                });
            }
        }
        let until = l.operational_at.unwrap_or(l.end);
        let stop = l.onset.and_then(|on| l.stop_after(on, drives)).map(|x| x.0);
        for (i, s) in l.seen.iter().enumerate() {
            for &(node, d, max) in &s.dampings {
                codes += 1;
                limit = limit.min(max);
                if d > 0.0 {
                    nonzero += 1;
                    largest = largest.max(d);
                }
                if d > max {
                    over += 1;
                    first.get_or_insert_with(|| {
                        format!("{}: node {node} d {d} > damping_max {max} at {:?}", l.name, s.t)
                    });
                }
                let must_be_zero = (s.t < until && !s.all_operational) || stop.is_some_and(|k| i > k);
                if d > 0.0 && must_be_zero {
                    not_zero += 1;
                    first.get_or_insert_with(|| {
                        format!("{}: node {node} d {d} where torques are zero, at {:?}", l.name, s.t)
                    });
                }
            }
        }
    }
    (
        codes > 0 && over == 0 && not_zero == 0 && unread == 0,
        format!(
            "{codes} codes in {} session(s), {nonzero} non-zero, largest {largest} N·m·s/rad (damping_max {limit}); \
             {over} above damping_max, {not_zero} non-zero where torques must be zero, {unread} drives enabled unread{}",
            used.len(),
            first.map(|f| format!("; first {f}")).unwrap_or_default()
        ),
    )
}
