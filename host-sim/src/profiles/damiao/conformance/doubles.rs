//! The Damiao profile's broken masters (the suite's own test doubles): the firmware's Damiao master
//! broken one rule at a time ([`DamiaoMasterQuirk`], [`Quirked`]); each must fail exactly its rule
//! of [`super::check_damiao_master`].

use armbus_firmware::runtime::damiao::{DamiaoMaster, DamiaoPhase};
use armbus_protocol::damiao::feedback::{FeedbackRepr, MotorStatus};
use armbus_protocol::damiao::register::{RegisterOp, RegisterReplyRepr, RegisterValue, Rid};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::OPENARM_V10;
use armbus_protocol::RawFrame;

use super::master::{mit, request, special};
use super::DamiaoMasterPort;
use crate::conformance::Double;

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

impl Double for DamiaoMasterQuirk {
    const BROKEN_ONES: &'static [Self] = &[
        DamiaoMasterQuirk::IgnoresScale,
        DamiaoMasterQuirk::SkipsWatchdog,
        DamiaoMasterQuirk::StarvesInBringUp,
        DamiaoMasterQuirk::NoDisable,
        DamiaoMasterQuirk::DoubleCommand,
        DamiaoMasterQuirk::IgnoresFaults,
        DamiaoMasterQuirk::IgnoresSilence,
    ];

    fn must_fail(self) -> &'static str {
        match self {
            DamiaoMasterQuirk::None => "",
            DamiaoMasterQuirk::IgnoresScale => "refuses-wrong-scale",
            DamiaoMasterQuirk::SkipsWatchdog => "watchdog-before-enable",
            DamiaoMasterQuirk::StarvesInBringUp => "fed-within-timeout",
            DamiaoMasterQuirk::NoDisable => "stop-damps-then-disables",
            DamiaoMasterQuirk::DoubleCommand => "one-command-per-cycle",
            DamiaoMasterQuirk::IgnoresFaults => "stops-on-motor-fault",
            DamiaoMasterQuirk::IgnoresSilence => "stops-on-silent-motor",
        }
    }
}

/// The firmware master with a [`DamiaoMasterQuirk`].
pub struct Quirked<const N: usize> {
    master: DamiaoMaster<f64, N>,
    quirk: DamiaoMasterQuirk,
    last: [Option<RawFrame>; 8],
    got: [bool; 8],
}

impl<const N: usize> Quirked<N> {
    /// `master` broken as `quirk` says, with the stop policy the checker's rules are written for
    /// (§16: the safe stop, SS1, for every class, whatever the arm's default).
    pub fn new(mut master: DamiaoMaster<f64, N>, quirk: DamiaoMasterQuirk) -> Self {
        master.set_stop_policy(armbus_firmware::runtime::StopPolicy::default());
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
