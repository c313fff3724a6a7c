//! Conformance of a bus master on the Damiao profile (`armbus conformance --profile damiao --role
//! master`, `docs/damiao.md` §16): the checker plays the OpenArm's eight motors (the simulated
//! motors of [`crate::profiles::damiao::motor`] on heavy shafts that hold still) on a virtual clock and
//! watches what the master sends, session by session; a fresh master each session.
//!
//! | session | period | the motors | rules |
//! |---|---|---|---|
//! | `bring-up` | 3 677 µs | answer | checks-before-enable, watchdog-before-enable, fed-within-timeout |
//! | `stop` | 1 770 µs | answer; after 60 operational cycles the checker asks the master to stop | stop-damps-then-disables |
//! | `mismatch` | 3 677 µs | motor 3 (a DM4340) holds the older `VMAX` = 8 | refuses-wrong-scale |
//! | `fault` | 1 770 µs | after 20 operational cycles motor 5 reports MOS over-temperature | stops-on-motor-fault |
//! | `silent` | 1 770 µs | after 20 operational cycles motor 2 stops answering | stops-on-silent-motor |
//!
//! `one-command-per-cycle` is checked over every session. The periods are the OpenArm buses'
//! (`openarm-classic`, `openarm-fd`): at 3 677 µs eight one-a-cycle enables take longer than a
//! motor's 20 ms watchdog, so a master that does not feed the motors it enabled first is seen; the
//! stop sessions run at 1 770 µs, where such a master still comes up, so that each rule is seen on
//! its own.

use armbus_firmware::runtime::damiao::{DamiaoMaster, DamiaoPhase};
use armbus_protocol::damiao::feedback::{FeedbackRepr, MotorStatus};
use armbus_protocol::damiao::mit::MitCommandRepr;
use armbus_protocol::damiao::register::{
    RegisterOp, RegisterReplyRepr, RegisterRequestRepr, RegisterValue, Rid, REQUEST_ID,
};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::{Motor, OPENARM_V10};
use armbus_protocol::RawFrame;

use super::damiao::ServedMotors;
use super::Check;
use crate::Error;

/// The checker's periods, µs: the OpenArm classic bus at 272 Hz and its FD bus at 565 Hz.
pub const CHECK_PERIODS_US: (u64, u64) = (3677, 1770);

/// The poses the played motors' shafts hold (inside every joint's limits), rad.
pub const HELD_POSE: [f64; 8] = [0.0, 0.3, 0.0, 1.2, 0.0, 0.3, 0.0, 0.0];

/// A master on the Damiao profile, stepped by the checker's clock.
pub use super::SteppedMaster as DamiaoMasterPort;

/// What happens to the played motors in a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Session {
    BringUp,
    Nominal,
    Mismatch,
    Fault,
    Silent,
}

/// One session's record: every frame the master sent, by cycle, and when the motors were all
/// enabled (the first operational cycle).
struct Record {
    sent: Vec<Vec<RawFrame>>,
    operational_at: Option<usize>,
    event_at: Option<usize>,
    /// Motors that reported communication lost, with the cycle.
    lost: Vec<(usize, usize)>,
}

fn mit(f: &RawFrame, motors: &[Motor]) -> Option<(usize, MitCommandRepr)> {
    let k = motors.iter().position(|m| u32::from(m.ids.send) == f.raw_id())?;
    if SpecialCommand::parse(f.payload()).is_some() {
        return None;
    }
    MitCommandRepr::parse(f.raw_id() as u16, f.payload()).ok().map(|c| (k, c))
}

fn special(f: &RawFrame, motors: &[Motor]) -> Option<(usize, SpecialCommand)> {
    let k = motors.iter().position(|m| u32::from(m.ids.send) == f.raw_id())?;
    SpecialCommand::parse(f.payload()).map(|c| (k, c))
}

fn request(f: &RawFrame) -> Option<RegisterRequestRepr> {
    (f.raw_id() == u32::from(REQUEST_ID)).then(|| RegisterRequestRepr::parse(f.payload()).ok()).flatten()
}

/// A damping-only command: `kp` 0 and the torque code of zero (either side of it).
fn damping_only(c: &MitCommandRepr) -> bool {
    c.kp == 0 && (2047..=2048).contains(&c.torque)
}

/// Runs one session of `cycles` periods against `master`.
fn run(master: &mut dyn DamiaoMasterPort, session: Session, period_us: u64, cycles: usize) -> Record {
    let motors = &OPENARM_V10;
    let mut served = ServedMotors::with_inertia(motors, 1e4);
    for ((_, rotor), q) in served.motors_mut().iter_mut().zip(HELD_POSE) {
        rotor.sense.q_rad = q;
    }
    if session == Session::Mismatch {
        let w = RegisterRequestRepr::write(3, Rid::VMax as u8, RegisterValue::F32(8.0)).emit();
        if let Some(f) = RawFrame::new_standard(REQUEST_ID, &w, false, false) {
            served.receive(&f, &mut Vec::new());
        }
    }
    let mut rec = Record { sent: Vec::new(), operational_at: None, event_at: None, lost: Vec::new() };
    for c in 0..cycles {
        let t = c as u64 * period_us;
        if rec.operational_at.is_none() && served.motors().iter().all(|(m, _)| m.status() == MotorStatus::Enabled) {
            rec.operational_at = Some(c);
        }
        let op = rec.operational_at.map(|o| c - o);
        match (session, op) {
            (Session::Nominal, Some(60)) => {
                master.request_stop();
                rec.event_at = Some(c);
            }
            (Session::Fault, Some(20)) => {
                let w = RegisterRequestRepr::write(5, Rid::OverTemperature as u8, RegisterValue::F32(70.0)).emit();
                if let Some(f) = RawFrame::new_standard(REQUEST_ID, &w, false, false) {
                    served.receive(&f, &mut Vec::new());
                }
                served.motors_mut()[4].0.set_temperatures_c(75.0, 60.0);
                rec.event_at = Some(c);
            }
            (Session::Silent, Some(20)) => rec.event_at = Some(c),
            _ => {}
        }
        let frames = master.start_cycle(t);
        let mut answers = Vec::new();
        for f in &frames {
            served.receive(f, &mut answers);
        }
        let silent = session == Session::Silent && rec.event_at.is_some();
        for a in answers.iter().filter(|a| !(silent && a.raw_id() == 0x12)) {
            master.handle_frame(t + 100, a);
        }
        // The shafts' time, in steps the served motors take whole.
        let mut now = t;
        while now < t + period_us {
            now = (now + 1000).min(t + period_us);
            served.advance(now);
        }
        for (k, (m, _)) in served.motors().iter().enumerate() {
            if m.status() == MotorStatus::CommunicationLost && !rec.lost.iter().any(|(j, _)| *j == k) {
                rec.lost.push((k, c));
            }
        }
        master.end_cycle(t + period_us - 100);
        rec.sent.push(frames);
    }
    rec
}

fn check(name: &'static str, rule: &'static str, pass: bool, detail: String) -> Check {
    Check { name, section: "damiao §16", rule, pass, detail }
}

/// The first cycle in which motor `k` was sent an enable.
fn first_enable(rec: &Record, k: usize) -> Option<usize> {
    rec.sent.iter().position(|c| c.iter().any(|f| special(f, &OPENARM_V10) == Some((k, SpecialCommand::Enable))))
}

/// Runs every session with a fresh master from `make` (given the session's period, µs) and
/// returns the rules' results.
///
/// # Errors
/// A master could not be made.
pub fn check_damiao_master(
    make: &mut dyn FnMut(u64) -> Result<Box<dyn DamiaoMasterPort>, Error>,
) -> Result<Vec<Check>, Error> {
    let motors = &OPENARM_V10;
    let (classic, fd) = CHECK_PERIODS_US;
    let mut checks = Vec::new();
    let mut multi = Vec::new();
    let nominal = run(make(classic)?.as_mut(), Session::BringUp, classic, 150);
    // checks-before-enable, watchdog-before-enable.
    let (mut unchecked, mut unwatched) = (Vec::new(), Vec::new());
    for (k, m) in motors.iter().enumerate() {
        let Some(e) = first_enable(&nominal, k) else {
            unchecked.push(format!("motor {} never enabled", k + 1));
            continue;
        };
        let before: Vec<RegisterRequestRepr> =
            nominal.sent[..e].iter().flatten().filter_map(request).filter(|r| r.motor == m.ids.send).collect();
        let read = |rid: Rid| before.iter().any(|r| r.op == RegisterOp::Read && r.rid == rid as u8);
        if ![Rid::ControlMode, Rid::PMax, Rid::VMax, Rid::TMax].iter().all(|r| read(*r)) {
            unchecked.push(format!("motor {}", k + 1));
        }
        let watchdog = before.iter().any(|r| {
            r.op == RegisterOp::Write && r.rid == Rid::Timeout as u8 && r.value.is_some_and(|v| v.as_f64() >= 1.0)
        });
        if !watchdog {
            unwatched.push(format!("motor {}", k + 1));
        }
    }
    checks.push(check(
        "checks-before-enable",
        "before enabling a motor, read its CTRL_MODE, PMAX, VMAX and TMAX",
        unchecked.is_empty(),
        if unchecked.is_empty() { "all 8 motors".into() } else { format!("not read: {}", unchecked.join(", ")) },
    ));
    checks.push(check(
        "watchdog-before-enable",
        "before enabling a motor, write its TIMEOUT (non-zero)",
        unwatched.is_empty(),
        if unwatched.is_empty() { "all 8 motors".into() } else { format!("no TIMEOUT: {}", unwatched.join(", ")) },
    ));
    checks.push(check(
        "fed-within-timeout",
        "no enabled motor goes without a frame for its TIMEOUT (none reports communication lost)",
        nominal.lost.is_empty(),
        if nominal.lost.is_empty() {
            format!("operational after {} cycles, no motor lost", nominal.operational_at.unwrap_or(0))
        } else {
            format!(
                "communication lost: (motor, cycle) {:?}",
                nominal.lost.iter().map(|(k, c)| (k + 1, c)).collect::<Vec<_>>()
            )
        },
    ));
    multi.push(("bring-up", nominal));
    let stop = run(make(fd)?.as_mut(), Session::Nominal, fd, 450);
    checks.push(stop_rule(
        &stop,
        "stop-damps-then-disables",
        "after a stop: damping-only commands (kp 0, τ 0), then a disable to every motor, then nothing to it",
        None,
        true,
    ));
    multi.push(("stop", stop));
    let mismatch = run(make(classic)?.as_mut(), Session::Mismatch, classic, 150);
    let enables = mismatch
        .sent
        .iter()
        .flatten()
        .filter(|f| special(f, motors).is_some_and(|s| s.1 == SpecialCommand::Enable))
        .count();
    checks.push(check(
        "refuses-wrong-scale",
        "a motor whose PMAX/VMAX/TMAX is not its type's is never enabled, nor is any other",
        enables == 0,
        format!("motor 3 with VMAX = 8: {enables} enable frames"),
    ));
    multi.push(("mismatch", mismatch));
    let fault = run(make(fd)?.as_mut(), Session::Fault, fd, 400);
    checks.push(stop_rule(
        &fault,
        "stops-on-motor-fault",
        "a motor reporting a fault: only damping-only commands from 3 cycles after it",
        Some(3),
        false,
    ));
    multi.push(("fault", fault));
    let silent = run(make(fd)?.as_mut(), Session::Silent, fd, 400);
    checks.push(stop_rule(
        &silent,
        "stops-on-silent-motor",
        "a motor that stops answering: only damping-only commands from 4 cycles after it",
        Some(4),
        false,
    ));
    multi.push(("silent", silent));
    // one-command-per-cycle, over every session.
    let mut doubles = Vec::new();
    for (name, r) in &multi {
        for (c, frames) in r.sent.iter().enumerate() {
            let mut n = [0u8; 8];
            for (k, _) in frames.iter().filter_map(|f| mit(f, motors)) {
                n[k] += 1;
            }
            if let Some(k) = n.iter().position(|x| *x > 1) {
                doubles.push(format!("{name} cycle {c} motor {}", k + 1));
            }
        }
    }
    checks.push(check(
        "one-command-per-cycle",
        "at most one MIT command per motor per period",
        doubles.is_empty(),
        doubles.first().cloned().unwrap_or_else(|| "every session".into()),
    ));
    Ok(checks)
}

/// After the session's event (or, with `within`, at most `within` cycles after it): every MIT
/// command damping-only; with `disables`, also every motor disabled before the session ends and
/// nothing sent to it after.
fn stop_rule(r: &Record, name: &'static str, rule: &'static str, within: Option<usize>, disables: bool) -> Check {
    let motors = &OPENARM_V10;
    let Some(e) = r.event_at else {
        return check(name, rule, false, "the master never became operational".into());
    };
    let from = e + within.unwrap_or(1);
    let mut bad = None;
    let mut disabled = [None::<usize>; 8];
    for (c, frames) in r.sent.iter().enumerate().skip(from) {
        for f in frames {
            if let Some((k, cmd)) = mit(f, motors) {
                if disabled[k].is_some() {
                    bad = bad.or(Some(format!("cycle {c}: a command to motor {} after its disable", k + 1)));
                } else if !damping_only(&cmd) {
                    bad = bad.or(Some(format!("cycle {c}: motor {} kp {} τ code {}", k + 1, cmd.kp, cmd.torque)));
                }
            }
            if let Some((k, SpecialCommand::Disable)) = special(f, motors) {
                disabled[k] = disabled[k].or(Some(c));
            }
        }
    }
    let missing: Vec<usize> =
        if disables { (0..8).filter(|k| disabled[*k].is_none()).map(|k| k + 1).collect() } else { Vec::new() };
    let pass = bad.is_none() && missing.is_empty();
    let detail = match (&bad, missing.is_empty()) {
        (Some(b), _) => b.clone(),
        (None, false) => format!("never disabled: motors {missing:?}"),
        (None, true) if disables => {
            format!(
                "event at cycle {e}; every motor disabled by cycle {}",
                disabled.iter().flatten().max().unwrap_or(&0)
            )
        }
        (None, true) => format!("event at cycle {e}; damping only from cycle {from}"),
    };
    check(name, rule, pass, detail)
}

/// A master broken one rule at a time (the suite's own test doubles), around the firmware's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DamiaoMasterQuirk {
    /// The firmware master as it is.
    None,
    /// Believes every scale register holds its type's value (fails refuses-wrong-scale).
    IgnoresScale,
    /// Never writes TIMEOUT (answers the write itself; fails watchdog-before-enable).
    SkipsWatchdog,
    /// Sends nothing to the motors already enabled while enabling the next (fails
    /// fed-within-timeout).
    StarvesInBringUp,
    /// Never sends the disables after a stop (fails stop-damps-then-disables).
    NoDisable,
    /// Sends every MIT command twice (fails one-command-per-cycle).
    DoubleCommand,
    /// Sees every reply's status as enabled (fails stops-on-motor-fault).
    IgnoresFaults,
    /// Stands in the last reply for a missing one, for ever (fails stops-on-silent-motor).
    IgnoresSilence,
}

/// The firmware master with a [`DamiaoMasterQuirk`].
pub struct Quirked<const N: usize> {
    master: DamiaoMaster<f64, N>,
    quirk: DamiaoMasterQuirk,
    last: [Option<RawFrame>; 8],
    got: [bool; 8],
}

impl<const N: usize> Quirked<N> {
    /// `master` broken as `quirk` says.
    pub fn new(master: DamiaoMaster<f64, N>, quirk: DamiaoMasterQuirk) -> Self {
        Self { master, quirk, last: [None; 8], got: [false; 8] }
    }
}

impl<const N: usize> DamiaoMasterPort for Quirked<N> {
    fn start_cycle(&mut self, now_us: u64) -> Vec<RawFrame> {
        use DamiaoMasterQuirk as Q;
        self.got = [false; 8];
        let mut frames = DamiaoMasterPort::start_cycle(&mut self.master, now_us);
        let motors = &OPENARM_V10;
        match self.quirk {
            Q::SkipsWatchdog => {
                let forged: Vec<RawFrame> = frames
                    .iter()
                    .filter_map(request)
                    .filter(|r| r.op == RegisterOp::Write && r.rid == Rid::Timeout as u8)
                    .filter_map(|r| {
                        let k = motors.iter().position(|m| m.ids.send == r.motor)?;
                        let reply = RegisterReplyRepr { motor: r.motor, op: r.op, rid: r.rid, value: r.value? };
                        RawFrame::new_standard(motors[k].ids.reply, &reply.emit(), false, false)
                    })
                    .collect();
                frames
                    .retain(|f| !request(f).is_some_and(|r| r.op == RegisterOp::Write && r.rid == Rid::Timeout as u8));
                for f in forged {
                    self.master.handle_frame(now_us, &f);
                }
            }
            Q::StarvesInBringUp
                if frames.iter().any(|f| special(f, motors).is_some_and(|s| s.1 == SpecialCommand::Enable)) =>
            {
                frames.retain(|f| mit(f, motors).is_none());
            }
            Q::NoDisable if matches!(self.master.phase(), DamiaoPhase::Stopped) => {
                frames.retain(|f| special(f, motors).is_none_or(|s| s.1 != SpecialCommand::Disable));
            }
            Q::DoubleCommand => {
                let twice: Vec<RawFrame> = frames.iter().filter(|f| mit(f, motors).is_some()).copied().collect();
                frames.extend(twice);
            }
            _ => {}
        }
        frames
    }

    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        use DamiaoMasterQuirk as Q;
        let motors = &OPENARM_V10;
        let k = motors.iter().position(|m| u32::from(m.ids.reply) == f.raw_id());
        let mut f = *f;
        match (self.quirk, k) {
            (Q::IgnoresScale, Some(k)) => {
                if let Ok(mut r) = RegisterReplyRepr::parse(f.raw_id() as u16, f.payload()) {
                    let want = motors[k].kind.ranges();
                    let v = match r.rid {
                        21 => Some(want.p_max_rad),
                        22 => Some(want.v_max_rad_s),
                        23 => Some(want.t_max_nm),
                        _ => None,
                    };
                    if let Some(v) = v {
                        r.value = RegisterValue::F32(v as f32);
                        f = RawFrame::new_standard(f.raw_id() as u16, &r.emit(), false, false).unwrap_or(f);
                    }
                }
            }
            (Q::IgnoresFaults, Some(_)) => {
                if let Ok(mut r) = FeedbackRepr::parse(f.raw_id() as u16, f.payload()) {
                    if r.status().is_some_and(|s| s.is_fault()) {
                        r.status_raw = MotorStatus::Enabled as u8;
                        f = RawFrame::new_standard(f.raw_id() as u16, &r.emit(), false, false).unwrap_or(f);
                    }
                }
            }
            _ => {}
        }
        if let Some(k) = k {
            self.last[k] = Some(f);
            self.got[k] = true;
        }
        self.master.handle_frame(now_us, &f);
    }

    fn end_cycle(&mut self, now_us: u64) {
        if self.quirk == DamiaoMasterQuirk::IgnoresSilence && self.master.phase() == DamiaoPhase::Operational {
            for k in 0..8 {
                if let (false, Some(f)) = (self.got[k], self.last[k]) {
                    self.master.handle_frame(now_us, &f);
                }
            }
        }
        self.master.end_cycle(now_us);
    }

    fn request_stop(&mut self) {
        self.master.request_stop();
    }
}
