//! `armbus decode --profile cia402`: a candump log of a CANopen bus of CiA 402 drives → one line
//! per frame: NMT, SYNC, EMCY, SDO requests and responses (with the object's name where armbus
//! knows it, and abort codes), boot-up and heartbeats, and PDOs by the default mapping of
//! `docs/cia402.md` §7 (RPDO1 controlword + target torque; TPDO1 statusword + torque actual + mode
//! display; TPDO2 position + velocity actual); a PDO of another length is shown as its bytes. A
//! frame no CANopen decoder takes is reported as malformed; decoding never stops at a bad line.

use armbus_protocol::canopen::cia402::{objects::ALL, State};
use armbus_protocol::canopen::emcy::EmcyRepr;
use armbus_protocol::canopen::nmt::{parse_heartbeat, NmtRepr};
use armbus_protocol::canopen::sdo::{Address, SdoRequest, SdoResponse};
use armbus_protocol::canopen::sync::SyncRepr;
use armbus_protocol::canopen::{CobId, Function};

use crate::formats::candump::{decode_lines, LogFrame};

fn object(a: Address) -> String {
    ALL.iter()
        .find(|o| o.index == a.index && o.sub == a.sub)
        .map_or_else(|| format!("{:04X}.{}", a.index, a.sub), |o| format!("{:04X}.{} {}", a.index, a.sub, o.name))
}

fn le(b: &[u8]) -> u32 {
    let mut x = [0u8; 4];
    for (d, s) in x.iter_mut().zip(b) {
        *d = *s;
    }
    u32::from_le_bytes(x)
}

fn statusword(sw: u16) -> String {
    State::from_statusword(sw).map_or_else(|| format!("statusword {sw:#06x}"), |s| format!("{s:?} ({sw:#06x})"))
}

fn pdo(head: &str, k: u8, transmit: bool, node: u8, d: &[u8]) -> String {
    let what = if transmit { "TPDO" } else { "RPDO" };
    let s16 = |i: usize| d.get(i..i + 2).map_or(0, |b| le(b) as u16);
    let s32 = |i: usize| d.get(i..i + 4).map_or(0, le);
    match (transmit, k, d.len()) {
        (false, 1, 4) => {
            format!("{head} {what}1 node {node}: controlword {:#06x}, target torque {} ‰", s16(0), s16(2) as i16)
        }
        (true, 1, 5) => format!(
            "{head} {what}1 node {node}: {}, torque actual {} ‰, mode {}",
            statusword(s16(0)),
            s16(2) as i16,
            d.get(4).copied().unwrap_or(0) as i8
        ),
        (true, 2, 8) => {
            format!("{head} {what}2 node {node}: position {} inc, velocity {} inc/s", s32(0) as i32, s32(4) as i32)
        }
        _ => format!("{head} {what}{k} node {node}: {}", hex(d)),
    }
}

/// A value, with its hex form where that reads better (COB-IDs, mapping entries).
fn shown(v: u32) -> String {
    if v > 0xFFFF {
        format!("{v} ({v:#010x})")
    } else {
        format!("{v}")
    }
}

fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02X}")).collect::<Vec<_>>().join(" ")
}

/// One line for frame `f`.
pub fn describe(f: &LogFrame) -> String {
    let head = format!("({}) {:03X}", f.time, f.id);
    let bad = |why: &str| format!("{head} malformed: {why}");
    if f.extended || f.remote || f.id > 0x7FF || f.fd {
        return bad("not a CANopen frame (extended, remote or FD)");
    }
    let d = f.data.as_slice();
    let Some(cob) = CobId::classify(f.id as u16) else { return bad("outside the predefined connection set") };
    let n = cob.node;
    match cob.function {
        Function::Nmt => NmtRepr::parse(d).map_or_else(
            || bad("NMT"),
            |r| {
                let to = if r.node == 0 { "all nodes".to_string() } else { format!("node {}", r.node) };
                format!("{head} NMT {:?} {to}", r.command)
            },
        ),
        Function::Sync => SyncRepr::parse(d).map_or_else(
            || bad("SYNC"),
            |s| match s.counter {
                Some(c) => format!("{head} SYNC {c}"),
                None => format!("{head} SYNC"),
            },
        ),
        Function::Emcy => EmcyRepr::parse(d).map_or_else(
            || bad("EMCY"),
            |e| {
                if e.is_reset() {
                    format!("{head} EMCY node {n}: error reset")
                } else {
                    format!(
                        "{head} EMCY node {n}: code {:#06x}, error register {:#04x}",
                        e.error_code, e.error_register
                    )
                }
            },
        ),
        Function::SdoRx => match SdoRequest::parse(d) {
            Some(SdoRequest::Upload(a)) => format!("{head} SDO read node {n}: {}", object(a)),
            Some(SdoRequest::Download(a, v)) => {
                format!("{head} SDO write node {n}: {} = {} ({} bytes)", object(a), shown(v.value()), v.len)
            }
            Some(SdoRequest::Abort(a, c)) => {
                format!("{head} SDO abort by client node {n}: {} code {c:#010x}", object(a))
            }
            None => bad("SDO request"),
        },
        Function::SdoTx => match SdoResponse::parse(d) {
            Some(SdoResponse::Upload(a, v)) => {
                format!("{head} SDO value node {n}: {} = {}", object(a), shown(v.value()))
            }
            Some(SdoResponse::Download(a)) => format!("{head} SDO written node {n}: {}", object(a)),
            Some(SdoResponse::Abort(a, c)) => format!("{head} SDO abort node {n}: {} code {c:#010x}", object(a)),
            None => bad("SDO response"),
        },
        Function::Heartbeat => {
            parse_heartbeat(d).map_or_else(|| bad("heartbeat"), |s| format!("{head} heartbeat node {n}: {s:?}"))
        }
        Function::Tpdo(k) => pdo(&head, k, true, n, d),
        Function::Rpdo(k) => pdo(&head, k, false, n, d),
    }
}

/// Decodes a whole log: the text, the frames read, and the lines that did not decode.
pub fn decode_log(text: &str) -> (String, usize, usize) {
    decode_lines(text, |f| {
        let d = describe(f);
        let bad = d.contains("malformed");
        (d, bad)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_of_a_cia402_bus() {
        let log = "(0.1) can0 000#0105\n\
                   (0.2) can0 605#4000100000000000\n\
                   (0.3) can0 585#4300100092010200\n\
                   (0.4) can0 585#8041600002000106\n\
                   (0.5) can0 080#07\n\
                   (0.6) can0 185#37065EFE0A\n\
                   (0.7) can0 285#00000100F0FFFFFF\n\
                   (0.8) can0 205#0F00F401\n\
                   (0.9) can0 705#05\n\
                   (1.0) can0 085#3081110000000000\n\
                   (1.1) can0 000#01\n\
                   (1.2) can0 1FFFFFFF#00\n";
        let (out, n, bad) = decode_log(log);
        assert_eq!((n, bad), (12, 2), "{out}");
        let l: Vec<&str> = out.lines().collect();
        assert!(l[0].ends_with("NMT Start node 5"), "{out}");
        assert!(l[1].ends_with("SDO read node 5: 1000.0 device type"), "{out}");
        assert!(l[2].ends_with("SDO value node 5: 1000.0 device type = 131474 (0x00020192)"), "{out}");
        assert!(l[3].ends_with("SDO abort node 5: 6041.0 statusword code 0x06010002"), "{out}");
        assert!(l[4].ends_with("SYNC 7"), "{out}");
        assert!(l[5].contains("TPDO1 node 5: OperationEnabled (0x0637), torque actual -418 ‰, mode 10"), "{out}");
        assert!(l[6].contains("position 65536 inc, velocity -16 inc/s"), "{out}");
        assert!(l[7].contains("RPDO1 node 5: controlword 0x000f, target torque 500 ‰"), "{out}");
        assert!(l[8].ends_with("heartbeat node 5: Operational"), "{out}");
        assert!(l[9].contains("EMCY node 5: code 0x8130, error register 0x11"), "{out}");
        assert!(l[10].contains("malformed"), "{out}");
        assert!(l[11].contains("malformed"), "{out}");
    }
}
