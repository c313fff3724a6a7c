//! The Damiao master (`armbus_firmware::runtime::damiao`) in f32 on the MCU: brought up against
//! motors answered here (each request with what a conforming motor answers), then operational
//! cycles with state replies at the held pose. Measures the instructions of an operational
//! `end_cycle` (the replies, the law with its diagonal, seven MIT commands encoded) and checks
//! that the commands carry kp 0 and a kd within its range.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::damiao::{DamiaoConfig, DamiaoMaster, DamiaoPhase};
use armbus_protocol::damiao::feedback::{Feedback, FeedbackRepr, MotorStatus};
use armbus_protocol::damiao::message::{DamiaoMessage, Expect, MotorIds};
use armbus_protocol::damiao::motor::MitScale;
use armbus_protocol::damiao::register::{RegisterOp, RegisterReplyRepr, RegisterValue, Rid, CONTROL_MODE_MIT};
use armbus_protocol::damiao::special::SpecialCommand;
use armbus_protocol::damiao::{Motor, OPENARM_V10};
use armbus_protocol::RawFrame;
use cortex_m_semihosting::hprintln;
use nalgebra::SVector;

use crate::{ticks_of, Capture, INSNS_PER_TICK};

/// What a conforming motor answers to `f` (motor `k` of `motors`, at position `q` rad).
fn answer(motors: &[Motor; 7], enabled: &mut [bool; 7], q: &[f32; 7], f: &RawFrame) -> Option<RawFrame> {
    let ids: [MotorIds; 7] = core::array::from_fn(|k| motors[k].ids);
    let m = DamiaoMessage::parse(&ids, f.raw_id() as u16, f.payload(), Expect::Any).ok()?;
    let state = |k: usize, on: bool| {
        let s = MitScale::of(motors[k].kind);
        let st = Feedback { position_rad: q[k], velocity_rad_s: 0.0f32, torque_nm: 0.0 };
        let status = if on { MotorStatus::Enabled } else { MotorStatus::Disabled };
        let r = FeedbackRepr::encode(&s, status, motors[k].ids.send, &st, (30, 30)).ok()?;
        RawFrame::new_standard(motors[k].ids.reply, &r.emit(), false, false)
    };
    match m {
        DamiaoMessage::Special { motor, command } => match command {
            SpecialCommand::Enable => {
                enabled[motor] = true;
                state(motor, true)
            }
            SpecialCommand::Disable => {
                enabled[motor] = false;
                state(motor, false)
            }
            _ => None,
        },
        DamiaoMessage::Mit { motor, .. } => state(motor, enabled[motor]),
        DamiaoMessage::RegisterRequest(r) => {
            let k = motors.iter().position(|m| m.ids.send == r.motor)?;
            let ranges = motors[k].kind.ranges();
            let value = match (r.op, r.rid) {
                (RegisterOp::Write, _) => r.value?,
                (_, x) if x == Rid::ControlMode as u8 => RegisterValue::U32(CONTROL_MODE_MIT),
                (_, x) if x == Rid::PMax as u8 => RegisterValue::F32(ranges.p_max_rad as f32),
                (_, x) if x == Rid::VMax as u8 => RegisterValue::F32(ranges.v_max_rad_s as f32),
                (_, x) if x == Rid::TMax as u8 => RegisterValue::F32(ranges.t_max_nm as f32),
                _ => RegisterValue::U32(0),
            };
            let reply = RegisterReplyRepr { motor: r.motor, op: r.op, rid: r.rid, value };
            RawFrame::new_standard(motors[k].ids.reply, &reply.emit(), false, false)
        }
        _ => None,
    }
}

/// Runs the Damiao master; prints its figures; `false` on a failure.
pub fn damiao(syst: &mut cortex_m::peripheral::SYST) -> bool {
    let motors: [Motor; 7] = core::array::from_fn(|k| OPENARM_V10[k]);
    let model = Model::<f32, 7>::r2();
    let q = [0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let q0 = SVector::<f32, 7>::from_column_slice(&q);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let ctl = Controller::new(model, Law::Gauss, Gains::paper_sim2());
    let mut m = DamiaoMaster::new(ctl, reference, DamiaoConfig::default(), motors);
    let mut enabled = [false; 7];
    let mut bus = Capture(heapless::Deque::new());
    let (mut ticks, mut measured, mut bad) = (0u32, 0u32, 0u32);
    for c in 0..120u64 {
        let t = c * 2000;
        m.start_cycle(t);
        m.flush(&mut bus);
        let operational = m.phase() == DamiaoPhase::Operational;
        while let Some(f) = bus.0.pop_front() {
            if operational && (1..=7).contains(&f.raw_id()) {
                let r = armbus_protocol::damiao::mit::MitCommandRepr::parse(f.raw_id() as u16, f.payload());
                bad += u32::from(!matches!(r, Ok(r) if r.kp == 0 && r.kd <= 4095));
            }
            if let Some(a) = answer(&motors, &mut enabled, &q, &f) {
                m.handle_frame(t + 200, &a);
            }
        }
        if operational {
            ticks += ticks_of(syst, || m.end_cycle(t + 1900));
            measured += 1;
        } else {
            m.end_cycle(t + 1900);
        }
    }
    let ok = m.phase() == DamiaoPhase::Operational && measured > 0 && bad == 0;
    hprintln!(
        "damiao: phase {:?} after 120 cycles ({} operational, {} bad commands); operational end_cycle (7 replies, Eq 20 with its diagonal, 7 MIT commands) {} instructions (mean, ±40)",
        m.phase(),
        measured,
        bad,
        ticks * INSNS_PER_TICK / measured.max(1)
    );
    ok
}
