//! The CiA 402 profile's broken masters (the suite's own test doubles): the firmware's CiA 402
//! master broken one rule at a time ([`Cia402MasterQuirk`], [`Quirked`]); each must fail exactly
//! its rule of [`super::check_cia402_master`].

use armbus_firmware::runtime::cia402::{Cia402Master, Cia402Phase};
use armbus_protocol::canopen::cia402::{command::DISABLE_VOLTAGE, objects as o, State};
use armbus_protocol::canopen::emcy::EmcyRepr;
use armbus_protocol::canopen::nmt::NmtState;
use armbus_protocol::canopen::sdo::{Data, SdoRequest, SdoResponse};
use armbus_protocol::canopen::{CobId, Function};
use armbus_protocol::RawFrame;

use super::master::{addr, is_sync, node_of, sdo};
use crate::conformance::{Double, SteppedMaster};

/// An RPDO1 to a node: (node, controlword, target torque ‰) as the default mapping has them
/// (the suite's broken masters, around a master whose mapping puts the controlword first).
fn rpdo1(f: &RawFrame) -> Option<(u8, u16, i16)> {
    let n = node_of(f, Function::Rpdo(1))?;
    let d = f.payload();
    let cw = u16::from_le_bytes([*d.first()?, *d.get(1)?]);
    let t = i16::from_le_bytes([*d.get(2)?, *d.get(3)?]);
    Some((n, cw, t))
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

impl Double for Cia402MasterQuirk {
    const BROKEN_ONES: &'static [Self] = &[
        Cia402MasterQuirk::SkipsDeviceType,
        Cia402MasterQuirk::SkipsHeartbeat,
        Cia402MasterQuirk::SkipsMaxTorque,
        Cia402MasterQuirk::SkipsModeReadback,
        Cia402MasterQuirk::IgnoresRatedTorque,
        Cia402MasterQuirk::NoDisable,
        Cia402MasterQuirk::DropsSync,
        Cia402MasterQuirk::DoubleCommand,
        Cia402MasterQuirk::LongRpdo,
        Cia402MasterQuirk::IgnoresFaults,
        Cia402MasterQuirk::IgnoresSilence,
        Cia402MasterQuirk::IgnoresHeartbeat,
    ];

    fn must_fail(self) -> &'static str {
        match self {
            Cia402MasterQuirk::None => "",
            Cia402MasterQuirk::SkipsDeviceType => "checks-before-start",
            Cia402MasterQuirk::SkipsHeartbeat => "heartbeat-watched",
            Cia402MasterQuirk::SkipsMaxTorque => "max-torque-before-enable",
            Cia402MasterQuirk::SkipsModeReadback => "cst-before-enable",
            Cia402MasterQuirk::IgnoresRatedTorque => "refuses-wrong-drive",
            Cia402MasterQuirk::NoDisable => "stop-quick-then-disable",
            Cia402MasterQuirk::DropsSync => "sync-each-period",
            Cia402MasterQuirk::DoubleCommand => "one-rpdo-per-period",
            Cia402MasterQuirk::LongRpdo => "rpdo-length",
            Cia402MasterQuirk::IgnoresFaults => "stops-on-drive-fault",
            Cia402MasterQuirk::IgnoresSilence => "stops-on-silent-drive",
            Cia402MasterQuirk::IgnoresHeartbeat => "stops-on-lost-heartbeat",
        }
    }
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
