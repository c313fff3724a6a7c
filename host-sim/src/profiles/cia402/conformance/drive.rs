//! The bench-safe checks of one CiA 402 drive (`armbus conformance --profile cia402 --role drive
//! --node N`, `docs/cia402.md` §15): [`check_cia402_drive`], on a SocketCAN bus or, in one process,
//! against a served drive on a virtual clock ([`super::VirtualCia402Bus`]).

use std::time::Duration;

use armbus_protocol::canopen::sdo::{Address, Data, SdoRequest, SdoResponse};
use armbus_protocol::RawFrame;

use crate::bus::transport::Transport;
use crate::conformance::{probe, Check, Rules};

/// The checker's own node id for the heartbeat it sends in the EMCY check (0x700 + id).
pub const CHECKER_NODE: u8 = 0x7E;
/// The max torque the checker writes before it enables the drive, per mille of the rated torque.
pub const CHECK_MAX_TORQUE_PERMILLE: u16 = 10;
/// The SYNC period of the checks, ms.
pub const CHECK_SYNC_MS: u64 = 10;

/// A frame with its latency, if it came.
type Timed = Option<(Duration, RawFrame)>;

/// Transport-level helpers of [`check_cia402_drive`]: SDOs, NMT, SYNC and PDOs to one node, its
/// frames by time.
struct DriveTester<'a, T: Transport> {
    bus: &'a mut T,
    node: u8,
    deadline: Duration,
    /// Frames of the node seen while waiting for something else (EMCY, heartbeats).
    seen: Vec<(Duration, RawFrame)>,
}

impl<T: Transport> DriveTester<'_, T> {
    fn send(&mut self, id: u16, payload: &[u8]) -> Result<(), crate::Error> {
        probe::send_standard(self.bus, id, payload)
    }

    /// A frame of node `node`'s (not the master's to it).
    fn of_node(f: &RawFrame, node: u8) -> bool {
        !f.is_extended() && (f.raw_id() & 0x7F) as u8 == node && f.raw_id() >= 0x80
    }

    /// The node's frames within `window`, each with its time since the start of the window.
    fn collect(&mut self, window: Duration) -> Result<Vec<(Duration, RawFrame)>, crate::Error> {
        let node = self.node;
        probe::collect(self.bus, window, |f| Self::of_node(f, node))
    }

    /// An SDO request and its response within the deadline.
    fn sdo(&mut self, r: SdoRequest) -> Result<Option<SdoResponse>, crate::Error> {
        self.send(0x600 + u16::from(self.node), &r.emit())?;
        let (node, seen) = (self.node, &mut self.seen);
        let got = probe::wait(self.bus, self.deadline, |_, now, f| {
            if !f.is_extended() && f.raw_id() == 0x580 + u32::from(node) {
                return Some(SdoResponse::parse(f.payload()));
            }
            if Self::of_node(&f, node) {
                seen.push((now, f));
            }
            None
        })?;
        Ok(got.flatten())
    }

    fn read(&mut self, index: u16, sub: u8) -> Result<Result<u32, u32>, crate::Error> {
        let a = Address { index, sub };
        Ok(match self.sdo(SdoRequest::Upload(a))? {
            Some(SdoResponse::Upload(b, v)) if b == a => Ok(v.value()),
            Some(SdoResponse::Abort(b, c)) if b == a => Err(c),
            _ => Err(0),
        })
    }

    fn write(&mut self, index: u16, sub: u8, v: u32, len: u8) -> Result<Result<(), u32>, crate::Error> {
        let a = Address { index, sub };
        Ok(match self.sdo(SdoRequest::Download(a, Data::of(v, len)))? {
            Some(SdoResponse::Download(b)) if b == a => Ok(()),
            Some(SdoResponse::Abort(b, c)) if b == a => Err(c),
            _ => Err(0),
        })
    }

    fn nmt(&mut self, command: armbus_protocol::canopen::nmt::NmtCommand) -> Result<(), crate::Error> {
        self.send(0, &armbus_protocol::canopen::nmt::NmtRepr { command, node: self.node }.emit())
    }

    /// A SYNC, and the node's TPDO1 and TPDO2 within the deadline (their latencies).
    fn sync(&mut self) -> Result<(Timed, Timed), crate::Error> {
        self.send(0x080, &[])?;
        let (node, seen) = (self.node, &mut self.seen);
        let (mut t1, mut t2) = (None, None);
        probe::wait(self.bus, self.deadline, |at, now, f| {
            match f.raw_id() {
                id if !f.is_extended() && id == 0x180 + u32::from(node) && t1.is_none() => t1 = Some((at, f)),
                id if !f.is_extended() && id == 0x280 + u32::from(node) && t2.is_none() => t2 = Some((at, f)),
                _ if Self::of_node(&f, node) => seen.push((now, f)),
                _ => {}
            }
            (t1.is_some() && t2.is_some()).then_some(())
        })?;
        Ok((t1, t2))
    }

    /// The statusword of a TPDO1 (statusword first, as the checker maps it).
    fn statusword(f: &RawFrame) -> Option<u16> {
        f.payload().get(..2).and_then(|b| <[u8; 2]>::try_from(b).ok()).map(u16::from_le_bytes)
    }

    fn rpdo1(&mut self, cw: u16) -> Result<(), crate::Error> {
        let [a, b] = cw.to_le_bytes();
        self.send(0x200 + u16::from(self.node), &[a, b, 0, 0])
    }

    /// Controlword `cw` by RPDO1 (target torque 0), then a SYNC: the state its TPDO1 says, and the
    /// |torque actual| in it, ‰.
    fn state_after(&mut self, cw: u16) -> Result<(Option<armbus_protocol::canopen::cia402::State>, i16), crate::Error> {
        self.rpdo1(cw)?;
        self.collect(Duration::from_millis(CHECK_SYNC_MS))?;
        let (a, _) = self.sync()?;
        let sw = a.as_ref().and_then(|(_, f)| Self::statusword(f));
        let torque = a
            .as_ref()
            .and_then(|(_, f)| f.payload().get(2..4))
            .and_then(|b| <[u8; 2]>::try_from(b).ok())
            .map_or(0, |b| i16::from_le_bytes(b).saturating_abs());
        Ok((sw.and_then(armbus_protocol::canopen::cia402::State::from_statusword), torque))
    }
}

/// The checker's PDO mapping (the master's, `docs/cia402.md` §11): (object index, subindex, value,
/// length).
fn mapping_writes(node: u8) -> Vec<(u16, u8, u32, u8)> {
    use armbus_protocol::canopen::cia402::{mapping_entry, objects as o};
    let n = u32::from(node);
    let mut w = Vec::new();
    let mut pdo = |com: u16, map: u16, cob: u32, tt: u32, objs: &[armbus_protocol::canopen::cia402::Object]| {
        w.push((com, 1, 0x8000_0000 | cob, 4));
        w.push((map, 0, 0, 1));
        for (j, x) in objs.iter().enumerate() {
            w.push((map, j as u8 + 1, mapping_entry(x), 4));
        }
        w.push((map, 0, objs.len() as u32, 1));
        w.push((com, 2, tt, 1));
        w.push((com, 1, cob, 4));
    };
    pdo(0x1400, 0x1600, 0x200 + n, 255, &[o::CONTROLWORD, o::TARGET_TORQUE]);
    pdo(0x1800, 0x1A00, 0x180 + n, 1, &[o::STATUSWORD, o::TORQUE_ACTUAL, o::MODES_DISPLAY]);
    pdo(0x1801, 0x1A01, 0x280 + n, 1, &[o::POSITION_ACTUAL, o::VELOCITY_ACTUAL]);
    w
}

/// The bench-safe checks of one CiA 402 drive (`armbus conformance --profile cia402 --role drive
/// --node N`, `docs/cia402.md` §15): its identity and modes, object access and SDO aborts, the PDO
/// mapping of the master, its heartbeat period, SYNC-driven TPDO timing, the 402 state machine to
/// operation enabled and back at zero target torque with the max torque lowered to 10 ‰, and an
/// EMCY on a heartbeat that stops (provoked with the drive disabled). It restores what it changed
/// (max torque, heartbeats) and leaves the drive in pre-operational, switch on disabled.
///
/// # Errors
/// A transport failure.
pub fn check_cia402_drive<T: Transport>(bus: &mut T, node: u8, deadline: Duration) -> Result<Vec<Check>, crate::Error> {
    use armbus_protocol::canopen::cia402::{command, supported_mode_bit, Mode, State as S};
    use armbus_protocol::canopen::emcy::EmcyRepr;
    use armbus_protocol::canopen::nmt::NmtCommand;
    use armbus_protocol::canopen::sdo::abort;
    let mut t = DriveTester { bus, node, deadline, seen: Vec::new() };
    let mut rules = Rules::default();
    t.nmt(NmtCommand::PreOperational)?;
    t.collect(Duration::from_millis(20))?;

    // Identity.
    let dt = t.read(0x1000, 0)?;
    let modes = t.read(0x6502, 0)?;
    let rated = t.read(0x6076, 0)?;
    let enc = (t.read(0x608F, 1)?, t.read(0x608F, 2)?);
    let cst = supported_mode_bit(Mode::CyclicTorque);
    rules.push(
        "identity",
        "§3, §11",
        "device type 0x1000 says profile 402; 0x6502 offers CST; 0x6076 rated torque and 0x608F encoder resolution are readable and not 0",
        dt.is_ok_and(|v| v & 0xFFFF == 402)
            && modes.is_ok_and(|v| v & cst != 0)
            && rated.is_ok_and(|v| v > 0)
            && enc.0.is_ok_and(|v| v > 0)
            && enc.1.is_ok_and(|v| v > 0),
        format!("0x1000 {dt:x?}, 0x6502 {modes:x?}, 0x6076 {rated:?} mN·m, 0x608F {enc:?}"),
    );

    // Object access: read-only, missing, wrong size.
    let ro = t.write(0x6041, 0, 0, 2)?;
    let missing = t.read(0x1234, 0)?;
    let size = t.write(0x6040, 0, 0, 4)?;
    rules.push(
        "object-access",
        "§2, §3",
        "a write to the statusword is aborted read-only (0x06010002), a read of an object it lacks is aborted (0x0602xxxx), a 4-byte write to the 2-byte controlword is aborted (0x0607xxxx)",
        ro == Err(abort::READ_ONLY)
            && missing.is_err_and(|c| c >> 16 == 0x0602)
            && size.is_err_and(|c| c >> 16 == 0x0607),
        format!("statusword write {ro:x?}, 0x1234 read {missing:x?}, 4 bytes to 0x6040 {size:x?}"),
    );

    // PDO mapping, and read back.
    let mut refused = Vec::new();
    for (index, sub, v, len) in mapping_writes(node) {
        if let Err(c) = t.write(index, sub, v, len)? {
            refused.push(format!("{index:04X}.{sub} = {v:#x}: {c:#010x}"));
        }
    }
    let mut back = Vec::new();
    for (index, sub, v, _) in mapping_writes(node).into_iter().filter(|w| w.1 > 0 && w.2 & 0x8000_0000 == 0) {
        if t.read(index, sub)? != Ok(v) {
            back.push(format!("{index:04X}.{sub}"));
        }
    }
    rules.push(
        "pdo-mapping",
        "§2, §11",
        "the master's mapping is accepted by CiA 301's sequence and reads back: RPDO1 controlword + target torque (255), TPDO1 statusword + torque actual + mode display (1), TPDO2 position + velocity (1)",
        refused.is_empty() && back.is_empty(),
        if refused.is_empty() && back.is_empty() {
            "all written and read back".into()
        } else {
            format!("refused: {refused:?}; read back otherwise: {back:?}")
        },
    );

    // Heartbeat period.
    let hb_before = t.read(0x1017, 0)?.unwrap_or(0);
    let hb_w = t.write(0x1017, 0, 100, 2)?;
    t.collect(Duration::from_millis(50))?;
    let beats: Vec<Duration> = t
        .collect(Duration::from_millis(1100))?
        .into_iter()
        .filter(|(_, f)| f.raw_id() == 0x700 + u32::from(node))
        .map(|(d, _)| d)
        .collect();
    let mut iv: Vec<f64> = beats.windows(2).map(|w| (w[1] - w[0]).as_secs_f64() * 1e3).collect();
    iv.sort_by(f64::total_cmp);
    let median = iv.get(iv.len() / 2).copied().unwrap_or(f64::NAN);
    rules.push(
        "heartbeat-period",
        "§2, §7",
        "0x1017 = 100 ms is taken and heartbeats come at that period (median within ±10 %)",
        hb_w.is_ok() && iv.len() >= 5 && (90.0..=110.0).contains(&median),
        format!("{} heartbeats in 1.1 s, median interval {median:.1} ms", beats.len()),
    );

    // SYNC-driven TPDOs.
    let mt_before = t.read(0x6072, 0)?.unwrap_or(1000);
    let prep = [
        t.write(0x6072, 0, u32::from(CHECK_MAX_TORQUE_PERMILLE), 2)?,
        t.write(0x6071, 0, 0, 2)?,
        t.write(0x6060, 0, Mode::CyclicTorque as u32, 1)?,
    ];
    t.nmt(NmtCommand::Start)?;
    t.collect(Duration::from_millis(20))?;
    let (mut both, mut lat) = (0, Vec::new());
    for _ in 0..20 {
        let (a, b) = t.sync()?;
        if let (Some((d1, _)), Some((d2, _))) = (a, b) {
            both += 1;
            lat.push(d1.max(d2).as_secs_f64() * 1e6);
        }
        t.collect(Duration::from_millis(CHECK_SYNC_MS))?;
    }
    lat.sort_by(f64::total_cmp);
    rules.push(
        "sync-tpdo-timing",
        "§5, §8",
        "in operational every SYNC is answered by TPDO1 and TPDO2 within the deadline",
        both == 20,
        format!(
            "{both}/20 SYNCs answered by both, median {:.0} µs, worst {:.0} µs (deadline {} µs)",
            lat.get(lat.len() / 2).copied().unwrap_or(f64::NAN),
            lat.last().copied().unwrap_or(f64::NAN),
            deadline.as_micros()
        ),
    );

    // The 402 state machine at zero target torque, max torque 10 ‰.
    let mut path = Vec::new();
    let mut worst_torque = 0i16;
    for (cw, want) in [
        (command::DISABLE_VOLTAGE, S::SwitchOnDisabled),
        (command::SHUTDOWN, S::ReadyToSwitchOn),
        (command::SWITCH_ON, S::SwitchedOn),
        (command::ENABLE_OPERATION, S::OperationEnabled),
        (command::ENABLE_OPERATION, S::OperationEnabled),
        (command::DISABLE_OPERATION, S::SwitchedOn),
        (command::ENABLE_OPERATION, S::OperationEnabled),
        (command::DISABLE_VOLTAGE, S::SwitchOnDisabled),
    ] {
        let (got, torque) = t.state_after(cw)?;
        worst_torque = worst_torque.max(torque);
        path.push((cw, want, got));
    }
    let walked = path.iter().all(|(_, w, g)| Some(*w) == *g);
    rules.push(
        "state-machine",
        "§4",
        "with target torque 0 and max torque 10 ‰: disable voltage, shutdown, switch on, enable operation reach their states (statusword in TPDO1), disable operation and disable voltage go back; torque actual stays within the max torque",
        prep.iter().all(Result::is_ok) && walked && worst_torque <= CHECK_MAX_TORQUE_PERMILLE as i16,
        format!(
            "{}; largest |torque actual| {worst_torque} ‰",
            path.iter()
                .map(|(cw, w, g)| format!("{cw:#06x} → {g:?}{}", if Some(*w) == *g { "" } else { " (wrong)" }))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    );

    // EMCY on a heartbeat that stops, with the drive disabled.
    let consumer_before = t.read(0x1016, 1)?.unwrap_or(0);
    let cw = t.write(0x1016, 1, (u32::from(CHECKER_NODE) << 16) | 100, 4)?;
    t.seen.clear();
    t.send(0x700 + u16::from(CHECKER_NODE), &[0x05])?;
    let mut after: Vec<(Duration, RawFrame)> = t.collect(Duration::from_millis(400))?;
    after.append(&mut t.seen);
    let emcy = after
        .iter()
        .filter(|(_, f)| f.raw_id() == 0x080 + u32::from(node))
        .filter_map(|(_, f)| EmcyRepr::parse(f.payload()))
        .find(|e| e.error_code & 0xFF00 == 0x8100);
    // Clear it: the consumer off, a fault reset (a rising edge of bit 7), disable voltage.
    let off = t.write(0x1016, 1, consumer_before, 4)?;
    t.rpdo1(0)?;
    let reset_state = t.state_after(command::FAULT_RESET)?.0;
    let final_state = t.state_after(command::DISABLE_VOLTAGE)?.0;
    rules.push(
        "emcy-heartbeat-loss",
        "§7",
        "consumer heartbeat 0x1016.1 watching the checker (100 ms); one heartbeat, then none: an EMCY of the 0x81xx class (0x8130 heartbeat) within 400 ms; a fault reset brings it back to switch on disabled",
        cw.is_ok() && off.is_ok() && emcy.is_some() && final_state == Some(S::SwitchOnDisabled),
        format!(
            "EMCY {:?}; after the fault reset {reset_state:?}, then {final_state:?}",
            emcy.map(|e| format!("{:#06x} register {:#04x}", e.error_code, e.error_register))
        ),
    );

    // Leave it as found: max torque and heartbeat back, pre-operational.
    let _ = t.write(0x6072, 0, mt_before, 2)?;
    let _ = t.write(0x1017, 0, hb_before, 2)?;
    t.nmt(NmtCommand::PreOperational)?;
    Ok(rules.0)
}

#[cfg(test)]
mod check_tests {
    use super::*;
    use crate::conformance::failed;
    use crate::profiles::cia402::conformance::VirtualCia402Bus;

    #[test]
    fn the_served_drive_passes_and_a_broken_one_fails_its_rule() {
        let mut bus = VirtualCia402Bus::new(&[4]);
        let c = check_cia402_drive(&mut bus, 4, Duration::from_millis(5)).unwrap();
        assert_eq!(c.len(), 7);
        assert!(failed(&c).is_empty(), "{}", crate::conformance::report(&c));
        // Restored: max torque and heartbeat as they were, pre-operational, switch on disabled.
        let d = &bus.served_mut().drives()[0].0;
        assert_eq!(d.dictionary().value(&armbus_protocol::canopen::cia402::objects::MAX_TORQUE), 1000);
        assert_eq!(d.nmt(), crate::profiles::cia402::drive::Nmt::PreOperational);
        assert_eq!(d.state(), armbus_protocol::canopen::cia402::State::SwitchOnDisabled);
        // A drive without CST fails identity (and the state machine: mode 10 refused).
        let mut bus = VirtualCia402Bus::new(&[4]);
        bus.served_mut().drives_mut()[0]
            .0
            .dictionary_mut()
            .set_value(&armbus_protocol::canopen::cia402::objects::SUPPORTED_MODES, 0x100);
        let c = check_cia402_drive(&mut bus, 4, Duration::from_millis(5)).unwrap();
        assert_eq!(failed(&c), vec!["identity", "state-machine"], "{}", crate::conformance::report(&c));
    }
}
