//! The CiA 402 profile's part of `armbus fuzz` ([`crate::runs::fuzz::ProfileFuzz`]): the CANopen
//! decoders. In: random frames; out: what decoded, what re-encoded to other bytes.

use armbus_protocol::RawFrame;

/// The fuzz report's key of the frames the CANopen decoders accepted.
pub const DECODED_KEY: &str = "canopen_decoded";

/// One frame into the CANopen decoders on its identifier's low 11 bits (the payload's first 8
/// bytes): whether it decoded, and whether it re-encodes to other bytes (a bug).
pub fn canopen_input(f: &RawFrame) -> (bool, bool) {
    use armbus_protocol::canopen::{emcy::EmcyRepr, nmt, sdo, sync::SyncRepr, CobId, Function};
    let p = f.payload();
    let payload = p.get(..8).unwrap_or(p);
    let Some(cob) = CobId::classify((f.raw_id() & 0x7FF) as u16) else { return (false, false) };
    // An SDO's bytes past its size are not part of it: it must parse back to itself.
    let sdo = |ok: Option<bool>| ok.map_or((false, false), |same| (true, !same));
    let bytes = |b: Option<Vec<u8>>| b.map_or((false, false), |b| (true, b.as_slice() != payload));
    match cob.function {
        Function::Nmt => bytes(nmt::NmtRepr::parse(payload).map(|r| r.emit().to_vec())),
        Function::Sync => bytes(SyncRepr::parse(payload).map(|r| {
            let (b, n) = r.emit();
            b.get(..n).unwrap_or(&[]).to_vec()
        })),
        Function::Emcy => bytes(EmcyRepr::parse(payload).map(|r| r.emit().to_vec())),
        Function::SdoRx => sdo(sdo::SdoRequest::parse(payload).map(|r| sdo::SdoRequest::parse(&r.emit()) == Some(r))),
        Function::SdoTx => sdo(sdo::SdoResponse::parse(payload).map(|r| sdo::SdoResponse::parse(&r.emit()) == Some(r))),
        Function::Heartbeat => (nmt::parse_heartbeat(payload).is_some(), false),
        Function::Tpdo(_) | Function::Rpdo(_) => (false, false),
    }
}
