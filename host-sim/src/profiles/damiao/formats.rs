//! `armbus decode --profile damiao`: a candump log of a Damiao bus (the OpenArm arm's motors) → one
//! readable line per frame (SI units, `docs/damiao.md`). A frame the profile refuses is reported
//! as such; decoding never stops at a bad line.

use std::fmt::Write as _;

use armbus_protocol::damiao::feedback::FeedbackRepr;
use armbus_protocol::damiao::message::{DamiaoMessage, Expect, MotorIds};
use armbus_protocol::damiao::motor::MitScale;
use armbus_protocol::damiao::register::{RegisterOp, RegisterValue};
use armbus_protocol::damiao::Motor;

use crate::formats::candump::{decode_lines, LogFrame};

fn value(v: RegisterValue) -> String {
    match v {
        RegisterValue::U32(x) => format!("{x}"),
        RegisterValue::F32(x) => format!("{x}"),
    }
}

/// One line for frame `f` of a bus with `motors` (motor `k` of the table is named `M{k+1}`).
pub fn describe(motors: &[Motor], f: &LogFrame) -> String {
    let head = format!("({}) {:03X}", f.time, f.id);
    if f.extended || f.remote || f.id > 0x7FF {
        return format!("{head} malformed: not a Damiao frame (extended or remote)");
    }
    let ids: Vec<MotorIds> = motors.iter().map(|m| m.ids).collect();
    let name = |k: usize| motors.get(k).map_or_else(|| "M?".to_string(), |m| format!("M{} {}", k + 1, m.kind.name()));
    let scale = |k: usize| motors.get(k).map(|m| MitScale::of(m.kind));
    match DamiaoMessage::parse(&ids, f.id as u16, &f.data, Expect::Any) {
        Err(e) => format!("{head} malformed: {e}"),
        Ok(DamiaoMessage::Mit { motor, repr }) => {
            let mut s = format!("{head} mit {}:", name(motor));
            if let Some(sc) = scale(motor) {
                let c = repr.decode::<f64>(&sc);
                let _ = write!(
                    s,
                    " p {:.4} rad, v {:.4} rad/s, kp {:.3} N·m/rad, kd {:.4} N·m·s/rad, τ {:.4} N·m",
                    c.position_rad, c.velocity_rad_s, c.kp_nm_rad, c.kd_nm_s_rad, c.torque_nm
                );
            }
            s
        }
        Ok(DamiaoMessage::Special { motor, command }) => format!("{head} {command:?} {}", name(motor)),
        Ok(DamiaoMessage::RegisterRequest(r)) => match r.op {
            RegisterOp::Write => format!(
                "{head} register write to {:#04x}: rid {} = {}",
                r.motor,
                r.rid,
                r.value.map(value).unwrap_or_default()
            ),
            RegisterOp::Read => format!("{head} register read of {:#04x}: rid {}", r.motor, r.rid),
            op => format!("{head} register {op:?} of {:#04x}", r.motor),
        },
        Ok(DamiaoMessage::RegisterReply { motor, repr }) => {
            format!("{head} register reply {}: rid {} = {}", name(motor), repr.rid, value(repr.value))
        }
        Ok(DamiaoMessage::Feedback { motor, repr }) => feedback(&head, &name(motor), scale(motor), &repr),
    }
}

fn feedback(head: &str, name: &str, scale: Option<MitScale>, r: &FeedbackRepr) -> String {
    let status = r.status().map_or_else(|| format!("unassigned status {:#x}", r.status_raw), |s| format!("{s:?}"));
    let mut s = format!("{head} state {name}: {status}");
    if let Some(sc) = scale {
        let v = r.decode::<f64>(&sc);
        let _ = write!(s, ", p {:.4} rad, v {:.4} rad/s, τ {:.4} N·m", v.position_rad, v.velocity_rad_s, v.torque_nm);
    }
    let _ = write!(s, ", MOS {} °C, rotor {} °C", r.t_mos_c, r.t_rotor_c);
    s
}

/// Decodes a whole log: the text, the frames read, and the lines that did not decode.
pub fn decode_log(motors: &[Motor], text: &str) -> (String, usize, usize) {
    decode_lines(text, |f| {
        let d = describe(motors, f);
        let bad = d.contains("malformed");
        (d, bad)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use armbus_protocol::damiao::OPENARM_V10;

    #[test]
    fn a_log_of_the_openarm_bus() {
        let log = "(0.000100) can0 7FF#0300331500000000\n\
                   (0.000200) can0 013#0300331500004841\n\
                   (0.000300) can0 005#FFFFFFFFFFFFFFFC\n\
                   (0.000400) can0 005#7FFF7FF0003339FF\n\
                   (0.000500) can0 015#15800007FFA002\n\
                   (0.000600) can0 015#1580007FFA001F21\n\
                   (0.000700) can0 009#0000000000000000\n";
        let (out, n, bad) = decode_log(&OPENARM_V10, log);
        assert_eq!((n, bad), (7, 2), "{out}");
        let lines: Vec<&str> = out.lines().collect();
        assert!(lines[0].contains("register read of 0x03: rid 21"), "{out}");
        assert!(lines[1].contains("register reply M3 DM4340: rid 21 = 12.5"), "{out}");
        assert!(lines[2].contains("Enable M5 DM4310"), "{out}");
        assert!(lines[3].contains("kd 1.0000 N·m·s/rad, τ 2.4982 N·m"), "{out}");
        assert!(lines[4].contains("malformed"), "{out}");
        assert!(lines[5].contains("state M5 DM4310: Enabled") && lines[5].contains("MOS 31 °C"), "{out}");
        assert!(lines[6].contains("malformed"), "{out}");
    }
}
