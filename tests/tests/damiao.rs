//! The Damiao MIT frames against golden vectors computed by a client nobody here wrote
//! (`tests/data/damiao/make_golden.py`: `damiao-motor` 1.0.6 from PyPI), byte for byte and bit for
//! bit in f64; f32 (the MCU) within one code of them; round trips of every `Repr`; arbitrary bytes
//! under arbitrary identifiers never panic the decoders.

use armbus_protocol::damiao::feedback::{FeedbackRepr, MotorStatus};
use armbus_protocol::damiao::message::{DamiaoMessage, Expect, MotorIds};
use armbus_protocol::damiao::mit::{MitCommand, MitCommandRepr};
use armbus_protocol::damiao::motor::{MitScale, MotorType};
use armbus_protocol::damiao::register::{RegisterOp, RegisterReplyRepr, RegisterRequestRepr, RegisterValue};
use armbus_protocol::damiao::special::SpecialCommand;
use proptest::prelude::*;
use serde_json::Value;

fn golden() -> Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/damiao/golden.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn f(v: &Value) -> f64 {
    f64::from_bits(v.as_u64().unwrap())
}

fn bytes(v: &Value) -> Vec<u8> {
    v.as_array().unwrap().iter().map(|b| b.as_u64().unwrap() as u8).collect()
}

fn scale(v: &Value) -> MitScale {
    MitScale::of(MotorType::from_name(v["type"].as_str().unwrap()).unwrap())
}

#[test]
fn mit_commands_match_the_third_party_client_byte_for_byte() {
    let g = golden();
    let cases = g["commands"].as_array().unwrap();
    assert_eq!(cases.len(), 440);
    let mut f32_off_by_one = 0;
    for c in cases {
        let s = scale(c);
        let cmd = MitCommand {
            position_rad: f(&c["position"]),
            velocity_rad_s: f(&c["velocity"]),
            kp_nm_rad: f(&c["kp"]),
            kd_nm_s_rad: f(&c["kd"]),
            torque_nm: f(&c["torque"]),
        };
        let (repr, _) = MitCommandRepr::encode(&s, &cmd).unwrap();
        let want = bytes(&c["bytes"]);
        assert_eq!(repr.emit(1).unwrap().to_vec(), want, "{c}");
        assert_eq!(MitCommandRepr::parse(1, &want).unwrap(), repr);
        // In f32 the truncation may land one code lower or higher at a boundary, never further.
        let c32 = MitCommand {
            position_rad: cmd.position_rad as f32,
            velocity_rad_s: cmd.velocity_rad_s as f32,
            kp_nm_rad: cmd.kp_nm_rad as f32,
            kd_nm_s_rad: cmd.kd_nm_s_rad as f32,
            torque_nm: cmd.torque_nm as f32,
        };
        let (r32, _) = MitCommandRepr::encode(&s, &c32).unwrap();
        for (a, b) in [
            (r32.position, repr.position),
            (r32.velocity, repr.velocity),
            (r32.kp, repr.kp),
            (r32.kd, repr.kd),
            (r32.torque, repr.torque),
        ] {
            assert!(a.abs_diff(b) <= 1, "{c}: f32 {a} f64 {b}");
            f32_off_by_one += usize::from(a != b);
        }
    }
    eprintln!("f32 codes one off the f64 ones: {f32_off_by_one} of {}", cases.len() * 5);
}

#[test]
fn state_replies_match_the_third_party_client_bit_for_bit() {
    let g = golden();
    let cases = g["feedback"].as_array().unwrap();
    assert_eq!(cases.len(), 200);
    for c in cases {
        let s = scale(c);
        let b = bytes(&c["bytes"]);
        let r = FeedbackRepr::parse(0x11, &b).unwrap();
        assert_eq!(u64::from(r.status_raw), c["status"].as_u64().unwrap());
        assert_eq!(u64::from(r.id_nibble), c["id"].as_u64().unwrap());
        assert_eq!(
            (u64::from(r.t_mos_c), u64::from(r.t_rotor_c)),
            (c["t_mos"].as_u64().unwrap(), c["t_rotor"].as_u64().unwrap())
        );
        let v = r.decode::<f64>(&s);
        assert_eq!(v.position_rad.to_bits(), c["position"].as_u64().unwrap(), "{c}");
        assert_eq!(v.velocity_rad_s.to_bits(), c["velocity"].as_u64().unwrap(), "{c}");
        assert_eq!(v.torque_nm.to_bits(), c["torque"].as_u64().unwrap(), "{c}");
        assert_eq!(r.emit().to_vec(), b);
    }
}

fn motor_type() -> impl Strategy<Value = MotorType> {
    (0..MotorType::ALL.len()).prop_map(|i| MotorType::ALL[i])
}

proptest! {
    #[test]
    fn mit_codes_round_trip(p in any::<u16>(), v in 0u16..4096, kp in 0u16..4096, kd in 0u16..4096, t in 0u16..4096) {
        let r = MitCommandRepr { position: p, velocity: v, kp, kd, torque: t };
        match r.emit(1) {
            Ok(b) => prop_assert_eq!(MitCommandRepr::parse(1, &b), Ok(r)),
            Err(_) => prop_assert!(SpecialCommand::parse(&[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, (t & 0xFF) as u8]).is_some()),
        }
    }

    #[test]
    fn physical_values_round_trip_within_one_step(ty in motor_type(), x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0, kd in 0.0f64..5.0) {
        let s = MitScale::of(ty);
        let r = ty.ranges();
        let c = MitCommand { position_rad: x * r.p_max_rad, velocity_rad_s: y * r.v_max_rad_s, kp_nm_rad: 0.0, kd_nm_s_rad: kd, torque_nm: z * r.t_max_nm };
        let (repr, sat) = MitCommandRepr::encode(&s, &c).unwrap();
        prop_assert_eq!(sat, 0);
        let back: MitCommand<f64> = repr.decode(&s);
        // Truncation: the decoded value is at or below the value, by less than one step.
        for (a, b, step) in [
            (back.position_rad, c.position_rad, s.position.step()),
            (back.velocity_rad_s, c.velocity_rad_s, s.velocity.step()),
            (back.kd_nm_s_rad, c.kd_nm_s_rad, s.kd.step()),
            (back.torque_nm, c.torque_nm, s.torque.step()),
        ] {
            prop_assert!(a <= b + 1e-12 && b - a < step * (1.0 + 1e-9), "{} {} {}", a, b, step);
        }
    }

    #[test]
    fn feedback_and_register_frames_round_trip(b in any::<[u8; 8]>()) {
        let r = FeedbackRepr::parse(0x11, &b).unwrap();
        prop_assert_eq!(r.emit(), b);
        if let Ok(q) = RegisterRequestRepr::parse(&b) {
            if matches!(q.op, RegisterOp::Read | RegisterOp::Write) && (q.op == RegisterOp::Write || b[4..] == [0; 4]) {
                let e = q.emit();
                prop_assert_eq!(RegisterRequestRepr::parse(&e), Ok(q));
            }
        }
        if let Ok(a) = RegisterReplyRepr::parse(0x11, &b) {
            // An f32 NaN keeps its bits through the value.
            prop_assert_eq!(a.emit(), b);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(id in 0u16..0x800, len in 0usize..=64, data in any::<[u8; 64]>()) {
        let motors: Vec<MotorIds> = (1..=8).map(MotorIds::openarm).collect();
        let payload = &data[..len];
        for e in [Expect::Any, Expect::Register, Expect::Feedback] {
            let _ = DamiaoMessage::parse(&motors, id, payload, e);
        }
        let _ = MitCommandRepr::parse(id, payload);
        let _ = FeedbackRepr::parse(id, payload).map(|r| r.decode::<f32>(&MitScale::of(MotorType::Dm8009)));
        let _ = RegisterRequestRepr::parse(payload);
        let _ = SpecialCommand::parse(payload);
    }
}

#[test]
fn statuses_and_register_values() {
    assert!(MotorStatus::Overload.is_fault() && !MotorStatus::Disabled.is_fault());
    assert_eq!(RegisterValue::from_bytes(10, 1u32.to_le_bytes()), RegisterValue::U32(1));
    assert_eq!(RegisterValue::from_bytes(23, 28.0f32.to_le_bytes()), RegisterValue::F32(28.0));
}

#[test]
fn the_damiao_bus_budget() {
    use armbus_protocol::timing::budget::{budget, BudgetConfig, Profile, Role};
    use armbus_protocol::BusKind;
    let cfg =
        |kind, n, rate_hz| BudgetConfig { joints: n, rate_hz, profile: Profile::Damiao, ..BudgetConfig::new(kind) };
    // The OpenArm bus (8 motors) on CAN FD 1/5 Mbit: one command and one reply per motor, each an
    // 8-byte FD frame with bit-rate switch (147 bits worst case: 55.8 µs).
    let b = budget(&cfg(BusKind::Fd { brs: true }, 8, 565)).unwrap();
    let cyclic: Vec<_> = b.frames().filter(|f| f.is_cyclic()).collect();
    assert_eq!(cyclic.len(), 16);
    assert!(cyclic.iter().all(|f| f.payload_len == 8 && f.worst.nominal + f.worst.data == 147), "{cyclic:?}");
    let per_frame = cyclic[0].worst_us;
    assert!((b.worst_case_load - 16.0 * per_frame / b.period_us).abs() < 1e-12);
    assert!(b.feasible && b.worst_case_load <= 0.70, "{}", b.worst_case_load);
    // Commands first (ids 1..8), then the replies, each released by its own command.
    assert!(matches!(cyclic[0].role, Role::MitCommand(1)) && matches!(cyclic[8].role, Role::MitReply(1)));
    assert!(cyclic[8].jitter_us > cyclic[0].response_us.unwrap());
    // At 1 kHz the replies miss the deadline; classic CAN at 1 Mbit fits 8 motors at 272 Hz.
    assert!(!budget(&cfg(BusKind::Fd { brs: true }, 8, 1000)).unwrap().feasible);
    let c = budget(&cfg(BusKind::Classic, 8, 272)).unwrap();
    assert!(c.feasible && c.worst_case_load <= 0.70, "{}", c.worst_case_load);
    // 16 motors do not have ids on this assignment.
    assert!(budget(&cfg(BusKind::Classic, 16, 100)).is_err());
}
