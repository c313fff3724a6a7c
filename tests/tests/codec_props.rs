//! Property tests of the codecs: every `Repr` survives encode → decode; arbitrary bytes under
//! arbitrary identifiers never make a decoder panic; encoding saturates and refuses non-finite
//! values; conversion through any `embedded_can::Frame` implementor is lossless.

use armbus_protocol::e2e::SequenceChecker;
use armbus_protocol::fixed::Fixed;
use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::params::ParamStatus;
use armbus_protocol::wire::acyclic::{EmergencyStopRepr, FaultRepr, HeartbeatRepr, StopReason};
use armbus_protocol::wire::cycle::CycleRepr;
use armbus_protocol::wire::param::{ParamOp, ParamRequestRepr, ParamResponseRepr};
use armbus_protocol::wire::state::StateRepr;
use armbus_protocol::{BusKind, Error, FdFrame, Layout, Message, NodeId, RawFrame, Target};
use embedded_can::{Frame, Id, StandardId};
use proptest::prelude::*;

fn kind() -> impl Strategy<Value = BusKind> {
    prop_oneof![Just(BusKind::Classic), Just(BusKind::Fd { brs: false }), Just(BusKind::Fd { brs: true })]
}

fn layout() -> impl Strategy<Value = Layout> {
    (kind(), prop::collection::vec(-16i8..=0, 1..=31)).prop_map(|(k, e)| Layout::new(k, &e).unwrap())
}

fn node_state() -> impl Strategy<Value = NodeState> {
    (0u8..5).prop_map(|v| NodeState::from_raw(v).unwrap())
}

fn message(l: Layout) -> impl Strategy<Value = (Layout, Message)> {
    let joints = l.joints() as u8;
    let node = (1..=joints).prop_map(|i| NodeId::new(i).unwrap());
    let frames = l.cycle_frames();
    let cycle = (0..frames, any::<u8>(), prop::collection::vec(any::<i16>(), 31)).prop_map(move |(k, c, t)| {
        let m = l.torques_in_frame(k);
        Message::Cycle { index: k as u8, repr: CycleRepr::new(c, &t[..m]).unwrap() }
    });
    let state =
        (node.clone(), 0u8..16, node_state(), any::<bool>(), -(1i32 << 19)..(1i32 << 19), any::<i16>(), -2048i16..2048)
            .prop_map(|(n, counter, state, limit, p, v, t)| {
                Message::State(n, StateRepr { counter, state, limit, position_raw: p, velocity_raw: v, torque_raw: t })
            });
    let estop = (1u8..=4, 0u8..=31).prop_map(|(r, s)| {
        Message::EmergencyStop(EmergencyStopRepr { reason: StopReason::from_raw(r).unwrap(), source: s })
    });
    let hb = (node.clone(), node_state(), 0u8..=11).prop_map(|(n, s, f)| {
        Message::Heartbeat(n, HeartbeatRepr { state: s, fault: FaultCode::from_raw(f).unwrap() })
    });
    let fault = (node.clone(), node_state(), 1u8..=11, any::<u16>()).prop_map(|(n, s, f, d)| {
        Message::Fault(n, FaultRepr { code: FaultCode::from_raw(f).unwrap(), state: s, detail: d })
    });
    let cmd = (prop::option::of(node.clone()), 1u8..=5).prop_map(|(n, c)| {
        Message::NodeCommand(n.map_or(Target::All, Target::Node), NodeCommand::from_raw(c).unwrap())
    });
    let req = (node.clone(), 1u8..=2, any::<u8>(), any::<u32>()).prop_map(|(n, op, index, value)| {
        Message::ParamRequest(n, ParamRequestRepr { op: ParamOp::from_raw(op).unwrap(), index, value })
    });
    let resp = (node, 1u8..=2, any::<u8>(), 0u8..=4, any::<u32>()).prop_map(|(n, op, index, st, value)| {
        Message::ParamResponse(
            n,
            ParamResponseRepr {
                op: ParamOp::from_raw(op).unwrap(),
                index,
                status: ParamStatus::from_raw(st).unwrap(),
                value,
            },
        )
    });
    prop_oneof![cycle, state, estop, hb, fault, cmd, req, resp].prop_map(move |m| (l, m))
}

fn any_message() -> impl Strategy<Value = (Layout, Message)> {
    layout().prop_flat_map(message)
}

/// A minimal third-party classic frame type, to show the conversion is generic.
#[derive(Debug, Clone, PartialEq)]
struct OtherFrame {
    id: Id,
    data: Vec<u8>,
    remote: bool,
}

impl Frame for OtherFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        (data.len() <= 8).then(|| Self { id: id.into(), data: data.to_vec(), remote: false })
    }
    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= 8).then(|| Self { id: id.into(), data: vec![0; dlc], remote: true })
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        self.remote
    }
    fn id(&self) -> Id {
        self.id
    }
    fn dlc(&self) -> usize {
        self.data.len()
    }
    fn data(&self) -> &[u8] {
        &self.data
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, max_global_rejects: 50_000, ..ProptestConfig::default() })]

    #[test]
    fn round_trip((l, m) in any_message()) {
        let raw = m.to_raw(&l).unwrap();
        let back = Message::from_fd_frame(&l, &raw).unwrap();
        prop_assert_eq!(back, m);
        let mut buf = [0u8; 64];
        let len = m.emit(&l, &mut buf).unwrap();
        prop_assert_eq!(Message::parse(&l, raw.raw_id() as u16, &buf[..len], raw.fd()).unwrap(), m);
        if !m.is_fd_on(&l) {
            let f: OtherFrame = m.to_frame(&l).unwrap();
            prop_assert_eq!(Message::from_frame(&l, &f).unwrap(), m);
        } else {
            let ok = matches!(m.to_frame::<OtherFrame>(&l), Err(Error::WrongFormat { .. }));
            prop_assert!(ok, "FD frame converted to a classic frame");
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(
        l in layout(),
        id in 0u16..0x800,
        data in prop::collection::vec(any::<u8>(), 0..=64),
        fd in any::<bool>(),
    ) {
        if let Ok(m) = Message::parse(&l, id, &data, fd) {
            // Whatever decodes re-encodes to the very same bytes.
            let mut buf = [0u8; 64];
            let len = m.emit(&l, &mut buf).unwrap();
            prop_assert_eq!(&buf[..len], &data[..]);
        }
    }

    #[test]
    fn single_bit_errors_in_cyclic_frames_are_caught((l, m) in any_message(), bit in 0usize..512) {
        prop_assume!(matches!(m, Message::Cycle { .. } | Message::State(..)));
        let raw = m.to_raw(&l).unwrap();
        let mut data = raw.payload().to_vec();
        let bit = bit % (data.len() * 8);
        data[bit / 8] ^= 1 << (bit % 8);
        let parsed = Message::parse(&l, raw.raw_id() as u16, &data, raw.fd());
        let ok = match (&m, parsed) {
            (_, Err(Error::BadCrc { .. })) => true,
            // A state frame's CRC covers the SYNC counter it answers, which a stateless decoder
            // recovers from 16 candidates (`docs/protocol.md` §4): a corrupted frame may match
            // another candidate, but never its own cycle, so every receiver that knows its
            // cycle (the master) rejects it.
            (Message::State(_, sent), Ok(Message::State(_, got))) => got.counter != sent.counter,
            _ => false,
        };
        prop_assert!(ok, "bit error not caught");
    }

    #[test]
    fn encode_saturates_and_refuses_non_finite(exp in -16i8..=0, v in any::<f64>()) {
        let f = Fixed::new(armbus_protocol::wire::cycle::torque_field(0), exp);
        match f.encode(v, "torque") {
            Err(e) => {
                prop_assert!(!v.is_finite());
                prop_assert_eq!(e, Error::NonFinite { field: "torque" });
            }
            Ok(enc) => {
                let back: f64 = f.decode(enc.raw);
                if enc.saturated {
                    prop_assert!(v > f.max() || v < f.min());
                    prop_assert!(back == f.max() || back == f.min());
                } else {
                    prop_assert!((back - v).abs() <= f.lsb() / 2.0);
                }
            }
        }
    }

    #[test]
    fn counter_checker_accepts_exactly_the_next(start in any::<u8>(), step in 0u8..=255) {
        let mut s = SequenceChecker::new_u8(0);
        s.check(1, start).unwrap();
        let r = s.check(1, start.wrapping_add(step));
        match step {
            0 => prop_assert_eq!(r, Err(Error::CounterRepeated { id: 1, counter: start })),
            1 => prop_assert!(r.is_ok()),
            // Behind the last (an old frame): stale, and the sequence is kept.
            129..=255 => {
                prop_assert_eq!(r, Err(Error::Stale { id: 1, expected: start.wrapping_add(1), received: start.wrapping_add(step) }));
                prop_assert!(s.check(1, start.wrapping_add(1)).is_ok());
            }
            _ => prop_assert_eq!(r, Err(Error::CounterJump { id: 1, expected: start.wrapping_add(1), received: start.wrapping_add(step) })),
        }
    }
}

#[test]
fn extended_and_remote_frames_are_refused() {
    let l = Layout::r2(BusKind::Classic);
    let ext = OtherFrame::new(embedded_can::ExtendedId::new(0x101).unwrap(), &[0; 8]).unwrap();
    assert_eq!(Message::from_frame(&l, &ext), Err(Error::ExtendedId { id: 0x101 }));
    let rtr = OtherFrame::new_remote(StandardId::new(0x101).unwrap(), 8).unwrap();
    assert_eq!(Message::from_frame(&l, &rtr), Err(Error::RemoteFrame { id: 0x101 }));
    let f = RawFrame::new_frame(Id::Standard(StandardId::new(0x080).unwrap()), &[0; 13], true, true);
    assert!(f.is_none(), "13 bytes is no FD length");
}
