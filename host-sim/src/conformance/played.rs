//! The checker playing a profile's drives against a master stepped by its own clock, whatever the
//! profile: a session is a [`Script`] (the played drives and what happens to them) and [`play`]
//! runs it period by period against a [`SteppedMaster`], recording every frame the master sent
//! ([`Record`]). Virtual time only: the verdicts do not depend on how busy the machine is.
//!
//! One period, at `t = cycle · T`: the drives' frames since the last period (heartbeats, EMCY) to
//! the master; the master's frames of the period ([`SteppedMaster::start_cycle`]) to the drives and
//! their answers back at `t + 100 µs`; the drives' time to `T − quiet` in steps of 1 ms, what they
//! send by themselves to the master as it comes; the master's deadline at `t + T − 100 µs`.

use armbus_protocol::RawFrame;

use super::SteppedMaster;

/// The played drives of one session and what the checker does to them.
pub trait Script {
    /// The time before the period's end in which the drives' time stands still, µs.
    const QUIET_US: u64;

    /// Every played drive is operational.
    fn operational(&self) -> bool;

    /// `op` periods after every drive was first operational: the session's event, if it is due
    /// (a fault, a silent drive, the operator's stop through `master`); whether it happened.
    fn event(&mut self, op: usize, master: &mut dyn SteppedMaster) -> bool;

    /// The drives' time to `now_us`; what they send by themselves to `out`.
    fn advance(&mut self, now_us: u64, out: &mut Vec<RawFrame>);

    /// A frame of the master's to the drives; their answers to `out`.
    fn receive(&mut self, f: &RawFrame, out: &mut Vec<RawFrame>);

    /// After the event: whether a drive's frame `f` is lost on its way to the master.
    fn muted(&self, f: &RawFrame) -> bool;

    /// The end of period `cycle`, before the master's deadline.
    fn period_over(&mut self, _cycle: usize) {}
}

/// One session's record: every frame the master sent, by period, when every drive was first
/// operational and when the session's event happened (periods), and what the profile keeps of the
/// session besides (`more`).
#[derive(Debug, Clone)]
pub struct Record<X = ()> {
    /// The master's frames of each period.
    pub sent: Vec<Vec<RawFrame>>,
    /// The first period in which every drive was operational.
    pub operational_at: Option<usize>,
    /// The period of the session's event.
    pub event_at: Option<usize>,
    /// The profile's own record of the session.
    pub more: X,
}

impl Record {
    /// The record with the profile's own `more`.
    pub fn with<X>(self, more: X) -> Record<X> {
        Record { sent: self.sent, operational_at: self.operational_at, event_at: self.event_at, more }
    }
}

impl<X> Record<X> {
    /// The frames the master sent, in order, with their period.
    pub fn frames(&self) -> impl Iterator<Item = (usize, &RawFrame)> {
        self.sent.iter().enumerate().flat_map(|(c, fs)| fs.iter().map(move |f| (c, f)))
    }
}

/// Plays `script` against `master` for `cycles` periods of `period_us`.
pub fn play<S: Script>(master: &mut dyn SteppedMaster, script: &mut S, period_us: u64, cycles: usize) -> Record {
    let mut rec = Record { sent: Vec::new(), operational_at: None, event_at: None, more: () };
    let mut pending: Vec<RawFrame> = Vec::new();
    let end_us = |t: u64| t + period_us - S::QUIET_US;
    for c in 0..cycles {
        let t = c as u64 * period_us;
        if rec.operational_at.is_none() && script.operational() {
            rec.operational_at = Some(c);
        }
        if let Some(op) = rec.operational_at.map(|o| c - o) {
            if script.event(op, master) {
                rec.event_at = Some(c);
            }
        }
        // The drives' time-driven frames since the last period's end (heartbeats, EMCY, boot-up).
        script.advance(t, &mut pending);
        deliver(master, script, rec.event_at.is_some(), t, &mut pending);
        let frames = master.start_cycle(t);
        let mut answers = Vec::new();
        for f in &frames {
            script.receive(f, &mut answers);
        }
        deliver(master, script, rec.event_at.is_some(), t + 100, &mut answers);
        let mut now = t;
        while now < end_us(t) {
            now = (now + 1000).min(end_us(t));
            script.advance(now, &mut pending);
            deliver(master, script, rec.event_at.is_some(), now, &mut pending);
        }
        script.period_over(c);
        master.end_cycle(t + period_us - 100);
        rec.sent.push(frames);
    }
    rec
}

/// The drives' frames `from` to the master at `now_us`, but those lost after the event.
fn deliver<S: Script>(
    master: &mut dyn SteppedMaster,
    script: &S,
    after_event: bool,
    now_us: u64,
    from: &mut Vec<RawFrame>,
) {
    for f in std::mem::take(from).iter().filter(|f| !(after_event && script.muted(f))) {
        master.handle_frame(now_us, f);
    }
}

/// One of the master's frames to a played drive, as the stop rules read it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StopCommand {
    /// The drive it is to (0-based, joint order).
    pub drive: usize,
    /// What is wrong with it after the stop (`None`: it stops, or holds stopped).
    pub wrong: Option<String>,
    /// What is wrong with it once its drive is disabled (`None`: allowed then).
    pub after_disable: Option<String>,
    /// It disables its drive.
    pub disables: bool,
}

/// How a profile's stop rules name things in their detail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StopWords {
    /// A played drive ("motor", "drive").
    pub drive: &'static str,
    /// The session's event, when every drive must be disabled after it ("event", "stop").
    pub event: &'static str,
    /// What the master's commands are once they stop ("damping only", "stopping").
    pub stopping: &'static str,
}

/// A stop rule over session `r` of `drives` played drives: from the session's event (or `within`
/// periods after it) every command stops (`read` says what each frame is to the drives); with
/// `disables`, also every drive disabled before the session ends and nothing but what a disabled
/// drive may take after its disable. Whether it passed, and what was seen.
pub fn stop_rule<X>(
    r: &Record<X>,
    drives: usize,
    read: impl Fn(&RawFrame) -> Option<StopCommand>,
    within: Option<usize>,
    disables: bool,
    words: StopWords,
) -> (bool, String) {
    let Some(e) = r.event_at else {
        return (false, "the master never became operational".into());
    };
    let from = e + within.unwrap_or(1);
    let mut bad = None;
    let mut disabled = vec![None::<usize>; drives];
    for (c, frames) in r.sent.iter().enumerate().skip(from) {
        for cmd in frames.iter().filter_map(&read) {
            let off = disabled.get(cmd.drive).copied().flatten().is_some();
            match (off, cmd.after_disable, cmd.wrong) {
                (true, Some(why), _) | (_, _, Some(why)) => bad = bad.or(Some(format!("cycle {c}: {why}"))),
                _ => {}
            }
            if cmd.disables {
                if let Some(d) = disabled.get_mut(cmd.drive) {
                    *d = d.or(Some(c));
                }
            }
        }
    }
    let missing: Vec<usize> =
        if disables { (0..drives).filter(|k| disabled[*k].is_none()).map(|k| k + 1).collect() } else { Vec::new() };
    let pass = bad.is_none() && missing.is_empty();
    let detail = match (bad, missing.is_empty()) {
        (Some(b), _) => b,
        (None, false) => format!("never disabled: {}s {missing:?}", words.drive),
        (None, true) if disables => format!(
            "{} at cycle {e}; every {} disabled by cycle {}",
            words.event,
            words.drive,
            disabled.iter().flatten().max().copied().unwrap_or(0)
        ),
        (None, true) => format!("event at cycle {e}; {} from cycle {from}", words.stopping),
    };
    (pass, detail)
}

/// The first drive (0-based) sent more than one command in `frames`, one period's frames;
/// `drive_of` says which drive a frame commands, if any.
pub fn commanded_twice(
    frames: &[RawFrame],
    drives: usize,
    drive_of: impl Fn(&RawFrame) -> Option<usize>,
) -> Option<usize> {
    let mut n = vec![0u8; drives];
    for k in frames.iter().filter_map(drive_of) {
        if let Some(x) = n.get_mut(k) {
            *x += 1;
        }
    }
    n.iter().position(|x| *x > 1)
}
