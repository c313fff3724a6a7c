//! Frames recorded on the host for the emulated MCU (`firmware/qemu/src/replay.rs`): the bus master
//! (f64) with seven simulated drives and the arm on the in-process bus with the protocol's real
//! timing (replies latched at SYNC, one period of command delay), 1 kHz, bring-up then a 20 N step.
//! The MCU replays every frame the master received, in order, into its own f32 master and checks
//! that it sends the same frames (cycle-frame torques within tolerance). The committed file must
//! equal what this test records; `ARMBUS_REGENERATE=1` rewrites it.

use std::fmt::Write as _;

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::{Phase, RuntimeConfig};
use armbus_protocol::{BusKind, Layout, RawFrame};
use armbus_sim::profiles::native::rig::Rig;
use armbus_sim::rig::MasterEvent;
use armbus_sim::sim::drive::Latch;
use nalgebra::{SVector, Vector6};

const CYCLES: usize = 300;

fn frame(f: &RawFrame) -> String {
    let bytes: Vec<String> = f.payload().iter().map(|b| format!("0x{b:02X}")).collect();
    format!("F {{ id: 0x{:03X}, fd: {}, brs: {}, data: &[{}] }}", f.raw_id(), f.fd(), f.brs(), bytes.join(", "))
}

fn record() -> String {
    let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let model = Model::<f64, 7>::r2();
    let ctl = Controller::new(model, Law::Gauss, Gains::isotropic(50.0, 0.2, 0.05));
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let config = RuntimeConfig { period_us: 1000, command_delay_periods: 1, ..Default::default() };
    let mut rig = Rig::new(Layout::r2(BusKind::Fd { brs: true }), ctl, reference, config, q0, Latch::OnSync).unwrap();
    rig.port.trace = Some(Vec::new());
    let force = |t: f64| if t >= 0.05 { Vector6::new(0.0, 0.0, 20.0, 0.0, 0.0, 0.0) } else { Vector6::zeros() };
    rig.sim.wrench = Box::new(force);
    for _ in 0..CYCLES {
        rig.step().unwrap();
    }
    assert_eq!(rig.master.phase(), Phase::Operational);
    let d = rig.master.diagnostics();
    assert!(d.commanded_cycles > 100, "{d:?}");
    let (tip, _) = rig.sim.plant.tip();
    assert!(tip.z > 0.01, "the step moved the arm: {tip:?}");
    let mut s = String::new();
    s.push_str("//! Recorded by `ARMBUS_REGENERATE=1 cargo test -p armbus-sim --test qemu_replay`; do not edit.\n");
    s.push_str("//! The f64 master's life on the host: Gauss law, K = 50, B = 0.2, B_j = 0.05, 1 kHz, one period\n");
    s.push_str("//! of command delay, 20 N along z from 0.05 s after the first operational cycle.\n\n");
    s.push_str("use crate::replay_types::{Ev, F};\n\n");
    let events = rig.port.trace.take().unwrap();
    let _ = writeln!(s, "/// Every event, in order.\n#[rustfmt::skip]\npub static EVENTS: [Ev; {}] = [", events.len());
    for e in &events {
        let line = match e {
            MasterEvent::Rx(t, f) => format!("Ev::Rx({t}, {})", frame(f)),
            MasterEvent::Start(t) => format!("Ev::Start({t})"),
            MasterEvent::Tx(f) => format!("Ev::Tx({})", frame(f)),
            MasterEvent::End(t) => format!("Ev::End({t})"),
        };
        let _ = writeln!(s, "    {line},");
    }
    s.push_str("];\n");
    s
}

#[test]
fn committed_replay_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware/qemu/src/replay.rs");
    let want = record();
    if std::env::var_os("ARMBUS_REGENERATE").is_some() {
        std::fs::write(path, &want).unwrap();
    }
    let have = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        have == want,
        "firmware/qemu/src/replay.rs is stale: ARMBUS_REGENERATE=1 cargo test -p armbus-sim --test qemu_replay"
    );
}
