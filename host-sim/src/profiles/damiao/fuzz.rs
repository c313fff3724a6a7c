//! The Damiao profile's part of `armbus fuzz` ([`crate::runs::fuzz::ProfileFuzz`]): its decoder
//! on the OpenArm bus's identifiers and its simulated motors. In: random frames; out: what decoded,
//! what re-encoded to other bytes, the motors' torques checked.

use armbus_protocol::RawFrame;

use crate::sim::rand::SplitMix64;

/// The fuzz report's key of the frames this profile's decoder accepted.
pub const DECODED_KEY: &str = "damiao_decoded";

/// The fuzz report's key of the frames into this profile's simulated motors.
pub const MOTOR_FRAMES_KEY: &str = "damiao_motor_frames";

/// The identifiers of the OpenArm arm's Damiao bus: the send ids, the reply ids, `0x7FF`.
pub fn damiao_ids() -> Vec<u16> {
    let mut v: Vec<u16> = armbus_protocol::damiao::OPENARM_V10.iter().flat_map(|m| [m.ids.send, m.ids.reply]).collect();
    v.push(armbus_protocol::damiao::register::REQUEST_ID);
    v
}

/// One frame into the Damiao profile's decoder, on identifier `id` (the frame's payload, its first
/// 8 bytes when longer, so that most reach the parsers): whether it decoded, and whether it
/// re-encodes to other bytes (a bug). Register requests that read, save or refresh ignore their
/// value bytes and are not compared.
pub fn damiao_input(id: u16, f: &RawFrame) -> (bool, bool) {
    use armbus_protocol::damiao::message::{DamiaoMessage, Expect};
    use armbus_protocol::damiao::register::RegisterOp;
    let motors: Vec<_> = armbus_protocol::damiao::OPENARM_V10.iter().map(|m| m.ids).collect();
    let p = f.payload();
    let payload = p.get(..8).unwrap_or(p);
    let Ok(m) = DamiaoMessage::parse(&motors, id, payload, Expect::Any) else { return (false, false) };
    let back: Option<[u8; 8]> = match m {
        DamiaoMessage::Mit { repr, .. } => repr.emit(id).ok(),
        DamiaoMessage::Special { command, .. } => Some(command.emit()),
        DamiaoMessage::Feedback { repr, .. } => Some(repr.emit()),
        DamiaoMessage::RegisterReply { repr, .. } => Some(repr.emit()),
        DamiaoMessage::RegisterRequest(r) if r.op == RegisterOp::Write => Some(r.emit()),
        DamiaoMessage::RegisterRequest(_) => return (true, false),
    };
    (true, back.map(|b| b.as_slice() != payload).unwrap_or(true))
}

/// `frames` random frames on the Damiao identifiers, 8 bytes (a fifth of them special frames, a
/// fifth register writes of random registers), into the simulated motors of the OpenArm bus,
/// 100 µs apart; after each, every motor's torque must be finite and within its ±`T_MAX`.
/// Returns the torques checked and the bad ones.
pub fn damiao_motors(rng: &mut SplitMix64, ids: &[u16], frames: u64) -> (u64, u64) {
    use armbus_protocol::damiao::register::{RegisterRequestRepr, RegisterValue};
    use armbus_protocol::damiao::special::SpecialCommand;
    let mut served = super::conformance::ServedMotors::new(&armbus_protocol::damiao::OPENARM_V10);
    let (mut checked, mut bad) = (0u64, 0u64);
    let mut out = Vec::new();
    for k in 0..frames {
        let x = rng.next_u64();
        let mut payload = x.to_le_bytes();
        let id = ids.get((x >> 56) as usize % ids.len()).copied().unwrap_or(0x7FF);
        match rng.next_u64() % 5 {
            0 => {
                let c = [
                    SpecialCommand::Enable,
                    SpecialCommand::Disable,
                    SpecialCommand::ClearError,
                    SpecialCommand::SetZero,
                ];
                payload = c.get((x % 4) as usize).copied().unwrap_or(SpecialCommand::Enable).emit();
            }
            1 => {
                let v = if x & 1 == 0 {
                    RegisterValue::U32((x >> 8) as u32)
                } else {
                    RegisterValue::F32(f32::from_bits((x >> 8) as u32))
                };
                payload = RegisterRequestRepr::write((x >> 40) as u16 % 9, (x >> 48) as u8 % 82, v).emit();
            }
            _ => {}
        }
        let id = if payload.get(2) == Some(&0x55) { 0x7FF } else { id };
        if let Some(f) = RawFrame::new_standard(id, &payload, false, false) {
            out.clear();
            served.receive(&f, &mut out);
        }
        served.advance((k + 1) * 100);
        for (m, _) in served.motors() {
            checked += 1;
            let t_max = m.scale().torque.max;
            let tau = m.held_torque_nm();
            bad += u64::from(!(tau.is_finite() && tau.abs() <= t_max));
        }
    }
    (checked, bad)
}
