//! The committed `docs/armbus.dbc` is the generator's output, parses with an independent DBC parser
//! (`can-dbc`), and decodes the golden vectors through its parsed signals to the same physical values
//! as the protocol crate.

use armbus_protocol::wire::cycle::CycleRepr;
use armbus_protocol::wire::state::StateRepr;
use armbus_protocol::{BusKind, Layout, Message, NodeId};
use can_dbc::{ByteOrder, Dbc, MessageId, ValueType};

fn committed() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/armbus.dbc");
    std::fs::read_to_string(path).expect("docs/armbus.dbc")
}

#[test]
fn committed_dbc_matches_generator() {
    assert!(
        committed() == armbus_sim::reports::dbc::default_dbc(),
        "docs/armbus.dbc drifted from the generator: run `cargo run -p armbus-sim -- dbc > docs/armbus.dbc`"
    );
}

/// Decodes one signal from its parsed DBC definition, independently of the protocol crate.
fn decode(sig: &can_dbc::Signal, data: &[u8]) -> f64 {
    assert_eq!(sig.byte_order, ByteOrder::LittleEndian);
    let mut raw: u64 = 0;
    for k in 0..sig.size {
        let bit = sig.start_bit + k;
        if (data[(bit / 8) as usize] >> (bit % 8)) & 1 == 1 {
            raw |= 1 << k;
        }
    }
    let value = if sig.value_type == ValueType::Signed && (raw >> (sig.size - 1)) & 1 == 1 {
        raw as i64 - (1i64 << sig.size)
    } else {
        raw as i64
    };
    value as f64 * sig.factor + sig.offset
}

fn message(dbc: &Dbc, id: u16) -> &can_dbc::Message {
    dbc.messages.iter().find(|m| m.id == MessageId::Standard(id)).unwrap_or_else(|| panic!("no message {id:#x}"))
}

fn signal<'a>(m: &'a can_dbc::Message, name: &str) -> &'a can_dbc::Signal {
    m.signals.iter().find(|s| s.name == name).unwrap_or_else(|| panic!("no signal {name} in {}", m.name))
}

#[test]
fn independent_parser_decodes_golden_vectors_alike() {
    let text = committed();
    let dbc = Dbc::try_from(text.as_str()).expect("can-dbc parses docs/armbus.dbc");
    let fd = Layout::r2(BusKind::Fd { brs: true });
    let classic = Layout::r2(BusKind::Classic);
    // 7 state + 7 fault + 7 commands + 7 requests + 7 responses + 7 heartbeats + e-stop + FD cycle +
    // 3 classic cycle + broadcast command.
    assert_eq!(dbc.messages.len(), 6 * 7 + 1 + 1 + 3 + 1);

    // FD cycle frame (golden vector of tests/golden.rs).
    let cyc = [0x1E, 0x2A, 0x00, 0x01, 0x00, 0xFF, 0x00, 0x02, 0xFF, 0xFF, 0x00, 0x04, 0x00, 0x10, 0x00, 0xF0];
    let Message::Cycle { repr, .. } = Message::parse(&fd, 0x080, &cyc, true).unwrap() else { panic!() };
    let m = message(&dbc, 0x080);
    assert_eq!(m.size as usize, cyc.len());
    for j in fd.nodes() {
        let ours: f64 = fd.command_torque(j).decode(i32::from(repr.torques()[j.index()]));
        let theirs = decode(signal(m, &format!("TorqueCmd_J{}", j.get())), &cyc);
        assert_eq!(ours, theirs, "J{}", j.get());
    }
    assert_eq!(decode(signal(m, "Counter"), &cyc), 42.0);

    // Classic cycle frames from random torques.
    let torques: Vec<i16> = (0..7).map(|i| (i * 9001 - 30000) as i16).collect();
    for k in 0..classic.cycle_frames() {
        let t = &torques[3 * k..(3 * k + classic.torques_in_frame(k))];
        let msg = Message::Cycle { index: k as u8, repr: CycleRepr::new(7, t).unwrap() };
        let raw = msg.to_raw(&classic).unwrap();
        let m = message(&dbc, raw.raw_id() as u16);
        assert_eq!(m.size as usize, raw.payload().len());
        for (s, v) in t.iter().enumerate() {
            let j = NodeId::from_index(3 * k + s).unwrap();
            let ours: f64 = classic.command_torque(j).decode(i32::from(*v));
            assert_eq!(decode(signal(m, &format!("TorqueCmd_J{}", j.get())), raw.payload()), ours);
        }
    }

    // State frame golden vector and a sweep over every node with extreme values.
    let st = [0xF7, 0xAA, 0x00, 0x80, 0x01, 0xE0, 0x0F, 0x04];
    let m = message(&dbc, 0x103);
    assert_eq!(decode(signal(m, "Position_J3"), &st), 1.5);
    assert_eq!(decode(signal(m, "Velocity_J3"), &st), -0.25);
    assert_eq!(decode(signal(m, "Torque_J3"), &st), 2.0);
    assert_eq!(decode(signal(m, "State"), &st), 2.0);
    assert_eq!(decode(signal(m, "Limit"), &st), 1.0);
    assert_eq!(decode(signal(m, "Counter"), &st), 10.0);
    for j in fd.nodes() {
        for (p, v, t) in [(-(1 << 19), i16::MIN, -2048), ((1 << 19) - 1, i16::MAX, 2047), (12345, -7, -1)] {
            let repr = StateRepr {
                counter: 5,
                state: armbus_protocol::node::NodeState::Operational,
                limit: false,
                position_raw: p,
                velocity_raw: v,
                torque_raw: t,
            };
            let raw = Message::State(j, repr).to_raw(&fd).unwrap();
            let m = message(&dbc, raw.raw_id() as u16);
            let d = raw.payload();
            assert_eq!(decode(signal(m, &format!("Position_J{}", j.get())), d), repr.position_rad::<f64>());
            assert_eq!(decode(signal(m, &format!("Velocity_J{}", j.get())), d), repr.velocity_rad_s::<f64>());
            assert_eq!(
                decode(signal(m, &format!("Torque_J{}", j.get())), d),
                repr.torque_nm::<f64>(fd.measured_torque(j))
            );
        }
    }

    // Parameter request golden vector: write torque_limit = 2.5 N·m.
    let req = [0x02, 0x01, 0x00, 0x00, 0x00, 0x00, 0x20, 0x40];
    let m = message(&dbc, 0x281);
    assert_eq!(decode(signal(m, "Op"), &req), 2.0);
    assert_eq!(decode(signal(m, "Index"), &req), 1.0);
    assert_eq!(f32::from_bits(decode(signal(m, "Value"), &req) as u32), 2.5);
    // Fault golden vector.
    let m = message(&dbc, 0x182);
    assert_eq!(decode(signal(m, "Code"), &[0x01, 0x03, 0x03, 0x00]), 1.0);
    assert_eq!(decode(signal(m, "Detail"), &[0x01, 0x03, 0x03, 0x00]), 3.0);
}

#[test]
fn senders_and_value_tables_say_what_the_spec_says() {
    let text = committed();
    let dbc = Dbc::try_from(text.as_str()).expect("can-dbc parses docs/armbus.dbc");
    // §5.1: any node may send the emergency stop.
    let tx = dbc.message_transmitters.iter().find(|t| t.message_id == MessageId::Standard(0)).expect("BO_TX_BU_ 0");
    let mut want = vec!["Master".to_string()];
    want.extend((1..=7).map(|j| format!("Drive{j}")));
    assert_eq!(tx.transmitter, want);
    let table = |id: u16, sig: &str| -> Vec<(i64, String)> {
        dbc.value_descriptions
            .iter()
            .find_map(|v| match v {
                can_dbc::ValueDescription::Signal { message_id, name, value_descriptions }
                    if *message_id == MessageId::Standard(id) && name == sig =>
                {
                    Some(value_descriptions.iter().map(|d| (d.id, d.description.clone())).collect())
                }
                _ => None,
            })
            .unwrap_or_else(|| panic!("no value table for {id:#x} {sig}"))
    };
    // Reserved fields are declared, with 0 their only valid value.
    for id in [0x283u16, 0x303] {
        let r = message(&dbc, id).signals.iter().find(|s| s.name == "Reserved").expect("Reserved declared");
        let zero = |v: &can_dbc::NumericValue| match v {
            can_dbc::NumericValue::Uint(u) => *u == 0,
            can_dbc::NumericValue::Int(i) => *i == 0,
            can_dbc::NumericValue::Double(d) => *d == 0.0,
        };
        assert!(zero(&r.min) && zero(&r.max), "{:?} {:?}", r.min, r.max);
    }
    // Every enumeration has its table.
    assert_eq!(table(0x000, "Reason").len(), 4);
    assert_eq!(table(0x000, "Source").len(), 8);
    assert_eq!(table(0x283, "Op"), [(1, "read".to_string()), (2, "write".to_string())]);
    assert_eq!(table(0x303, "Status").len(), 5);
    // §5.2: a fault frame's code is never 0; a heartbeat's 0 is "none".
    assert!(table(0x183, "Code").iter().all(|(v, _)| *v != 0));
    assert_eq!(table(0x703, "Fault").first(), Some(&(0, "none".to_string())));
}
