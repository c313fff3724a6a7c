//! `armbus decode`: a candump log (`candump -L`, or `armbus demo`'s `bus.log`) → one readable line
//! per frame, decoded by the protocol crate (SI units).
//!
//! Accepted lines: `(t) iface ID#DATA` (classic), `(t) iface ID##FDATA` (CAN FD, F = flags nibble),
//! `(t) iface ID#R` (remote). Anything else, and every frame the protocol refuses, is reported as
//! such: decoding never stops at a bad line.

use std::fmt::Write as _;

use crate::Error;
use armbus_protocol::{Layout, Message, NodeId, RawFrame};

/// One candump log line.
pub fn candump_line(t_us: u64, iface: &str, f: &RawFrame) -> String {
    let mut s = format!("({}.{:06}) {iface} {:03X}", t_us / 1_000_000, t_us % 1_000_000, f.raw_id());
    if f.fd() {
        let _ = write!(s, "##{}", if f.brs() { 1 } else { 0 });
    } else {
        s.push('#');
    }
    for b in f.payload() {
        let _ = write!(s, "{b:02X}");
    }
    s
}

/// A parsed log line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogFrame {
    /// Time stamp as written.
    pub time: String,
    /// Interface.
    pub iface: String,
    /// Identifier.
    pub id: u32,
    /// 29-bit identifier (more than 3 hex digits).
    pub extended: bool,
    /// CAN FD.
    pub fd: bool,
    /// Bit-rate switch (FD flag bit 0).
    pub brs: bool,
    /// Remote frame.
    pub remote: bool,
    /// Payload.
    pub data: Vec<u8>,
}

/// Parses one candump log line.
pub fn parse_line(line: &str) -> Result<LogFrame, Error> {
    let mut it = line.split_whitespace();
    let (Some(time), Some(iface), Some(frame)) = (it.next(), it.next(), it.next()) else {
        return Err(Error::invalid("candump line", "expected `(time) iface frame`"));
    };
    let time = time.trim_start_matches('(').trim_end_matches(')').to_string();
    let (id_s, rest) = frame.split_once('#').ok_or_else(|| Error::invalid("candump line", "no `#` in the frame"))?;
    let id = u32::from_str_radix(id_s, 16)
        .map_err(|e| Error::invalid("candump line", format!("identifier `{id_s}`: {e}")))?;
    let extended = id_s.len() > 3;
    let (fd, brs, remote, hex) = if let Some(fdrest) = rest.strip_prefix('#') {
        let mut chars = fdrest.chars();
        let flags = chars
            .next()
            .and_then(|c| c.to_digit(16))
            .ok_or_else(|| Error::invalid("candump line", "FD frame without a flags digit"))?;
        (true, flags & 1 == 1, false, chars.as_str().to_string())
    } else if rest.starts_with('R') {
        (false, false, true, String::new())
    } else {
        (false, false, false, rest.to_string())
    };
    if hex.len() % 2 != 0 {
        return Err(Error::invalid("candump line", "odd number of hex digits"));
    }
    let data = (0..hex.len())
        .step_by(2)
        .map(|i| {
            u8::from_str_radix(hex.get(i..i + 2).unwrap_or("zz"), 16)
                .map_err(|e| Error::invalid("candump line", format!("data: {e}")))
        })
        .collect::<Result<Vec<u8>, Error>>()?;
    Ok(LogFrame { time, iface: iface.to_string(), id, extended, fd, brs, remote, data })
}

fn node_torque(layout: &Layout, j: usize, raw: i16) -> f64 {
    NodeId::new(j as u8 + 1).map(|n| layout.command_torque(n).decode::<f64>(i32::from(raw))).unwrap_or(f64::NAN)
}

/// One decoded line.
pub fn describe(layout: &Layout, f: &LogFrame) -> String {
    let mut s = format!("{} {:03X} ", f.time, f.id);
    if let Some((m, t, flags)) = marker(f) {
        let _ = write!(s, "lockstep marker {} t={t} µs flags={flags} (simulator only, not protocol)", m.name());
        return s;
    }
    if f.extended || f.remote {
        s.push_str("malformed: extended or remote frame (§10)");
        return s;
    }
    let msg = match Message::parse(layout, f.id as u16, &f.data, f.fd) {
        Ok(m) => m,
        Err(e) => {
            let _ = write!(s, "malformed: {e}");
            return s;
        }
    };
    match msg {
        Message::Cycle { index, repr } => {
            let first = layout.frame_joints(usize::from(index)).start;
            let t: Vec<String> = repr
                .torques()
                .iter()
                .enumerate()
                .map(|(k, r)| format!("J{}={:.4}", first + k + 1, node_torque(layout, first + k, *r)))
                .collect();
            let _ = write!(s, "cycle[{index}] counter={} torque_nm {}", repr.counter, t.join(" "));
            let d = frame_dampings(layout, usize::from(index), repr.dampings());
            if !d.is_empty() {
                let d: Vec<String> = d.iter().map(|(j, v)| format!("J{}={v}", j + 1)).collect();
                let _ = write!(s, " damping_nm_s_rad {}", d.join(" "));
            }
        }
        Message::State(n, st) => {
            let tq = st.torque_nm::<f64>(layout.measured_torque(n));
            let _ = write!(
                s,
                "state J{} counter={} cycle={} {:?}{} q={:.6} rad qd={:.5} rad/s tau={:.4} N·m",
                n.get(),
                st.counter & 0x0F,
                st.counter,
                st.state,
                if st.limit { " LIMIT" } else { "" },
                st.position_rad::<f64>(),
                st.velocity_rad_s::<f64>(),
                tq
            );
        }
        Message::Fault(n, fr) => {
            let _ = write!(s, "fault J{} {} -> {:?} detail={}", n.get(), fr.code.name(), fr.state, fr.detail);
        }
        Message::Heartbeat(n, hb) => {
            let _ = write!(s, "heartbeat J{} {:?} fault={}", n.get(), hb.state, hb.fault.name());
        }
        Message::NodeCommand(t, c) => {
            let _ = write!(s, "command {:?} -> {t:?}", c);
        }
        Message::ParamRequest(n, r) => {
            let _ = write!(s, "param request J{} {:?} index=0x{:02X} value=0x{:08X}", n.get(), r.op, r.index, r.value);
        }
        Message::ParamResponse(n, r) => {
            let _ = write!(
                s,
                "param response J{} {:?} index=0x{:02X} {:?} value=0x{:08X}",
                n.get(),
                r.op,
                r.index,
                r.status,
                r.value
            );
        }
        Message::EmergencyStop(e) => {
            let _ = write!(s, "EMERGENCY STOP {:?} source={}", e.reason, e.source);
        }
    }
    s
}

/// The damping codes of cycle frame `index`, decoded: `(joint index, N·m·s/rad)`.
pub fn frame_dampings(layout: &Layout, index: usize, raw: &[u8]) -> Vec<(usize, f64)> {
    layout
        .frame_damping_joints(index)
        .zip(raw)
        .filter_map(|(j, r)| {
            let f = NodeId::from_index(j).and_then(|n| layout.command_damping(n))?;
            Some((j, f.decode::<f64>(i32::from(*r))))
        })
        .collect()
}

/// The torque commands a cycle frame carries: `(joint index, N·m)`; empty for any other frame.
pub fn cycle_torques(layout: &Layout, f: &armbus_protocol::RawFrame) -> Vec<(usize, f64)> {
    let Ok(Message::Cycle { index, repr }) = Message::from_fd_frame(layout, f) else { return Vec::new() };
    let first = layout.frame_joints(usize::from(index)).start;
    repr.torques()
        .iter()
        .enumerate()
        .filter_map(|(k, raw)| {
            let n = NodeId::new((first + k + 1) as u8)?;
            Some((first + k, layout.command_torque(n).decode::<f64>(i32::from(*raw))))
        })
        .collect()
}

/// A lockstep marker of `armbus sim`/`armbus control` ([`crate::bus::lockstep`]).
pub fn marker(f: &LogFrame) -> Option<(crate::formats::marker::Marker, u64, u8)> {
    use armbus_protocol::FdFrame as _;
    if !f.extended || f.fd || f.remote {
        return None;
    }
    let id = embedded_can::ExtendedId::new(f.id)?;
    let raw = armbus_protocol::RawFrame::new_frame(embedded_can::Id::Extended(id), &f.data, false, false)?;
    crate::formats::marker::Marker::parse(&raw)
}

/// A frame as the DBC file names it: message name and `(signal, physical value)` pairs, from the
/// protocol crate's own decoding (so that an independent DBC decoder can be compared with it).
/// `None` for malformed frames and markers.
pub fn signals(layout: &Layout, f: &LogFrame) -> Option<(String, Vec<(String, f64)>)> {
    if f.extended || f.remote {
        return None;
    }
    let msg = Message::parse(layout, f.id as u16, &f.data, f.fd).ok()?;
    let crc = f64::from(*f.data.first().unwrap_or(&0));
    let v = |name: &str, x: f64| (name.to_string(), x);
    Some(match msg {
        Message::Cycle { index, repr } => {
            let name = if f.fd { "CycleFd".to_string() } else { format!("Cycle{index}") };
            let first = layout.frame_joints(usize::from(index)).start;
            let mut sig = vec![v("Crc", crc), v("Counter", f64::from(repr.counter))];
            for (k, r) in repr.torques().iter().enumerate() {
                sig.push(v(&format!("TorqueCmd_J{}", first + k + 1), node_torque(layout, first + k, *r)));
            }
            for (j, d) in frame_dampings(layout, usize::from(index), repr.dampings()) {
                sig.push(v(&format!("DampingCmd_J{}", j + 1), d));
            }
            (name, sig)
        }
        Message::State(n, st) => {
            let j = n.get();
            let sig = vec![
                v("Crc", crc),
                v("Counter", f64::from(st.counter & 0x0F)),
                v("State", f64::from(st.state as u8)),
                v("Limit", f64::from(u8::from(st.limit))),
                v(&format!("Position_J{j}"), st.position_rad::<f64>()),
                v(&format!("Velocity_J{j}"), st.velocity_rad_s::<f64>()),
                v(&format!("Torque_J{j}"), st.torque_nm::<f64>(layout.measured_torque(n))),
            ];
            (format!("State{j}"), sig)
        }
        Message::Fault(n, fr) => (
            format!("Fault{}", n.get()),
            vec![
                v("Code", f64::from(fr.code as u8)),
                v("State", f64::from(fr.state as u8)),
                v("Detail", f64::from(fr.detail)),
            ],
        ),
        Message::Heartbeat(n, hb) => (
            format!("Heartbeat{}", n.get()),
            vec![v("State", f64::from(hb.state as u8)), v("Fault", f64::from(hb.fault as u8))],
        ),
        Message::NodeCommand(t, c) => {
            let name = match t {
                armbus_protocol::Target::All => "NodeCommandAll".to_string(),
                armbus_protocol::Target::Node(n) => format!("NodeCommand{}", n.get()),
            };
            (name, vec![v("Command", f64::from(c as u8))])
        }
        Message::ParamRequest(n, r) => (
            format!("ParamRequest{}", n.get()),
            // Reserved: declared in the DBC with 0 its only value; a frame with another does not decode.
            vec![
                v("Op", f64::from(r.op as u8)),
                v("Index", f64::from(r.index)),
                v("Reserved", 0.0),
                v("Value", f64::from(r.value)),
            ],
        ),
        Message::ParamResponse(n, r) => (
            format!("ParamResponse{}", n.get()),
            vec![
                v("Op", f64::from(r.op as u8)),
                v("Index", f64::from(r.index)),
                v("Status", f64::from(r.status as u8)),
                v("Reserved", 0.0),
                v("Value", f64::from(r.value)),
            ],
        ),
        Message::EmergencyStop(e) => (
            "EmergencyStop".to_string(),
            vec![v("Reason", f64::from(e.reason as u8)), v("Source", f64::from(e.source))],
        ),
    })
}

/// The log as JSON lines, one per line of the log that holds a frame: `line` (1-based), `id`,
/// `message` and `signals` with the DBC's names (for comparing with a DBC decoder); a line that is
/// not a candump line, or a frame the protocol refuses, gets `message: null`, empty `signals` and
/// `error`. Returns the text, the frames and the bad lines (as [`decode_log`]).
pub fn decode_log_json(layout: &Layout, text: &str) -> (String, usize, usize) {
    let mut out = String::new();
    let (mut n, mut bad) = (0, 0);
    let mut refuse = |out: &mut String, k: usize, id: Option<u32>, error: String| {
        bad += 1;
        let v = serde_json::json!({"line": k + 1, "id": id, "message": null, "signals": {}, "error": error});
        let _ = writeln!(out, "{v}");
    };
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f = match parse_line(line) {
            Ok(f) => f,
            Err(e) => {
                refuse(&mut out, k, None, format!("not a candump log line ({e})"));
                continue;
            }
        };
        n += 1;
        match signals(layout, &f) {
            Some((name, sig)) => {
                let map: serde_json::Map<String, serde_json::Value> =
                    sig.into_iter().map(|(n, x)| (n, serde_json::json!(x))).collect();
                let _ = writeln!(
                    out,
                    "{}",
                    serde_json::json!({"line": k + 1, "id": f.id, "message": name, "signals": map})
                );
            }
            None if marker(&f).is_some() => {}
            None => refuse(&mut out, k, Some(f.id), describe(layout, &f)),
        }
    }
    (out, n, bad)
}

/// Decodes a whole log: `(text, frames, malformed or unreadable lines)`.
pub fn decode_log(layout: &Layout, text: &str) -> (String, usize, usize) {
    decode_lines(text, |f| {
        let d = describe(layout, f);
        let bad = d.contains("malformed") && marker(f).is_none();
        (d, bad)
    })
}

/// Every line of a candump log through `describe` (its line, and whether the frame is malformed):
/// `(text, frames, malformed or unreadable lines)`. A line that is not a candump line is reported
/// and counted; decoding never stops.
pub fn decode_lines(text: &str, describe: impl Fn(&LogFrame) -> (String, bool)) -> (String, usize, usize) {
    let mut out = String::new();
    let (mut n, mut bad) = (0, 0);
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match parse_line(line) {
            Ok(f) => {
                let (d, malformed) = describe(&f);
                bad += usize::from(malformed);
                n += 1;
                out.push_str(&d);
                out.push('\n');
            }
            Err(e) => {
                bad += 1;
                let _ = writeln!(out, "line {}: not a candump log line ({e}): {line}", k + 1);
            }
        }
    }
    (out, n, bad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use armbus_protocol::BusKind;

    #[test]
    fn parses_candump_lines() {
        let f = parse_line("(1436509052.249713) vcan0 044#2A366C2BBA").unwrap();
        assert_eq!((f.id, f.fd, f.data.len()), (0x44, false, 5));
        let f = parse_line("(0.009800) vcan0 080##1192000").unwrap();
        assert_eq!((f.id, f.fd, f.brs, f.data), (0x80, true, true, vec![0x19, 0x20, 0x00]));
        assert!(parse_line("(0.1) vcan0 12345678#R").unwrap().remote);
        assert!(parse_line("garbage").is_err());
        assert!(parse_line("(0) vcan0 1G0#00").is_err());
        assert!(parse_line("(0) vcan0 100#0").is_err());
    }

    #[test]
    fn decodes_and_flags() {
        let l = Layout::r2(BusKind::Fd { brs: true });
        let log = "(0.000000) vcan0 701#0000\n(0.1) vcan0 701#FF00\nnonsense\n(0.2) vcan0 000#0100\n";
        let (text, n, bad) = decode_log(&l, log);
        assert_eq!((n, bad), (3, 2), "{text}");
        assert!(text.contains("heartbeat J1 Boot fault=none"), "{text}");
        assert!(text.contains("EMERGENCY STOP Operator source=0"), "{text}");
        assert!(text.contains("malformed"), "{text}");
    }
}
