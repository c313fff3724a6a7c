//! Golden vectors: every frame kind, bytes written out by hand from `docs/protocol.md` (the CRC
//! bytes from the CRC-8/AUTOSAR definition over identifier and payload, computed independently of
//! the protocol crate), decoded by the crate and re-encoded to the same bytes.

use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::params::ParamStatus;
use armbus_protocol::wire::acyclic::{EmergencyStopRepr, FaultRepr, HeartbeatRepr, StopReason};
use armbus_protocol::wire::param::{ParamOp, ParamRequestRepr, ParamResponseRepr};
use armbus_protocol::{BusKind, Error, Layout, Message, NodeId, Target};

fn n(i: u8) -> NodeId {
    NodeId::new(i).unwrap()
}

fn fd() -> Layout {
    Layout::r2(BusKind::Fd { brs: true })
}

fn classic() -> Layout {
    Layout::r2(BusKind::Classic)
}

/// Parses, checks against `expect`, and re-emits to the same bytes.
fn golden(layout: &Layout, id: u16, bytes: &[u8], fd: bool, expect: Message) {
    let m = Message::parse(layout, id, bytes, fd).unwrap_or_else(|e| panic!("{id:#x}: {e}"));
    assert_eq!(m, expect, "decode {id:#x}");
    let mut buf = [0u8; 64];
    let len = m.emit(layout, &mut buf).unwrap();
    assert_eq!(&buf[..len], bytes, "encode {id:#x}");
    assert_eq!(m.frame_id(layout).raw(), id);
}

const TORQUES: [i16; 7] = [256, -256, 512, -1, 1024, 4096, -4096];

#[test]
fn cycle_fd() {
    let bytes = [0x1E, 0x2A, 0x00, 0x01, 0x00, 0xFF, 0x00, 0x02, 0xFF, 0xFF, 0x00, 0x04, 0x00, 0x10, 0x00, 0xF0];
    let repr = armbus_protocol::wire::cycle::CycleRepr::new(0x2A, &TORQUES).unwrap();
    golden(&fd(), 0x080, &bytes, true, Message::Cycle { index: 0, repr });
    // Physical values with the per-joint scales: 2^-8, 2^-8, 2^-9, 2^-9, 2^-10, 2^-12, 2^-12 N·m.
    let l = fd();
    let phys: Vec<f64> = l.nodes().map(|j| l.command_torque(j).decode::<f64>(i32::from(TORQUES[j.index()]))).collect();
    assert_eq!(phys, vec![1.0, -1.0, 1.0, -1.0 / 512.0, 1.0, 1.0, -1.0]);
}

#[test]
fn cycle_classic() {
    let l = classic();
    let frames: [(u16, &[u8], &[i16]); 3] = [
        (0x081, &[0xF1, 0x2A, 0x00, 0x01, 0x00, 0xFF, 0x00, 0x02], &TORQUES[0..3]),
        (0x082, &[0x54, 0x2A, 0xFF, 0xFF, 0x00, 0x04, 0x00, 0x10], &TORQUES[3..6]),
        (0x083, &[0xE4, 0x2A, 0x00, 0xF0], &TORQUES[6..7]),
    ];
    for (k, (id, bytes, t)) in frames.into_iter().enumerate() {
        let repr = armbus_protocol::wire::cycle::CycleRepr::new(0x2A, t).unwrap();
        golden(&l, id, bytes, false, Message::Cycle { index: k as u8, repr });
    }
}

#[test]
fn state() {
    // Node 3 answering SYNC 0x3A (counter field 0xA; the CRC covers all 8 bits, §4), Operational,
    // limit set, 1.5 rad, −0.25 rad/s, 2.0 N·m (LSB 2^-5 for J3).
    let bytes = [0xF7, 0xAA, 0x00, 0x80, 0x01, 0xE0, 0x0F, 0x04];
    let repr = armbus_protocol::wire::state::StateRepr {
        counter: 0x3A,
        state: NodeState::Operational,
        limit: true,
        position_raw: 0x18000,
        velocity_raw: -512,
        torque_raw: 64,
    };
    for (l, fdf) in [(fd(), true), (classic(), false)] {
        golden(&l, 0x103, &bytes, fdf, Message::State(n(3), repr));
        assert_eq!(repr.position_rad::<f64>(), 1.5);
        assert_eq!(repr.velocity_rad_s::<f32>(), -0.25);
        assert_eq!(repr.torque_nm::<f64>(l.measured_torque(n(3))), 2.0);
    }
}

#[test]
fn acyclic() {
    let l = fd();
    golden(
        &l,
        0x000,
        &[0x01, 0x00],
        false,
        Message::EmergencyStop(EmergencyStopRepr { reason: StopReason::Operator, source: 0 }),
    );
    golden(
        &l,
        0x705,
        &[0x01, 0x00],
        false,
        Message::Heartbeat(n(5), HeartbeatRepr { state: NodeState::PreOperational, fault: FaultCode::None }),
    );
    golden(
        &l,
        0x182,
        &[0x01, 0x03, 0x03, 0x00],
        false,
        Message::Fault(n(2), FaultRepr { code: FaultCode::Watchdog, state: NodeState::SafeState, detail: 3 }),
    );
    // Node 4 left its standstill window in safe state, 52 mrad from the latched position (§6.3).
    golden(
        &l,
        0x184,
        &[0x0B, 0x04, 0x34, 0x00],
        false,
        Message::Fault(n(4), FaultRepr { code: FaultCode::Standstill, state: NodeState::Fault, detail: 52 }),
    );
    golden(&l, 0x200, &[0x01], false, Message::NodeCommand(Target::All, NodeCommand::Enable));
    golden(&l, 0x207, &[0x04], false, Message::NodeCommand(Target::Node(n(7)), NodeCommand::GoSafe));
    // Write torque_limit = 2.5 N·m (f32 0x40200000) to node 1, and the drive's answer.
    golden(
        &l,
        0x281,
        &[0x02, 0x01, 0x00, 0x00, 0x00, 0x00, 0x20, 0x40],
        false,
        Message::ParamRequest(n(1), ParamRequestRepr { op: ParamOp::Write, index: 1, value: 0x4020_0000 }),
    );
    golden(
        &l,
        0x301,
        &[0x02, 0x01, 0x00, 0x00, 0x00, 0x00, 0x20, 0x40],
        false,
        Message::ParamResponse(
            n(1),
            ParamResponseRepr { op: ParamOp::Write, index: 1, status: ParamStatus::Ok, value: 0x4020_0000 },
        ),
    );
    // Refused: watchdog_cycles = 0 is out of range; the response carries the unchanged value 3.
    golden(
        &l,
        0x304,
        &[0x02, 0x03, 0x03, 0x00, 0x03, 0x00, 0x00, 0x00],
        false,
        Message::ParamResponse(
            n(4),
            ParamResponseRepr { op: ParamOp::Write, index: 3, status: ParamStatus::OutOfRange, value: 3 },
        ),
    );
}

#[test]
fn malformed_vectors_are_typed_errors() {
    let l = fd();
    let good = [0xF7, 0xAA, 0x00, 0x80, 0x01, 0xE0, 0x0F, 0x04];
    // One bit flipped in the position.
    let mut bad = good;
    bad[3] ^= 0x01;
    assert!(matches!(Message::parse(&l, 0x103, &bad, true), Err(Error::BadCrc { id: 0x103, received: 0xF7, .. })));
    // The same payload under another node's identifier: the CRC binds it to 0x103.
    assert!(matches!(Message::parse(&l, 0x104, &good, true), Err(Error::BadCrc { .. })));
    assert_eq!(
        Message::parse(&l, 0x103, &good[..7], true),
        Err(Error::WrongLength { id: 0x103, expected: 8, actual: 7 })
    );
    assert_eq!(Message::parse(&l, 0x103, &good, false), Err(Error::WrongFormat { id: 0x103, fd_required: true }));
    // Node 8 does not exist on a 7-joint bus; 0x7FF is no frame of the protocol.
    assert_eq!(Message::parse(&l, 0x108, &good, true), Err(Error::UnknownId { id: 0x108 }));
    assert_eq!(Message::parse(&l, 0x7FF, &[], false), Err(Error::UnknownId { id: 0x7FF }));
    // Classic cycle frame 3 does not exist for 7 joints.
    assert_eq!(Message::parse(&classic(), 0x084, &[0; 2], false), Err(Error::UnknownId { id: 0x084 }));
    assert_eq!(
        Message::parse(&l, 0x705, &[0x07, 0x00], false),
        Err(Error::BadField { id: 0x705, field: "state", value: 7 })
    );
    assert_eq!(
        Message::parse(&l, 0x281, &[0x02, 0x01, 0x01, 0x00, 0, 0, 0, 0], false),
        Err(Error::BadField { id: 0x281, field: "reserved", value: 1 })
    );
    assert_eq!(
        Message::parse(&l, 0x200, &[0x09], false),
        Err(Error::BadField { id: 0x200, field: "command", value: 9 })
    );
    assert_eq!(
        Message::parse(&l, 0x182, &[0x00, 0x03, 0, 0], false),
        Err(Error::BadField { id: 0x182, field: "code", value: 0 })
    );
}

#[test]
fn fd_padding_must_be_zero() {
    // 8 joints: 2 + 16 = 18 bytes, sent as a 20-byte FD frame with two padding bytes (found by the
    // fuzzer: a non-zero padding byte under a valid CRC must not decode).
    let l = Layout::uniform(BusKind::Fd { brs: true }, 8, -8).unwrap();
    let mut bytes = [0u8; 20];
    bytes[1] = 7;
    bytes[19] = 0x5A;
    armbus_protocol::e2e::fill(0x080, &mut bytes);
    assert_eq!(
        Message::parse(&l, 0x080, &bytes, true),
        Err(Error::BadField { id: 0x080, field: "padding", value: 0x5A })
    );
    bytes[19] = 0;
    armbus_protocol::e2e::fill(0x080, &mut bytes);
    assert!(Message::parse(&l, 0x080, &bytes, true).is_ok());
}
