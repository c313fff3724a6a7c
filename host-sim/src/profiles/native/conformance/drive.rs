//! Protocol conformance of a joint drive (`armbus conformance --bus IFACE --role drive --node N`):
//! the checker plays the master on a [`Transport`] and reports, per rule, pass or fail with the
//! section of `docs/protocol.md` it checks.
//!
//! The simulated drive that serves a bus (`--serve`), and the broken drives with which the suite is
//! itself tested, are in [`super::doubles`].

use std::time::Duration;

use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::params::{ParamId, ParamStatus, ParamValue};
use armbus_protocol::wire::acyclic::{EmergencyStopRepr, StopReason};
use armbus_protocol::wire::cycle::CycleRepr;
use armbus_protocol::wire::param::{ParamOp, ParamRequestRepr};
use armbus_protocol::{BusKind, Layout, Message, NodeId, RawFrame, Target};

use crate::bus::transport::Transport;
use crate::conformance::{probe, Check, Rules, MAX_DEADLINE_US};
use crate::Error;

/// The control period the checker configures, µs.
pub const CHECK_PERIOD_US: u32 = 10_000;

// The longest reply deadline the checker accepts ([`MAX_DEADLINE_US`]) is two periods, so that a
// cycle frame every deadline still feeds the drive's watchdog (3 periods) with a period to spare.
const _: () = assert!(MAX_DEADLINE_US == 2 * CHECK_PERIOD_US as u64);

/// The watchdog the checker configures, periods.
const WATCHDOG_CYCLES: u32 = 3;

/// The torque scale the checker writes (`torque_lsb_exp`), so that the raw torques it sends mean
/// what it says whatever the drive's joint.
const CHECK_TORQUE_LSB_EXP: i32 = -8;
/// The torque limit the checker writes before anything that carries a torque, N·m: harmless if a
/// broken drive applies it, and still visible in its measured torque (LSB 1/16 N·m).
pub const CHECK_TORQUE_LIMIT_NM: f32 = 0.5;
/// The largest torque the checker ever commands, N·m (half the limit it sets): raw 64 at the
/// checker's torque scale of 2⁻⁸ N·m.
pub const CHECK_TORQUE_NM: f32 = 0.25;
/// [`CHECK_TORQUE_NM`] as the raw command at [`CHECK_TORQUE_LSB_EXP`] (exact: a power of two).
const CHECK_TORQUE_RAW: i16 = (CHECK_TORQUE_NM * (1u32 << -CHECK_TORQUE_LSB_EXP) as f32) as i16;

/// The stiffness of the safe state's hold the checker writes (`safe_stiffness`), N·m/rad.
const CHECK_STIFFNESS: f32 = 2.0;
/// The standstill window the checker writes (`standstill_window`), rad: wide, so that a joint
/// free to turn under the hold's feedforward (0.25 N·m against 2 N·m/rad) stays inside it.
const CHECK_STANDSTILL_WINDOW: f32 = 0.5;

/// The damping scale the checker writes (`damping_lsb_exp`): 8 N·m·s/rad a code on classic frames.
const CHECK_DAMPING_LSB_EXP: i32 = -1;
/// The `damping_max` the checker writes, N·m·s/rad: code 1 is within it, code 2 above.
const CHECK_DAMPING_MAX: f32 = 8.0;

/// What the drive checker will send, said before it starts (`armbus conformance --role drive`
/// prints it): for whoever points it at a real drive.
pub fn plan(node: NodeId) -> String {
    format!(
        "The drive checker, as master of node {n} (classic frames, 10 ms period):\n\
         - writes control_period 10 ms, watchdog_cycles 3, torque_lsb_exp {CHECK_TORQUE_LSB_EXP}, \
         torque_limit {CHECK_TORQUE_LIMIT_NM} N·m, and reads each back; nothing carrying a torque is sent \
         unless the torque limit read back is {CHECK_TORQUE_LIMIT_NM} N·m;\n\
         - enables the drive (operational) and sends cycle frames with zero torque, and five malformed \
         frames that a conforming drive rejects, each carrying {CHECK_TORQUE_NM} N·m (raw {CHECK_TORQUE_RAW}), \
         half the limit it set: a drive that applies one turns its joint with at most {CHECK_TORQUE_NM} N·m;\n\
         - stops cycling to let the watchdog fire, sends go_safe, an emergency stop and reset_fault;\n\
         - writes safe_stiffness {CHECK_STIFFNESS} N·m/rad and standstill_window {CHECK_STANDSTILL_WINDOW} rad, \
         enables the drive, sends five cycle frames of {CHECK_TORQUE_NM} N·m and stops cycling: the watchdog \
         fires and the drive's safe state holds with that torque as its feedforward (at most the limit it set); \
         reset_fault, and both parameters back to 0;\n\
         - switches drive-local damping on (damping_max {CHECK_DAMPING_MAX} N·m·s/rad), sends cycle frames with \
         zero torque and a damping of 8 N·m·s/rad (passive: it only resists motion, inside the torque limit), one \
         with 16 N·m·s/rad that a conforming drive refuses, and switches it off again; \
         it ends with the drive in pre-operational.\n",
        n = node.get()
    )
}

/// The checker: the master's side of one drive.
struct Tester<'a, T: Transport> {
    bus: &'a mut T,
    node: NodeId,
    layout: Layout,
    counter: u8,
    /// How long the drive may take to answer a cycle frame (`--deadline-us`).
    deadline: Duration,
    /// When the last cycle frame went out (the transport's clock).
    last_cycle_sent: Duration,
    /// Keep the drive's watchdog fed while waiting for something else (in operational).
    feed: bool,
    /// This drive's damping code in the cycle frames, when the layout has them (§3.4).
    damping_code: u8,
}

impl<T: Transport> Tester<'_, T> {
    fn send(&mut self, m: &Message) -> Result<(), Error> {
        let f = m.to_raw(&self.layout)?;
        Ok(self.bus.send(&f)?)
    }

    /// Frames from the drive within `wait`.
    fn collect(&mut self, wait: Duration) -> Result<Vec<(Duration, Message)>, Error> {
        self.collect_until(wait, |_| false)
    }

    /// Frames from the drive within `wait`, or until one satisfies `done`.
    fn collect_until(
        &mut self,
        wait: Duration,
        done: impl Fn(&Message) -> bool,
    ) -> Result<Vec<(Duration, Message)>, Error> {
        let layout = self.layout;
        let mut v = Vec::new();
        probe::wait(self.bus, wait, |at, _, f| {
            let m = Message::from_fd_frame(&layout, &f).ok()?;
            let stop = done(&m);
            v.push((at, m));
            stop.then_some(())
        })?;
        Ok(v)
    }

    fn command(&mut self, c: NodeCommand) -> Result<(), Error> {
        self.send(&Message::NodeCommand(Target::Node(self.node), c))
    }

    /// A parameter request and its response. Waits up to a second (an emulated machine stalls for
    /// tens of ms) after draining what is waiting, so that a late answer to an earlier request is
    /// not taken for this one's. While it waits in operational, a cycle frame goes out every
    /// period, so that a drive taking the 10 ms §5.4 allows does not trip its own watchdog.
    fn param(&mut self, op: ParamOp, id: ParamId, value: u32) -> Result<Option<(ParamStatus, u32)>, Error> {
        while self.bus.recv(Duration::ZERO)?.is_some() {}
        self.send(&Message::ParamRequest(self.node, ParamRequestRepr { op, index: id as u8, value }))?;
        let t0 = self.bus.now();
        let period = Duration::from_micros(u64::from(CHECK_PERIOD_US));
        while self.bus.now().saturating_sub(t0) < Duration::from_secs(1) {
            if self.feed && self.bus.now().saturating_sub(self.last_cycle_sent) >= period {
                self.send_cycle(0)?;
            }
            let wait = if self.feed { Duration::from_millis(1) } else { Duration::from_millis(10) };
            if let Some(f) = self.bus.recv(wait)? {
                if let Ok(Message::ParamResponse(n, r)) = Message::from_fd_frame(&self.layout, &f) {
                    if n == self.node && r.index == id as u8 && r.op == op {
                        return Ok(Some((r.status, r.value)));
                    }
                }
            }
        }
        Ok(None)
    }

    /// One cycle: the SYNC (and the other classic frames) with `torque_raw` for this drive;
    /// returns the replies within `wait`.
    fn cycle(&mut self, torque_raw: i16, wait: Duration) -> Result<Vec<(Duration, Message)>, Error> {
        self.send_cycle(torque_raw)?;
        // This cycle's reply: the cycle counter it answers, recovered from its CRC (§4); a late
        // reply to an earlier cycle is not taken for it.
        let (node, c) = (self.node, self.counter);
        self.collect_until(wait, |m| matches!(m, Message::State(n, s) if *n == node && s.counter == c))
    }

    /// Sends the next cycle's frames, with `torque_raw` for this drive.
    fn send_cycle(&mut self, torque_raw: i16) -> Result<(), Error> {
        self.counter = self.counter.wrapping_add(1);
        let (k_drive, slot) = self.layout.cycle_slot(self.node);
        let own = self.node.index();
        for k in 0..self.layout.cycle_frames() {
            let mut t = [0i16; 3];
            if k == k_drive {
                t[slot] = torque_raw;
            }
            let n = self.layout.torques_in_frame(k);
            let mut repr = CycleRepr::new(self.counter, &t[..n])?;
            let joints = self.layout.frame_damping_joints(k);
            if !joints.is_empty() {
                let codes: Vec<u8> = joints.map(|j| if j == own { self.damping_code } else { 0 }).collect();
                repr = repr.with_damping(&codes, self.layout.damping_bits())?;
            }
            if k == k_drive {
                // The watchdog is timed from here: before the frame that feeds it goes out, so the
                // time to send it and the cycle's other frames (and any stall of this process
                // after the send) cannot make a conforming drive's watchdog look early.
                self.last_cycle_sent = self.bus.now();
            }
            self.send(&Message::Cycle { index: k as u8, repr })?;
        }
        Ok(())
    }

    /// The drive's state and measured torque (raw) from its reply: up to three cycles, each
    /// waiting for the reply deadline (at most two periods, inside the watchdog), so one lost
    /// reply does not hide the state.
    fn observe(&mut self) -> Result<Option<(NodeState, i16)>, Error> {
        let node = self.node;
        for _ in 0..3 {
            let v = self.cycle(0, self.deadline)?;
            let c = self.counter;
            let seen = v.iter().find_map(|(_, m)| match m {
                Message::State(n, s) if *n == node && s.counter == c => Some((s.state, s.torque_raw)),
                _ => None,
            });
            if seen.is_some() {
                return Ok(seen);
            }
        }
        Ok(None)
    }
}

/// The safe state's position hold (§6.3), from pre-operational back to it: `safe_stiffness` and
/// `standstill_window` written and read back; operational with [`CHECK_TORQUE_NM`] for five
/// cycles (only if the small torque limit took); the checker stops cycling, the watchdog fires,
/// and the checker cycles again to watch the safe state. Each of its replies must show the hold's
/// torque `τ_ff + k (q_e − q) − d q̇` within the torque limit, from the reply's own position and
/// speed, `q_e` the last operational reply's position and `d` the default `safe_damping` (1): on a
/// joint that does not turn that is the feedforward itself, which a drive that only damps (today's
/// safe state, the stiffness ignored) does not give. Tolerance: one LSB of the measured torque
/// (1/16 N·m) plus the stiffness over the motion between that reply and the latch.
fn safe_hold<T: Transport>(
    t: &mut Tester<'_, T>,
    rules: &mut Rules,
    torque_safe: bool,
    period: Duration,
) -> Result<(), Error> {
    let node = t.node;
    let (k_bits, w_bits) =
        (ParamValue::F32(CHECK_STIFFNESS).to_bits(), ParamValue::F32(CHECK_STANDSTILL_WINDOW).to_bits());
    let wk = t.param(ParamOp::Write, ParamId::SafeStiffness, k_bits)?;
    let rk = t.param(ParamOp::Read, ParamId::SafeStiffness, 0)?;
    let ww = t.param(ParamOp::Write, ParamId::StandstillWindow, w_bits)?;
    let rw = t.param(ParamOp::Read, ParamId::StandstillWindow, 0)?;
    let ok = |x: Option<(ParamStatus, u32)>, bits: u32| x.is_some_and(|x| x.0 == ParamStatus::Ok && x.1 == bits);
    let configured = ok(wk, k_bits) && ok(rk, k_bits) && ok(ww, w_bits) && ok(rw, w_bits);
    let mut detail = format!("safe_stiffness {wk:?} → {rk:?}, standstill_window {ww:?} → {rw:?}");
    let mut pass = false;
    if configured && torque_safe {
        let own = |v: &[(Duration, Message)], c: u8| {
            v.iter().find_map(|(_, m)| match m {
                Message::State(n, s) if *n == node && s.counter == c => Some(*s),
                _ => None,
            })
        };
        t.command(NodeCommand::Enable)?;
        let _ = t.observe()?;
        let mut last = None;
        for _ in 0..5 {
            let v = t.cycle(CHECK_TORQUE_RAW, period)?;
            last = own(&v, t.counter).or(last);
        }
        // No cycle frame: the watchdog fires (§6.3).
        let p = Duration::from_micros(u64::from(CHECK_PERIOD_US));
        let fired = t
            .collect_until(
                p * (WATCHDOG_CYCLES + 2) + t.deadline,
                |m| matches!(m, Message::Fault(n, f) if *n == node && f.code == FaultCode::Watchdog),
            )?
            .iter()
            .any(|(_, m)| matches!(m, Message::Fault(n, f) if *n == node && f.code == FaultCode::Watchdog));
        if !fired {
            // The watchdog rule reports that; the hold is judged after a go_safe instead (§6.3:
            // the same latch on any entry into safe state).
            t.command(NodeCommand::GoSafe)?;
        }
        let mut held = Vec::new();
        for _ in 0..10 {
            let v = t.cycle(0, period)?;
            if let Some(s) = own(&v, t.counter) {
                held.push(s);
            }
        }
        let (k, d, lim, lsb) = (f64::from(CHECK_STIFFNESS), 1.0, f64::from(CHECK_TORQUE_LIMIT_NM), 1.0 / 16.0);
        let ff = f64::from(CHECK_TORQUE_NM);
        let q_e = last.map(|s| s.position_rad::<f64>());
        // How far the joint moved from that reply to the latch, at most: its speed then over the
        // watchdog's time and one more period.
        let drift = last.map_or(0.0, |s| s.velocity_rad_s::<f64>().abs() * (p * (WATCHDOG_CYCLES + 1)).as_secs_f64());
        let errors: Vec<f64> = held
            .iter()
            .map(|s| {
                let (q, qd) = (s.position_rad::<f64>(), s.velocity_rad_s::<f64>());
                let want = (ff + k * (q_e.unwrap_or(q) - q) - d * qd).clamp(-lim, lim);
                (f64::from(s.torque_raw) * lsb - want).abs()
            })
            .collect();
        let worst = errors.iter().fold(0.0f64, |a, e| a.max(*e));
        let in_safe = held.iter().all(|s| s.state == NodeState::SafeState);
        pass = q_e.is_some() && held.len() >= 5 && in_safe && worst <= lsb + k * drift + 1e-9;
        detail = format!(
            "{detail}; watchdog fired: {fired} (else go_safe sent); {} replies in safe state after it (all safe state: {in_safe}), measured torque              against τ_ff + k (q_e − q) − d q̇: worst error {worst:.4} N·m (allowed {:.4}); torques (raw) {:?}",
            held.len(),
            lsb + k * drift,
            held.iter().map(|s| s.torque_raw).collect::<Vec<_>>()
        );
        t.command(NodeCommand::ResetFault)?;
        let _ = t.observe()?;
    } else if !torque_safe {
        detail = format!("{detail}; not run with a torque (the torque limit did not take)");
    }
    let zero = ParamValue::F32(0.0).to_bits();
    let back = [
        t.param(ParamOp::Write, ParamId::SafeStiffness, zero)?,
        t.param(ParamOp::Write, ParamId::StandstillWindow, zero)?,
    ];
    rules.push(
        "safe-hold",
        "§6.3, §7",
        "safe_stiffness and standstill_window written and read back; after the watchdog the safe state holds: its torque is the last command's (0.25 N·m) plus the stiffness and damping terms, τ_ff + k (q_e − q) − d q̇, not damping alone",
        pass && back.iter().all(|x| x.is_some_and(|x| x.0 == ParamStatus::Ok)),
        format!("{detail}; both back to 0: {back:?}"),
    );
    Ok(())
}

/// Runs the drive rules against node `node` on `bus` (classic frames, `control_period` set to
/// [`CHECK_PERIOD_US`], other parameters at their defaults), with `deadline` for a state reply
/// and every other answer of the drive's. Every wait follows the transport's clock
/// ([`Transport::now`]): the wall clock on SocketCAN, a virtual one in process.
///
/// # Errors
/// A deadline of 0 or above [`MAX_DEADLINE_US`]; a transport failure, as text.
pub fn check_drive<T: Transport>(bus: &mut T, node: NodeId, deadline: Duration) -> Result<Vec<Check>, Error> {
    if deadline.is_zero() || deadline > Duration::from_micros(MAX_DEADLINE_US) {
        return Err(Error::invalid(
            "--deadline-us",
            format!("must be 1..={MAX_DEADLINE_US} µs (two of the checker's periods, inside the drive's watchdog)"),
        ));
    }
    let mut t = Tester {
        bus,
        node,
        layout: Layout::r2(BusKind::Classic),
        counter: 0,
        deadline,
        last_cycle_sent: Duration::ZERO,
        feed: false,
        damping_code: 0,
    };
    let mut rules = Rules::default();
    // How long a cycle waits for its reply (the deadline, or a millisecond if shorter).
    let period = deadline.max(Duration::from_millis(1));

    // Boot heartbeat after a reset.
    t.command(NodeCommand::ResetNode)?;
    let seen = t.collect(Duration::from_millis(150))?;
    let boot =
        seen.iter().find(|(_, m)| matches!(m, Message::Heartbeat(n, h) if *n == node && h.state == NodeState::Boot));
    rules.push(
        "boot-heartbeat",
        "§5.5, §6.2",
        "after reset_node: a heartbeat in boot, within 100 ms",
        boot.is_some_and(|(t, _)| *t <= Duration::from_millis(100)),
        format!("boot heartbeat after {:?}", boot.map(|b| b.0)),
    );

    // Parameters: a write read back; a refused write refused. The control period is set to 10 ms
    // (watchdog 3 periods = 30 ms) so that a slow checker does not trip the watchdog between
    // frames; the watchdog rule then checks that timing.
    let w0 = t.param(ParamOp::Write, ParamId::ControlPeriodUs, ParamValue::U32(CHECK_PERIOD_US).to_bits())?;
    let w = t.param(ParamOp::Write, ParamId::WatchdogCycles, ParamValue::U32(WATCHDOG_CYCLES).to_bits())?;
    let r = t.param(ParamOp::Read, ParamId::WatchdogCycles, 0)?;
    let refused = t.param(ParamOp::Write, ParamId::NodeIdParam, 9)?;
    let ok = w0.is_some_and(|x| x.0 == ParamStatus::Ok)
        && w.is_some_and(|x| x.0 == ParamStatus::Ok)
        && r.is_some_and(|x| x.0 == ParamStatus::Ok && x.1 == 3)
        && refused.is_some_and(|x| x.0 != ParamStatus::Ok);
    // Before anything that carries a torque: a torque scale and a small limit, read back.
    let we = t.param(ParamOp::Write, ParamId::TorqueLsbExp, ParamValue::I32(CHECK_TORQUE_LSB_EXP).to_bits())?;
    let re = t.param(ParamOp::Read, ParamId::TorqueLsbExp, 0)?;
    let wl = t.param(ParamOp::Write, ParamId::TorqueLimit, ParamValue::F32(CHECK_TORQUE_LIMIT_NM).to_bits())?;
    let rl = t.param(ParamOp::Read, ParamId::TorqueLimit, 0)?;
    let exp_bits = ParamValue::I32(CHECK_TORQUE_LSB_EXP).to_bits();
    let limit_bits = ParamValue::F32(CHECK_TORQUE_LIMIT_NM).to_bits();
    let torque_safe = we.is_some_and(|x| x.0 == ParamStatus::Ok)
        && re.is_some_and(|x| x.0 == ParamStatus::Ok && x.1 == exp_bits)
        && wl.is_some_and(|x| x.0 == ParamStatus::Ok)
        && rl.is_some_and(|x| x.0 == ParamStatus::Ok && x.1 == limit_bits);
    rules.push(
        "parameters",
        "§5.4, §7",
        "a write is answered and reads back; a write to a read-only parameter is refused",
        ok && torque_safe,
        format!(
            "write {w:?}, read {r:?}, write node_id {refused:?}; torque_lsb_exp {we:?} → {re:?}, torque_limit {wl:?} → {:?}",
            rl.map(|x| (x.0, f32::from_bits(x.1)))
        ),
    );

    // A reply to every SYNC within the deadline (pre-operational).
    let mut late = 0;
    let mut missing = 0;
    let mut worst = Duration::ZERO;
    for _ in 0..100 {
        let v = t.cycle(0, period)?;
        let c = t.counter;
        match v.iter().find(|(_, m)| matches!(m, Message::State(n, s) if *n == node && s.counter == c)) {
            Some((d, _)) => {
                worst = worst.max(*d);
                late += usize::from(*d > deadline);
            }
            None => missing += 1,
        }
    }
    rules.push(
        "reply-every-sync",
        "§3.3",
        "a state reply to every cycle frame, before the deadline",
        missing == 0 && late == 0,
        format!("100 SYNCs: {missing} unanswered, {late} late, slowest {worst:?} (deadline {deadline:?})"),
    );

    // Transitions: enable, disable, go_safe, refuse enable in safe state, reset_fault.
    let mut seq = Vec::new();
    for (c, want) in [
        (NodeCommand::Enable, NodeState::Operational),
        (NodeCommand::Disable, NodeState::PreOperational),
        (NodeCommand::GoSafe, NodeState::SafeState),
        (NodeCommand::Enable, NodeState::SafeState),
        (NodeCommand::ResetFault, NodeState::PreOperational),
    ] {
        t.command(c)?;
        let got = t.observe()?.map(|x| x.0);
        seq.push((c, want, got));
    }
    rules.push(
        "state-transitions",
        "§6.2",
        "enable → operational, disable → pre-operational, go_safe → safe state, enable refused there, reset_fault → pre-operational",
        seq.iter().all(|(_, w, g)| Some(*w) == *g),
        format!("{:?}", seq.iter().map(|(c, w, g)| format!("{c:?}: want {w:?} got {g:?}")).collect::<Vec<_>>()),
    );

    // Malformed frames never acted on (§4, §10): in operational, five bad frames, each carrying a
    // torque for this drive where it can (half the small limit set above), each followed by valid cycles: the torque never
    // applied, the drive still operational, and each counted (`malformed_count` for all,
    // `e2e_error_count` for the cyclic ones).
    t.command(NodeCommand::Enable)?;
    let _ = t.observe()?;
    t.feed = true;
    let m0 = t.param(ParamOp::Read, ParamId::MalformedCount, 0)?.map(|x| x.1);
    let e0 = t.param(ParamOp::Read, ParamId::E2eErrorCount, 0)?.map(|x| x.1);
    let (k_drive, slot) = t.layout.cycle_slot(node);
    let n = t.layout.torques_in_frame(k_drive);
    let mut torques = [0i16; 3];
    // Only once the small limit took (above): half of it.
    torques[slot] = if torque_safe { CHECK_TORQUE_RAW } else { 0 };
    let mut seen_after = Vec::new();
    for case in ["bad CRC", "wrong length", "repeated counter", "stale counter", "unknown identifier"] {
        // The bad frame's counter: the next cycle's, the last one sent, or three behind it.
        let c = match case {
            "repeated counter" => t.counter,
            "stale counter" => t.counter.wrapping_sub(3),
            _ => t.counter.wrapping_add(1),
        };
        let repr = CycleRepr::new(c, &torques[..n])?;
        let good = Message::Cycle { index: k_drive as u8, repr }.to_raw(&t.layout)?;
        let id = good.raw_id() as u16;
        let mut data = [0u8; 8];
        let len = good.payload().len();
        data[..len].copy_from_slice(good.payload());
        let bad = match case {
            "bad CRC" => {
                data[0] ^= 0x5A;
                RawFrame::new_standard(id, &data[..len], false, false)
            }
            "wrong length" => {
                // Two bytes short, with a CRC that is right for what is there: only the length is wrong.
                armbus_protocol::e2e::fill(id, &mut data[..len - 2]);
                RawFrame::new_standard(id, &data[..len - 2], false, false)
            }
            "repeated counter" | "stale counter" => Some(good),
            // Function code 12 is not in §2.
            _ => RawFrame::new_standard(0x600 + u16::from(node.get()), &data[..8], false, false),
        }
        .ok_or_else(|| Error::run("cannot build the frame"))?;
        if matches!(case, "bad CRC" | "wrong length") {
            t.counter = c;
            if k_drive != 0 {
                // Its SYNC first (valid, zero torque for the others).
                let sync = CycleRepr::new(c, &[0; 3][..t.layout.torques_in_frame(0)])?;
                t.send(&Message::Cycle { index: 0, repr: sync })?;
            }
        }
        // A stale counter (behind the last) is rejected without re-synchronising (§4): the next
        // cycle in sequence is taken as usual.
        t.bus.send(&bad)?;
        // The next valid cycles at once (frames are taken in order; no pause for the watchdog).
        seen_after.push((case, t.observe()?));
    }
    let m1 = t.param(ParamOp::Read, ParamId::MalformedCount, 0)?.map(|x| x.1);
    let e1 = t.param(ParamOp::Read, ParamId::E2eErrorCount, 0)?.map(|x| x.1);
    let grew = |a: Option<u32>, b: Option<u32>, by: u32| matches!((a, b), (Some(a), Some(b)) if b >= a + by);
    let untouched = torque_safe && seen_after.iter().all(|(_, s)| *s == Some((NodeState::Operational, 0)));
    rules.push(
        "malformed-rejected",
        "§4, §10",
        "bad CRC, wrong length, repeated and stale counter, unknown identifier: each counted and its torque never applied (the drive stays operational)",
        grew(m0, m1, 5) && grew(e0, e1, 4) && untouched,
        format!(
            "{}malformed_count {m0:?} → {m1:?}, e2e_error_count {e0:?} → {e1:?}; state and measured torque (raw) after each: {}",
            if torque_safe { "" } else { "not run with a torque (the torque limit did not take); " },
            seen_after.iter().map(|(c, s)| format!("{c}: {s:?}")).collect::<Vec<_>>().join(", ")
        ),
    );

    // Watchdog: stop cycling in operational; safe state with fault watchdog within watchdog_cycles + 1.
    // Its clock runs from the last cycle frame sent (from just before the frame carrying this
    // drive's torque went out; not from the reply to it, which may come up to the deadline later);
    // the fault frame may take the deadline to arrive.
    t.feed = false;
    let was = t.observe()?.map(|x| x.0);
    let p = Duration::from_micros(u64::from(CHECK_PERIOD_US));
    let (earliest, latest) = (p * WATCHDOG_CYCLES, p * (WATCHDOG_CYCLES + 1) + deadline);
    let since_sent = t.bus.now().saturating_sub(t.last_cycle_sent);
    let v = t.collect((latest + p).saturating_sub(since_sent))?;
    let wd = v
        .iter()
        .find(|(_, m)| matches!(m, Message::Fault(n, f) if *n == node && f.code == FaultCode::Watchdog))
        .map(|(at, _)| *at + since_sent);
    rules.push(
        "watchdog",
        "§6.3",
        "no cycle frame for watchdog_cycles (3) periods in operational → fault `watchdog` within one more period (the time from the last cycle frame sent; the fault frame may take the reply deadline)",
        wd.is_some_and(|at| at >= earliest && at <= latest),
        format!("in {was:?}, then no cycle frame: watchdog fault {wd:?} after the last cycle frame (allowed {earliest:?} ..= {latest:?})"),
    );

    // Emergency stop: from operational to safe state.
    t.command(NodeCommand::ResetFault)?;
    let _ = t.observe()?;
    t.command(NodeCommand::Enable)?;
    let _ = t.observe()?;
    t.send(&Message::EmergencyStop(EmergencyStopRepr { reason: StopReason::Operator, source: 0 }))?;
    let st = t.observe()?.map(|x| x.0);
    rules.push(
        "emergency-stop",
        "§5.1, §6.2",
        "an emergency stop puts an operational drive in safe state",
        st == Some(NodeState::SafeState),
        format!("state after the stop: {st:?}"),
    );
    t.command(NodeCommand::ResetFault)?;
    let _ = t.observe()?;
    // Pre-operational whatever the stop did (a drive that ignored it is still operational).
    t.command(NodeCommand::Disable)?;
    let _ = t.observe()?;

    safe_hold(&mut t, &mut rules, torque_safe, period)?;

    // Drive-local damping (§3.4), in pre-operational: switched on with a small damping_max, then
    // in operational a code within it is taken and one above it refused (counted, the drive stays
    // operational); switched off again. The checker cannot see the damping applied (a joint at
    // rest turns no torque out of it); it sees that the frames with codes are taken and the limit
    // is kept.
    let on = ParamValue::U32(1).to_bits();
    let wd_on = t.param(ParamOp::Write, ParamId::LocalDamping, on)?;
    let we = t.param(ParamOp::Write, ParamId::DampingLsbExp, ParamValue::I32(CHECK_DAMPING_LSB_EXP).to_bits())?;
    let max_bits = ParamValue::F32(CHECK_DAMPING_MAX).to_bits();
    let wm = t.param(ParamOp::Write, ParamId::DampingMax, max_bits)?;
    let rm = t.param(ParamOp::Read, ParamId::DampingMax, 0)?;
    let configured = [wd_on, we, wm].iter().all(|x| x.is_some_and(|x| x.0 == ParamStatus::Ok))
        && rm.is_some_and(|x| x.0 == ParamStatus::Ok && x.1 == max_bits);
    let mut detail = format!("local_damping {wd_on:?}, damping_lsb_exp {we:?}, damping_max {wm:?} → {rm:?}");
    let mut pass = false;
    if configured {
        let exps = [CHECK_DAMPING_LSB_EXP as i8; 7];
        t.layout = Layout::r2(BusKind::Classic).with_local_damping(&exps)?;
        // Code 1 (8 N·m·s/rad on classic, within damping_max); then one cycle with code 2 (16).
        t.damping_code = 1;
        t.command(NodeCommand::Enable)?;
        let first = t.observe()?.map(|x| x.0);
        t.feed = true;
        let m0 = t.param(ParamOp::Read, ParamId::MalformedCount, 0)?.map(|x| x.1);
        let within = t.observe()?.map(|x| x.0);
        let m1 = t.param(ParamOp::Read, ParamId::MalformedCount, 0)?.map(|x| x.1);
        t.damping_code = 2;
        let _ = t.cycle(0, period)?;
        t.damping_code = 1;
        let after = t.observe()?.map(|x| x.0);
        let m2 = t.param(ParamOp::Read, ParamId::MalformedCount, 0)?.map(|x| x.1);
        t.feed = false;
        let op = Some(NodeState::Operational);
        pass = first == op && within == op && after == op && m1 == m0 && grew(m1, m2, 1);
        detail = format!(
            "{detail}; operational with code 1: {within:?} (malformed_count {m0:?} → {m1:?}); code 2 above damping_max: malformed_count → {m2:?}, then {after:?}"
        );
        t.command(NodeCommand::Disable)?;
        let _ = t.observe()?;
        t.damping_code = 0;
    }
    let off = t.param(ParamOp::Write, ParamId::LocalDamping, ParamValue::U32(0).to_bits())?;
    rules.push(
        "local-damping",
        "§3.4, §7",
        "local_damping switched on with damping_max read back; cycle frames with damping codes taken in operational, a code above damping_max refused and counted (the drive stays operational); switched off again",
        pass && off.is_some_and(|x| x.0 == ParamStatus::Ok),
        format!("{detail}; local_damping off {off:?}"),
    );
    Ok(rules.0)
}
