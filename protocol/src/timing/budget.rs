//! The bus budget of a layout at a control rate: what `armbus budget` prints.
//!
//! The traffic model (`docs/protocol.md` §8):
//!
//! * Every control period `T` the master queues all cycle frames at once (release jitter
//!   `master_jitter`). Each drive queues its state frame at most `drive_latency` after cycle frame 0
//!   has arrived, so a state frame's release jitter, measured from the start of the cycle, is
//!   `R(cycle frame 0) + drive_latency`.
//! * All cycle and state frames must have arrived `compute` before the end of the period, so that
//!   the master can run the control law and queue the next cycle: deadline `D = T − compute`.
//! * Each drive sends a heartbeat every `heartbeat` ms (classic, 2 bytes). Parameter, node-command
//!   and fault frames are sporadic, classic, at most 8 bytes and below the state frames in priority:
//!   they block (one 8-byte classic frame) but never interfere.
//! * An emergency stop ends the cyclic exchange, so it is not counted as interference on the cyclic
//!   frames; its own response time is reported (blocking plus its own transmission).
//!
//! Loads count the cyclic frames and the heartbeats. "Worst case" uses [`worst_case_bits`];
//! "typical" is the mean of the exact length of 64 frames whose bytes after the CRC are
//! pseudo-random (xorshift32, seed `0x2545_F491`) and whose CRC is real.

use super::bits::{exact_bits, worst_case_bits, FrameBits, FrameFormat};
use super::rta::{response_time, Stream};
use super::BitRates;
use crate::e2e;
use crate::id::{FrameId, NodeId, MAX_NODES};
use crate::layout::{BusKind, Layout};
use crate::Error;

/// Inputs of the budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BudgetConfig {
    /// Classic or FD (with or without bit-rate switch).
    pub kind: BusKind,
    /// Joints on the bus, 1..=31.
    pub joints: usize,
    /// Bit rates.
    pub rates: BitRates,
    /// Control rate, Hz.
    pub rate_hz: u32,
    /// Time the master keeps at the end of each period for the control law, µs.
    pub compute_us: u32,
    /// Largest delay from receiving cycle frame 0 to queueing the state frame, µs.
    pub drive_latency_us: u32,
    /// Release jitter of the master's cycle frames, µs.
    pub master_jitter_us: u32,
    /// Heartbeat period, ms.
    pub heartbeat_ms: u32,
    /// The cycle frames carry damping codes (drive-local damping, `docs/protocol.md` §3.4).
    pub local_damping: bool,
    /// The drives' protocol: armbus' own, or Damiao MIT (`docs/damiao.md` §8: one command and
    /// one reply per motor, `joints` motors; no SYNC, no heartbeats).
    pub profile: Profile,
}

/// Which protocol the budget's traffic follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Profile {
    /// armbus' joint bus (`docs/protocol.md`).
    #[default]
    Armbus,
    /// Damiao motors in MIT mode on ids `1..=n`, replies on `0x11..` (the OpenArm assignment).
    Damiao,
    /// CiA 402 drives on CANopen, nodes `1..=n` (`docs/cia402.md` §8): SYNC, one RPDO and two
    /// TPDOs per drive, heartbeats; classic CAN only.
    Cia402,
}

impl BudgetConfig {
    /// Defaults for a bus kind: 7 joints, 1 Mbit/s nominal, 5 Mbit/s data, 1 kHz, 100 µs compute,
    /// 50 µs drive latency, 10 µs master jitter, 100 ms heartbeat.
    pub const fn new(kind: BusKind) -> Self {
        Self {
            kind,
            joints: 7,
            rates: BitRates { nominal_bps: 1_000_000, data_bps: 5_000_000 },
            rate_hz: 1000,
            compute_us: 100,
            drive_latency_us: 50,
            master_jitter_us: 10,
            local_damping: false,
            heartbeat_ms: 100,
            profile: Profile::Armbus,
        }
    }
}

/// What a reported frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Role {
    /// The emergency stop.
    EmergencyStop,
    /// Cycle frame `k`.
    Cycle(u8),
    /// A drive's state frame.
    State(NodeId),
    /// A drive's heartbeat.
    Heartbeat(NodeId),
    /// The largest sporadic lower-priority frame (parameter request), counted as blocking.
    Sporadic,
    /// Damiao: the MIT command to motor `k` (1-based).
    MitCommand(u8),
    /// Damiao: motor `k`'s state reply (released when its command has arrived).
    MitReply(u8),
    /// CANopen: the SYNC, with its counter byte.
    Sync,
    /// CANopen: RPDO1 of node `k` (controlword + target torque; with the damping path controlword
    /// + target velocity + torque offset).
    Rpdo(u8),
    /// CANopen: TPDO `p` (1, 2) of node `k`, released by the SYNC: `(k, p)`.
    Tpdo(u8, u8),
}

/// One frame of the budget.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameReport {
    /// What it is.
    pub role: Role,
    /// Identifier.
    pub id: u16,
    /// Payload bytes.
    pub payload_len: u8,
    /// Format.
    pub format: FrameFormat,
    /// Mean exact bits at the nominal rate (see the module doc).
    pub typical_nominal_bits: f64,
    /// Mean exact bits at the data rate.
    pub typical_data_bits: f64,
    /// Worst-case bits.
    pub worst: FrameBits,
    /// Typical duration, µs.
    pub typical_us: f64,
    /// Worst-case duration, µs.
    pub worst_us: f64,
    /// Period or minimum inter-arrival time, µs.
    pub period_us: f64,
    /// Release jitter, µs.
    pub jitter_us: f64,
    /// Deadline from the start of the cycle, µs, where one applies.
    pub deadline_us: Option<f64>,
    /// Worst-case response time from the start of the cycle, µs (`None`: unbounded).
    pub response_us: Option<f64>,
}

impl FrameReport {
    /// `true` if the frame has no deadline or meets it.
    pub fn meets_deadline(&self) -> bool {
        match (self.deadline_us, self.response_us) {
            (None, _) => true,
            (Some(d), Some(r)) => r <= d,
            (Some(_), None) => false,
        }
    }

    /// `true` for cycle and state frames (and the Damiao commands and replies).
    pub fn is_cyclic(&self) -> bool {
        self.role.is_cyclic()
    }
}

impl Role {
    /// `true` for the frames of every cycle (commands, states, SYNC, PDOs).
    pub const fn is_cyclic(&self) -> bool {
        matches!(
            self,
            Self::Cycle(_)
                | Self::State(_)
                | Self::MitCommand(_)
                | Self::MitReply(_)
                | Self::Sync
                | Self::Rpdo(_)
                | Self::Tpdo(..)
        )
    }

    /// `true` for the frames the master releases at the start of a cycle (its jitter applies).
    const fn released_by_master(&self) -> bool {
        matches!(self, Self::Cycle(_) | Self::MitCommand(_) | Self::Sync | Self::Rpdo(_))
    }
}

/// Most frames a budget reports (e-stop, 11 cycle frames, 31 state frames, 31 heartbeats, 1 sporadic).
pub const MAX_REPORT: usize = 1 + 11 + 2 * MAX_NODES + 1;

/// The budget.
#[derive(Debug, Clone, PartialEq)]
pub struct Budget {
    /// Inputs.
    pub config: BudgetConfig,
    frames: [Option<FrameReport>; MAX_REPORT],
    /// Control period, µs.
    pub period_us: f64,
    /// Bus time of one cycle's cycle and state frames, typical, µs.
    pub cycle_typical_us: f64,
    /// Bus time of one cycle's cycle and state frames, worst case, µs.
    pub cycle_worst_us: f64,
    /// Fraction of the bus used, typical (cyclic frames and heartbeats).
    pub typical_load: f64,
    /// Fraction of the bus used, worst case (cyclic frames and heartbeats).
    pub worst_case_load: f64,
    /// Every frame with a deadline meets it.
    pub deadlines_met: bool,
    /// Worst-case load below 1 and every deadline met.
    pub feasible: bool,
}

impl Budget {
    /// The reported frames, in priority order.
    pub fn frames(&self) -> impl Iterator<Item = &FrameReport> {
        self.frames.iter().flatten()
    }
}

struct XorShift(u32);

impl XorShift {
    fn next(&mut self) -> u8 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 17;
        self.0 ^= self.0 << 5;
        (self.0 >> 11) as u8
    }
}

/// One frame stream of the model: role, identifier, payload length, format, period (ns).
/// Role, identifier, payload bytes, format, period (ns), and the row whose arrival releases it
/// (its jitter is that row's response time plus the drive latency).
type Row = (Role, u16, usize, FrameFormat, u64, Option<usize>);

const TYPICAL_SAMPLES: u32 = 64;

fn typical(format: FrameFormat, id: u16, len: usize, cyclic: bool) -> Result<(f64, f64), Error> {
    let mut rng = XorShift(0x2545_F491 ^ u32::from(id));
    let (mut n, mut d) = (0u64, 0u64);
    for _ in 0..TYPICAL_SAMPLES {
        let mut buf = [0u8; 64];
        let payload = buf.get_mut(..len).ok_or(Error::BadLayout)?;
        for b in payload.iter_mut() {
            *b = rng.next();
        }
        if cyclic {
            e2e::fill(id, payload);
        }
        let e = exact_bits(format, u32::from(id), payload)?;
        n += u64::from(e.nominal);
        d += u64::from(e.data);
    }
    Ok((n as f64 / f64::from(TYPICAL_SAMPLES), d as f64 / f64::from(TYPICAL_SAMPLES)))
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

/// Highest control rate the budget accepts, Hz: a 50 µs period, the shortest `control_period` a
/// drive accepts (`docs/protocol.md` §7).
pub const MAX_RATE_HZ: u32 = 20_000;
/// Slowest bit rate the budget accepts, bit/s.
pub const MIN_BIT_RATE_BPS: u32 = 10_000;
/// Fastest nominal (arbitration) bit rate, bit/s (ISO 11898-1).
pub const MAX_NOMINAL_BPS: u32 = 1_000_000;
/// Fastest CAN FD data bit rate the budget accepts, bit/s.
pub const MAX_DATA_BPS: u32 = 10_000_000;

/// Computes the budget.
///
/// # Errors
/// [`Error::BadLayout`] for a joint count outside 1..=31; [`Error::OutOfRange`] naming the field
/// (`rate_hz`, `nominal_bps`, `data_bps`, `heartbeat_ms`) outside the ranges above.
pub fn budget(config: &BudgetConfig) -> Result<Budget, Error> {
    if !(1..=MAX_RATE_HZ).contains(&config.rate_hz) {
        return Err(Error::OutOfRange { field: "rate_hz" });
    }
    if !(MIN_BIT_RATE_BPS..=MAX_NOMINAL_BPS).contains(&config.rates.nominal_bps) {
        return Err(Error::OutOfRange { field: "nominal_bps" });
    }
    if matches!(config.kind, BusKind::Fd { .. }) && !(MIN_BIT_RATE_BPS..=MAX_DATA_BPS).contains(&config.rates.data_bps)
    {
        return Err(Error::OutOfRange { field: "data_bps" });
    }
    if config.heartbeat_ms == 0 {
        return Err(Error::OutOfRange { field: "heartbeat_ms" });
    }
    let period_ns = 1_000_000_000u64 / u64::from(config.rate_hz);
    let tau = config.rates.nominal_bit_ns();
    let cyc_fmt = match config.kind {
        BusKind::Classic => FrameFormat::Classic { extended: false },
        BusKind::Fd { brs } => FrameFormat::Fd { extended: false, brs },
    };
    let limit = period_ns.saturating_mul(1000);

    let mut rows: [Option<Row>; MAX_REPORT] = [None; MAX_REPORT];
    let count = match config.profile {
        Profile::Armbus => armbus_rows(config, cyc_fmt, period_ns, &mut rows)?,
        Profile::Damiao => damiao_rows(config, cyc_fmt, period_ns, &mut rows)?,
        Profile::Cia402 => cia402_rows(config, period_ns, &mut rows)?,
    };

    // Worst-case streams without the triggered frames' jitter first, to find the response times
    // of the frames that release them.
    let mut streams = [Stream { id: 0, c_ns: 0, t_ns: 1, j_ns: 0 }; MAX_REPORT];
    let master_j = u64::from(config.master_jitter_us) * 1000;
    for (s, row) in streams.iter_mut().zip(rows.iter()) {
        if let Some((role, id, len, fmt, t, _)) = row {
            let c = config.rates.duration_ns(&worst_case_bits(*fmt, *len));
            let j = if role.released_by_master() { master_j } else { 0 };
            *s = Stream { id: u32::from(*id), c_ns: c, t_ns: *t, j_ns: j };
        }
    }
    // The emergency stop (row 0 of the armbus profile) does not interfere with the cyclic
    // exchange it ends.
    let estop = matches!(rows.first(), Some(Some((Role::EmergencyStop, ..))));
    let skip = usize::from(estop);
    let mut released = [0u64; MAX_REPORT];
    {
        let all = streams.get(..count).ok_or(Error::BadLayout)?;
        let cyclic = all.get(skip..).ok_or(Error::BadLayout)?;
        for (r, row) in released.iter_mut().zip(rows.iter()).take(count) {
            if let Some((.., Some(trigger))) = row {
                let s = all.get(*trigger).copied().ok_or(Error::BadLayout)?;
                *r = response_time(cyclic, &s, tau, limit)
                    .map(|r| r + u64::from(config.drive_latency_us) * 1000)
                    .unwrap_or(limit);
            }
        }
    }
    for ((s, row), r) in streams.iter_mut().zip(rows.iter()).zip(released).take(count) {
        if let Some((.., Some(_))) = row {
            s.j_ns = r;
        }
    }
    let all = streams.get(..count).ok_or(Error::BadLayout)?;
    let without_estop = all.get(skip..).ok_or(Error::BadLayout)?;

    let deadline_ns = period_ns.saturating_sub(u64::from(config.compute_us) * 1000);
    let mut frames: [Option<FrameReport>; MAX_REPORT] = [None; MAX_REPORT];
    let (mut cyc_typ, mut cyc_worst, mut load_typ, mut load_worst) = (0f64, 0f64, 0f64, 0f64);
    let mut deadlines_met = true;
    for (i, (row, s)) in rows.iter().zip(all.iter()).enumerate().take(count) {
        let Some((role, id, len, fmt, t, _)) = *row else { continue };
        let cyclic = role.is_cyclic();
        let worst = worst_case_bits(fmt, len);
        // The armbus cyclic frames carry a real CRC; a Damiao frame has none.
        let crc = matches!(role, Role::Cycle(_) | Role::State(_));
        let (tn, td) = typical(fmt, id, len, crc)?;
        let typ_ns = tn * 1e9 / f64::from(config.rates.nominal_bps)
            + match fmt {
                FrameFormat::Fd { brs: true, .. } => td * 1e9 / f64::from(config.rates.data_bps),
                _ => td * 1e9 / f64::from(config.rates.nominal_bps),
            };
        let r = if estop && i == 0 {
            response_time(all, s, tau, limit)
        } else {
            response_time(without_estop, s, tau, limit)
        };
        let deadline = match role {
            r if r.is_cyclic() => Some(us(deadline_ns)),
            Role::Heartbeat(_) => Some(us(t)),
            _ => None,
        };
        let rep = FrameReport {
            role,
            id,
            payload_len: len as u8,
            format: fmt,
            typical_nominal_bits: tn,
            typical_data_bits: td,
            worst,
            typical_us: typ_ns / 1000.0,
            worst_us: us(s.c_ns),
            period_us: us(t),
            jitter_us: us(s.j_ns),
            deadline_us: deadline,
            response_us: r.map(us),
        };
        if cyclic {
            cyc_typ += rep.typical_us;
            cyc_worst += rep.worst_us;
        }
        if cyclic || matches!(role, Role::Heartbeat(_)) {
            load_typ += typ_ns / t as f64;
            load_worst += s.c_ns as f64 / t as f64;
        }
        deadlines_met &= rep.meets_deadline();
        if let Some(f) = frames.get_mut(i) {
            *f = Some(rep);
        }
    }
    Ok(Budget {
        config: *config,
        frames,
        period_us: us(period_ns),
        cycle_typical_us: cyc_typ,
        cycle_worst_us: cyc_worst,
        typical_load: load_typ,
        worst_case_load: load_worst,
        deadlines_met,
        feasible: deadlines_met && load_worst < 1.0,
    })
}

/// The armbus profile's frames (e-stop, cycle frames, state frames, heartbeats, the sporadic
/// blocker) into `rows`; their number.
fn armbus_rows(
    config: &BudgetConfig,
    cyc_fmt: FrameFormat,
    period_ns: u64,
    rows: &mut [Option<Row>; MAX_REPORT],
) -> Result<usize, Error> {
    let mut layout = Layout::uniform(config.kind, config.joints, -8)?;
    if config.local_damping {
        let exps = [crate::layout::DEFAULT_DAMPING_LSB_EXP; crate::id::MAX_NODES];
        layout = layout.with_local_damping(exps.get(..config.joints).ok_or(Error::BadLayout)?)?;
    }
    let classic = FrameFormat::Classic { extended: false };
    let mut count = 0usize;
    let mut push = |row: Row| {
        if let Some(slot) = rows.get_mut(count) {
            *slot = Some(row);
            count += 1;
        }
    };
    push((Role::EmergencyStop, FrameId::EmergencyStop.raw(), 2, classic, period_ns, None));
    for k in 0..layout.cycle_frames() {
        let id = layout.cycle_frame_id(k).ok_or(Error::BadLayout)?.raw();
        push((Role::Cycle(k as u8), id, layout.cycle_frame_len(k), cyc_fmt, period_ns, None));
    }
    // A drive answers when cycle frame 0 (the SYNC, row 1) has arrived.
    for n in layout.nodes() {
        push((Role::State(n), FrameId::State(n).raw(), 8, cyc_fmt, period_ns, Some(1)));
    }
    let hb_ns = u64::from(config.heartbeat_ms) * 1_000_000;
    for n in layout.nodes() {
        push((Role::Heartbeat(n), FrameId::Heartbeat(n).raw(), 2, classic, hb_ns, None));
    }
    let first = NodeId::new(1).ok_or(Error::BadLayout)?;
    push((Role::Sporadic, FrameId::ParamRequest(first).raw(), 8, classic, hb_ns, None));
    Ok(count)
}

/// Most motors of the Damiao budget (send ids 1..=15, replies `0x11..=0x1F`).
pub const MAX_DAMIAO_MOTORS: usize = 15;

/// The Damiao profile's frames: per motor `k` an 8-byte MIT command on `k` and an 8-byte reply on
/// `0x10 + k`, released when its command has arrived; a register request (`0x7FF`, classic 8
/// bytes) as the sporadic blocker. Their number.
fn damiao_rows(
    config: &BudgetConfig,
    cyc_fmt: FrameFormat,
    period_ns: u64,
    rows: &mut [Option<Row>; MAX_REPORT],
) -> Result<usize, Error> {
    let n = config.joints;
    if !(1..=MAX_DAMIAO_MOTORS).contains(&n) || config.local_damping {
        return Err(Error::BadLayout);
    }
    let mut count = 0usize;
    for k in 1..=n {
        if let Some(slot) = rows.get_mut(count) {
            *slot = Some((Role::MitCommand(k as u8), k as u16, 8, cyc_fmt, period_ns, None));
            count += 1;
        }
    }
    for k in 1..=n {
        if let Some(slot) = rows.get_mut(count) {
            *slot = Some((Role::MitReply(k as u8), 0x10 + k as u16, 8, cyc_fmt, period_ns, Some(k - 1)));
            count += 1;
        }
    }
    if let Some(slot) = rows.get_mut(count) {
        let hb_ns = u64::from(config.heartbeat_ms) * 1_000_000;
        *slot = Some((Role::Sporadic, 0x7FF, 8, FrameFormat::Classic { extended: false }, hb_ns, None));
        count += 1;
    }
    Ok(count)
}

/// Most drives of the CiA 402 budget.
pub const MAX_CIA402_DRIVES: usize = 15;

/// The CiA 402 profile's frames (classic CAN only): the SYNC (0x080, 1 byte: its counter), per
/// node `k` RPDO1 (0x200 + k: controlword + target torque, 4 bytes; with `local_damping`, the
/// damping path's controlword + target velocity + torque offset, 8 bytes), TPDO1 (0x180 + k:
/// statusword + torque actual + mode display, 5 bytes) and TPDO2 (0x280 + k: position + velocity
/// actual, 8 bytes), both released by the SYNC; heartbeats (0x700 + k, 1 byte); an SDO request
/// (0x601, 8 bytes) as the sporadic blocker. Their number.
fn cia402_rows(config: &BudgetConfig, period_ns: u64, rows: &mut [Option<Row>; MAX_REPORT]) -> Result<usize, Error> {
    let n = config.joints;
    if !(1..=MAX_CIA402_DRIVES).contains(&n) || config.kind != BusKind::Classic {
        return Err(Error::BadLayout);
    }
    let classic = FrameFormat::Classic { extended: false };
    let rpdo_len = if config.local_damping { 8 } else { 4 };
    let mut count = 0usize;
    let mut push = |row: Row| {
        if let Some(slot) = rows.get_mut(count) {
            *slot = Some(row);
            count += 1;
        }
    };
    push((Role::Sync, 0x080, 1, classic, period_ns, None));
    for k in 1..=n as u16 {
        push((Role::Rpdo(k as u8), 0x200 + k, rpdo_len, classic, period_ns, None));
    }
    for k in 1..=n as u16 {
        push((Role::Tpdo(k as u8, 1), 0x180 + k, 5, classic, period_ns, Some(0)));
        push((Role::Tpdo(k as u8, 2), 0x280 + k, 8, classic, period_ns, Some(0)));
    }
    let hb_ns = u64::from(config.heartbeat_ms) * 1_000_000;
    for k in 1..=n as u16 {
        let node = NodeId::new(k as u8).ok_or(Error::BadLayout)?;
        push((Role::Heartbeat(node), 0x700 + k, 1, classic, hb_ns, None));
    }
    push((Role::Sporadic, 0x601, 8, classic, hb_ns, None));
    Ok(count)
}
