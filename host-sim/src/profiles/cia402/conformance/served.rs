//! The CiA 402 drives the conformance suite serves (`docs/cia402.md`): [`ServedDrives`],
//! simulated CiA 402 drives ([`Cia402Drive`], each turning a free [`Rotor`]) sans I/O, a
//! [`ServedDrive`]; [`serve_cia402`] puts them on a transport in real time, so that other software
//! (a CANopen master, a CANopen tool with the drive's EDS) can talk to them (`armbus conformance
//! --profile cia402 --bus IFACE --serve SECONDS --node N`), and [`VirtualCia402Bus`] on a virtual
//! clock.

use std::time::Duration;

use armbus_protocol::RawFrame;

use crate::bus::transport::{Transport, TransportError};
use crate::conformance::{serve, ServedDrive, Shafts, Step, VirtualBus};
use crate::profiles::cia402::drive::{Cia402Drive, Cia402Options};
use crate::sim::drive::train::Rotor;

/// The served shaft: 1 kg·m² (a link on the output), so that 1 N·m accelerates it at 1 rad/s².
pub const SERVED_INERTIA_KG_M2: f64 = 1.0;
/// Its viscous friction, N·m·s/rad: 1 N·m holds it at 2 rad/s.
pub const SERVED_VISCOUS_NM_S_RAD: f64 = 0.5;

/// How long a served drive takes to boot (at power-on and after an NMT reset), µs: as a real drive,
/// long enough for a master to be listening for the boot-up message after it sent the reset.
pub const SERVED_BOOT_US: u64 = 500_000;

/// The drives and their shafts ([`Shafts`]): frames in ([`ServedDrives::receive`]), time passing
/// ([`ServedDrives::advance`]), frames out.
pub struct ServedDrives {
    shafts: Shafts<Cia402Drive>,
}

impl ServedDrives {
    /// Most drive ticks one [`ServedDrives::advance`] runs ([`Shafts::MAX_TICKS_PER_ADVANCE`]).
    pub const MAX_TICKS_PER_ADVANCE: u64 = Shafts::<Cia402Drive>::MAX_TICKS_PER_ADVANCE;

    /// Drives `nodes` (1..=127), powered on at time 0 with `options`, each on a free shaft.
    pub fn new(nodes: &[u8], options: Cia402Options) -> Self {
        let step_us = (1e6 / options.loop_hz.max(1.0)).max(1.0) as u64;
        let drives = nodes
            .iter()
            .map(|n| (Cia402Drive::new(*n, options, 0), Rotor::new(SERVED_INERTIA_KG_M2, SERVED_VISCOUS_NM_S_RAD)))
            .collect();
        Self { shafts: Shafts::new(drives, step_us) }
    }

    /// Advances every drive and shaft to `now_us` ([`Shafts::advance`]); the drives' time-driven
    /// frames (boot-up, heartbeats, EMCY) to `out`.
    pub fn advance(&mut self, now_us: u64, out: &mut Vec<RawFrame>) {
        self.shafts.advance(now_us, out);
    }

    /// A frame from the bus at the present time; the answers to `out`.
    pub fn receive(&mut self, f: &RawFrame, out: &mut Vec<RawFrame>) {
        self.shafts.receive(f, out);
    }

    /// The drives and their shafts.
    pub fn drives(&self) -> &[(Cia402Drive, Rotor)] {
        self.shafts.drives()
    }

    /// The drives and their shafts, to change (a test's fault).
    pub fn drives_mut(&mut self) -> &mut [(Cia402Drive, Rotor)] {
        self.shafts.drives_mut()
    }
}

impl ServedDrive for ServedDrives {
    const STEP: Step = Step::By(100);
    const POLL_BEFORE_WAIT: bool = false;

    fn poll(&mut self, now_us: u64, out: &mut Vec<(u64, RawFrame)>) {
        let mut sent = Vec::new();
        self.advance(now_us, &mut sent);
        out.extend(sent.into_iter().map(|f| (now_us, f)));
    }

    fn take(&mut self, now_us: u64, f: &RawFrame, out: &mut Vec<(u64, RawFrame)>) {
        let mut answers = Vec::new();
        self.receive(f, &mut answers);
        out.extend(answers.into_iter().map(|a| (now_us, a)));
    }
}

/// Serves drives `nodes` on `bus` in real time for `stop` (or until the transport closes).
///
/// # Errors
/// A transport failure.
pub fn serve_cia402<T: Transport>(
    bus: &mut T,
    nodes: &[u8],
    options: Cia402Options,
    stop: Duration,
) -> Result<(), TransportError> {
    serve(bus, stop, |_| ServedDrives::new(nodes, options))
}

/// The served drives on a virtual clock, for [`super::check_cia402_drive`] in one process (`--bus
/// in-process`): a frame reaches the drives at once, their answers come at once, and time passes
/// (in 100 µs steps) only while the checker waits.
pub type VirtualCia402Bus = VirtualBus<ServedDrives>;

impl VirtualBus<ServedDrives> {
    /// Drives `nodes`, booted.
    pub fn new(nodes: &[u8]) -> Self {
        let mut served = ServedDrives::new(nodes, Cia402Options::default());
        let booted_us = Cia402Options::default().boot_us + 1_000;
        served.advance(booted_us, &mut Vec::new());
        Self::serving(served, booted_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armbus_protocol::canopen::cia402::State;
    use armbus_protocol::canopen::nmt::{NmtCommand, NmtRepr};
    use armbus_protocol::canopen::sdo::{Address, Data, SdoRequest};

    fn f(id: u16, b: &[u8]) -> RawFrame {
        RawFrame::new_standard(id, b, false, false).unwrap()
    }

    #[test]
    fn a_served_drive_boots_takes_a_torque_and_turns_its_shaft() {
        let mut s = ServedDrives::new(&[3], Cia402Options::default());
        let mut out = Vec::new();
        s.advance(2_000, &mut out);
        assert_eq!(out, vec![f(0x703, &[0])]);
        let mut t = 2_000;
        let mut step = |s: &mut ServedDrives, frame: Option<RawFrame>, out: &mut Vec<RawFrame>| {
            t += 1_000;
            s.advance(t, out);
            if let Some(fr) = frame {
                s.receive(&fr, out);
            }
        };
        let sdo = |a: u16, v: u32, len: u8| {
            f(0x603, &SdoRequest::Download(Address { index: a, sub: 0 }, Data::of(v, len)).emit())
        };
        out.clear();
        step(&mut s, Some(sdo(0x6060, 10, 1)), &mut out);
        assert_eq!(out.len(), 1, "{out:?}");
        step(&mut s, Some(f(0, &NmtRepr { command: NmtCommand::Start, node: 3 }.emit())), &mut out);
        for cw in [0x06u16, 0x07, 0x0F] {
            step(&mut s, Some(f(0x203, &[cw as u8, 0, 100, 0])), &mut out);
        }
        assert_eq!(s.drives()[0].0.state(), State::OperationEnabled);
        // 100 ‰ of 10 N·m for 1 s on 1 kg·m² with 0.5 N·m·s/rad: 2 (1 − e^{−0.5}) = 0.787 rad/s.
        for _ in 0..1000 {
            step(&mut s, None, &mut out);
        }
        let v = s.drives()[0].1.sense.qd_rad_s;
        assert!((v - 2.0 * (1.0 - (-0.5f64).exp())).abs() < 0.01, "{v}");
    }
}
