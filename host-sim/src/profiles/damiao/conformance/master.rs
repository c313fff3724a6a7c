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

use armbus_protocol::damiao::feedback::MotorStatus;
use armbus_protocol::damiao::mit::MitCommandRepr;
use armbus_protocol::damiao::register::{RegisterOp, RegisterRequestRepr, RegisterValue, Rid, REQUEST_ID};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::{Motor, OPENARM_V10};
use armbus_protocol::RawFrame;

use super::served::ServedMotors;
use crate::conformance::played::{self, commanded_twice, StopCommand, StopWords};
use crate::conformance::{play, Check, Script, SteppedMaster};
use crate::Error;

/// The checker's periods, µs: the OpenArm classic bus at 272 Hz and its FD bus at 565 Hz.
pub const CHECK_PERIODS_US: (u64, u64) = (3677, 1770);

/// The poses the played motors' shafts hold (inside every joint's limits), rad.
pub const HELD_POSE: [f64; 8] = [0.0, 0.3, 0.0, 1.2, 0.0, 0.3, 0.0, 0.0];

/// A master on the Damiao profile, stepped by the checker's clock.
pub use crate::conformance::SteppedMaster as DamiaoMasterPort;

/// What happens to the played motors in a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Session {
    BringUp,
    Nominal,
    Mismatch,
    Fault,
    Silent,
}

/// What a session keeps besides the frames: motors that reported communication lost, with the
/// cycle.
type Record = crate::conformance::Record<Vec<(usize, usize)>>;

pub(super) fn mit(f: &RawFrame, motors: &[Motor]) -> Option<(usize, MitCommandRepr)> {
    let k = motors.iter().position(|m| u32::from(m.ids.send) == f.raw_id())?;
    if SpecialCommand::parse(f.payload()).is_some() {
        return None;
    }
    MitCommandRepr::parse(f.raw_id() as u16, f.payload()).ok().map(|c| (k, c))
}

pub(super) fn special(f: &RawFrame, motors: &[Motor]) -> Option<(usize, SpecialCommand)> {
    let k = motors.iter().position(|m| u32::from(m.ids.send) == f.raw_id())?;
    SpecialCommand::parse(f.payload()).map(|c| (k, c))
}

pub(super) fn request(f: &RawFrame) -> Option<RegisterRequestRepr> {
    (f.raw_id() == u32::from(REQUEST_ID)).then(|| RegisterRequestRepr::parse(f.payload()).ok()).flatten()
}

/// A damping-only command: `kp` 0 and the torque code of zero (either side of it).
fn damping_only(c: &MitCommandRepr) -> bool {
    c.kp == 0 && (2047..=2048).contains(&c.torque)
}

/// The played motors of one session, on heavy shafts that hold still at [`HELD_POSE`].
struct Played {
    served: ServedMotors,
    session: Session,
    lost: Vec<(usize, usize)>,
}

impl Played {
    fn new(session: Session) -> Self {
        let mut served = ServedMotors::with_inertia(&OPENARM_V10, 1e4);
        for ((_, rotor), q) in served.motors_mut().iter_mut().zip(HELD_POSE) {
            rotor.sense.q_rad = q;
        }
        if session == Session::Mismatch {
            let w = RegisterRequestRepr::write(3, Rid::VMax as u8, RegisterValue::F32(8.0)).emit();
            if let Some(f) = RawFrame::new_standard(REQUEST_ID, &w, false, false) {
                served.receive(&f, &mut Vec::new());
            }
        }
        Self { served, session, lost: Vec::new() }
    }
}

impl Script for Played {
    const QUIET_US: u64 = 0;

    fn operational(&self) -> bool {
        self.served.motors().iter().all(|(m, _)| m.status() == MotorStatus::Enabled)
    }

    fn event(&mut self, op: usize, master: &mut dyn SteppedMaster) -> bool {
        match (self.session, op) {
            (Session::Nominal, 60) => {
                master.request_stop();
                true
            }
            (Session::Fault, 20) => {
                let w = RegisterRequestRepr::write(5, Rid::OverTemperature as u8, RegisterValue::F32(70.0)).emit();
                if let Some(f) = RawFrame::new_standard(REQUEST_ID, &w, false, false) {
                    self.served.receive(&f, &mut Vec::new());
                }
                self.served.motors_mut()[4].0.set_temperatures_c(75.0, 60.0);
                true
            }
            (Session::Silent, 20) => true,
            _ => false,
        }
    }

    fn advance(&mut self, now_us: u64, _out: &mut Vec<RawFrame>) {
        // The shafts' time, in steps the served motors take whole.
        self.served.advance(now_us);
    }

    fn receive(&mut self, f: &RawFrame, out: &mut Vec<RawFrame>) {
        self.served.receive(f, out);
    }

    fn muted(&self, f: &RawFrame) -> bool {
        self.session == Session::Silent && f.raw_id() == 0x12
    }

    fn period_over(&mut self, c: usize) {
        for (k, (m, _)) in self.served.motors().iter().enumerate() {
            if m.status() == MotorStatus::CommunicationLost && !self.lost.iter().any(|(j, _)| *j == k) {
                self.lost.push((k, c));
            }
        }
    }
}

/// Runs one session of `cycles` periods against `master`.
fn run(master: &mut dyn SteppedMaster, session: Session, period_us: u64, cycles: usize) -> Record {
    let mut played = Played::new(session);
    play(master, &mut played, period_us, cycles).with(played.lost)
}

fn check(name: &'static str, rule: &'static str, pass: bool, detail: String) -> Check {
    Check::new(name, "damiao §16", rule, pass, detail)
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
        nominal.more.is_empty(),
        if nominal.more.is_empty() {
            format!("operational after {} cycles, no motor lost", nominal.operational_at.unwrap_or(0))
        } else {
            format!(
                "communication lost: (motor, cycle) {:?}",
                nominal.more.iter().map(|(k, c)| (k + 1, c)).collect::<Vec<_>>()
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
            if let Some(k) = commanded_twice(frames, motors.len(), |f| mit(f, motors).map(|m| m.0)) {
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
    let read = |f: &RawFrame| {
        if let Some((k, cmd)) = mit(f, &OPENARM_V10) {
            return Some(StopCommand {
                drive: k,
                wrong: (!damping_only(&cmd)).then(|| format!("motor {} kp {} τ code {}", k + 1, cmd.kp, cmd.torque)),
                after_disable: Some(format!("a command to motor {} after its disable", k + 1)),
                disables: false,
            });
        }
        match special(f, &OPENARM_V10) {
            Some((k, SpecialCommand::Disable)) => {
                Some(StopCommand { drive: k, wrong: None, after_disable: None, disables: true })
            }
            _ => None,
        }
    };
    let words = StopWords { drive: "motor", event: "event", stopping: "damping only" };
    let (pass, detail) = played::stop_rule(r, OPENARM_V10.len(), read, within, disables, words);
    check(name, rule, pass, detail)
}
