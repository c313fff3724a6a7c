//! The CANopen frames against golden vectors from a stack nobody here wrote
//! (`tests/data/canopen/make_golden.py`: the PyPI `canopen` 2.3.0 on a python-can virtual bus): each
//! frame's COB-ID classifies, parses to the values the stack was given, and emits the same bytes;
//! arbitrary bytes never panic the decoders.

use armbus_protocol::canopen::cia402::{nm_to_permille, objects, State, PROFILE_402};
use armbus_protocol::canopen::emcy::EmcyRepr;
use armbus_protocol::canopen::nmt::{parse_heartbeat, NmtCommand, NmtRepr, NmtState};
use armbus_protocol::canopen::sdo::{abort, Address, Data, SdoRequest, SdoResponse};
use armbus_protocol::canopen::sync::SyncRepr;
use armbus_protocol::canopen::{CobId, Function};
use proptest::prelude::*;
use serde_json::Value;

fn golden() -> Vec<(String, u16, Vec<u8>)> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/canopen/golden.json")).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    v["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let hex = f["data"].as_str().unwrap();
            let data = (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect();
            (f["tag"].as_str().unwrap().to_string(), f["id"].as_u64().unwrap() as u16, data)
        })
        .collect()
}

fn at(index: u16) -> Address {
    Address { index, sub: 0 }
}

#[test]
fn every_golden_frame_parses_to_its_values_and_emits_its_bytes() {
    let frames = golden();
    assert_eq!(frames.len(), 27);
    let mut seen = std::collections::BTreeSet::new();
    for (tag, id, data) in &frames {
        let cob = CobId::classify(*id).unwrap_or_else(|| panic!("{tag}: {id:#x}"));
        assert_eq!(cob.raw(), Some(*id));
        seen.insert(format!("{:?}", cob.function));
        match cob.function {
            Function::SdoRx => {
                assert_eq!(cob.node, 5);
                let r = SdoRequest::parse(data).unwrap_or_else(|| panic!("{tag}: {data:02x?}"));
                assert_eq!(r.emit().to_vec(), *data, "{tag}");
            }
            Function::SdoTx => {
                let r = SdoResponse::parse(data).unwrap_or_else(|| panic!("{tag}: {data:02x?}"));
                assert_eq!(r.emit().to_vec(), *data, "{tag}");
            }
            Function::Nmt => {
                let r = NmtRepr::parse(data).unwrap();
                assert_eq!(r.emit().to_vec(), *data, "{tag}");
            }
            Function::Sync => {
                let r = SyncRepr::parse(data).unwrap();
                let (b, n) = r.emit();
                assert_eq!(b[..n].to_vec(), *data, "{tag}");
            }
            Function::Emcy => {
                let r = EmcyRepr::parse(data).unwrap();
                assert_eq!(r.emit().to_vec(), *data, "{tag}");
            }
            Function::Heartbeat => assert_eq!(parse_heartbeat(data), Some(NmtState::Operational), "{tag}"),
            other => panic!("{tag}: {other:?}"),
        }
    }
    assert_eq!(seen.len(), 6, "{seen:?}");
    // The values the stack was given.
    let find = |tag: &str, id: u16| {
        frames.iter().find(|f| f.0 == tag && f.1 == id).map(|f| f.2.clone()).unwrap_or_else(|| panic!("{tag}"))
    };
    let up = SdoResponse::parse(&find("sdo upload 0x1000", 0x585)).unwrap();
    let SdoResponse::Upload(a, d) = up else { panic!("{up:?}") };
    assert_eq!((a, d.len, d.value() as u16), (at(objects::DEVICE_TYPE.index), 4, PROFILE_402));
    let SdoResponse::Upload(_, sw) = SdoResponse::parse(&find("sdo upload 0x6041", 0x585)).unwrap() else { panic!() };
    assert_eq!((sw.len, State::from_statusword(sw.value() as u16)), (2, Some(State::SwitchOnDisabled)));
    assert_eq!(
        SdoRequest::parse(&find("sdo download 0x6040 = 0x000f (2 bytes)", 0x605)),
        Some(SdoRequest::Download(at(0x6040), Data::of(0x0F, 2)))
    );
    assert_eq!(
        SdoRequest::parse(&find("sdo download 0x6060 = 10 (1 byte)", 0x605)),
        Some(SdoRequest::Download(at(0x6060), Data::of(10, 1)))
    );
    let (torque, _) = nm_to_permille(-0.999, 2390, 3000).unwrap();
    assert_eq!(torque, -418);
    assert_eq!(
        SdoRequest::parse(&find("sdo download 0x6071 = -418 (2 bytes)", 0x605)),
        Some(SdoRequest::Download(at(0x6071), Data::of(u32::from(torque as u16), 2)))
    );
    assert_eq!(
        SdoRequest::parse(&find("sdo download 0x1006 = 2000 (4 bytes)", 0x605)),
        Some(SdoRequest::Download(at(0x1006), Data::of(2000, 4)))
    );
    assert_eq!(
        SdoResponse::parse(&find("sdo download 0x6040 = 0x000f (2 bytes)", 0x585)),
        Some(SdoResponse::Download(at(0x6040)))
    );
    assert_eq!(
        SdoResponse::parse(&find("sdo download 0x6041 refused (read only)", 0x585)),
        Some(SdoResponse::Abort(at(0x6041), abort::READ_ONLY))
    );
    assert_eq!(
        SdoResponse::parse(&find("sdo upload 0x2000 refused (no object)", 0x585)),
        Some(SdoResponse::Abort(at(0x2000), abort::NO_OBJECT))
    );
    for (tag, c, node) in [
        ("nmt OPERATIONAL node 5", NmtCommand::Start, 5),
        ("nmt STOPPED node 5", NmtCommand::Stop, 5),
        ("nmt PRE-OPERATIONAL node 5", NmtCommand::PreOperational, 5),
        ("nmt RESET node 5", NmtCommand::ResetNode, 5),
        ("nmt RESET COMMUNICATION node 5", NmtCommand::ResetCommunication, 5),
        ("nmt OPERATIONAL all", NmtCommand::Start, 0),
    ] {
        assert_eq!(NmtRepr::parse(&find(tag, 0)), Some(NmtRepr { command: c, node }), "{tag}");
    }
    assert_eq!(SyncRepr::parse(&find("sync", 0x80)), Some(SyncRepr { counter: None }));
    assert_eq!(SyncRepr::parse(&find("sync counter 7", 0x80)), Some(SyncRepr { counter: Some(7) }));
    let e = EmcyRepr::parse(&find("emcy 0x4210 register 0x09", 0x85)).unwrap();
    assert_eq!((e.error_code, e.error_register, e.manufacturer), (0x4210, 0x09, [1, 2, 3, 4, 5]));
    assert!(EmcyRepr::parse(&find("emcy reset", 0x85)).unwrap().is_reset());
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(id in 0u16..0x800, data in proptest::collection::vec(any::<u8>(), 0..=8)) {
        let _ = CobId::classify(id);
        if let Some(r) = SdoRequest::parse(&data) {
            prop_assert_eq!(SdoRequest::parse(&r.emit()), Some(r));
        }
        if let Some(r) = SdoResponse::parse(&data) {
            prop_assert_eq!(SdoResponse::parse(&r.emit()), Some(r));
        }
        if let Some(r) = NmtRepr::parse(&data) {
            prop_assert_eq!(r.emit().to_vec(), data.clone());
        }
        if let Some(r) = EmcyRepr::parse(&data) {
            prop_assert_eq!(r.emit().to_vec(), data.clone());
        }
        if let Some(r) = SyncRepr::parse(&data) {
            let (b, n) = r.emit();
            prop_assert_eq!(b[..n].to_vec(), data.clone());
        }
        let _ = parse_heartbeat(&data);
        if let [a, b] = data[..] {
            let _ = State::from_statusword(u16::from_le_bytes([a, b]));
        }
    }
}
