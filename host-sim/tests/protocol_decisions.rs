//! The points where `docs/protocol.md` was ambiguous or silent for an outside implementer, as
//! decided in §12 of it: each test holds the simulated drive (and, where it takes part, the
//! master or the decoder) to one decision.

use armbus_protocol::node::{FaultCode, NodeCommand, NodeState};
use armbus_protocol::params::{ParamId, ParamStatus, ParamValue};
use armbus_protocol::wire::acyclic::{EmergencyStopRepr, StopReason};
use armbus_protocol::wire::cycle::CycleRepr;
use armbus_protocol::wire::param::{ParamOp, ParamRequestRepr};
use armbus_protocol::{BusKind, Error, Layout, Message, NodeId, RawFrame, Target};
use armbus_sim::profiles::native::drive::SimDrive;
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::sim::drive::{DriveOptions, JointSense};

fn node(j: u8) -> NodeId {
    NodeId::new(j).unwrap()
}

/// A booted drive `j` of the default arm on `layout`, in pre-operational, and the time.
fn drive(j: u8, layout: &Layout) -> (SimDrive, u64) {
    let exp = layout.command_torque(node(j)).lsb_exp;
    let mut d = SimDrive::new(
        node(j),
        0,
        DriveOptions { boot_us: 1000, ..Default::default() },
        &[
            (ParamId::BusMode, ParamValue::U32(layout.kind().param_value())),
            (ParamId::TorqueLsbExp, ParamValue::I32(i32::from(exp))),
        ],
    );
    d.poll(1000, JointSense::default(), &mut Vec::new());
    assert_eq!(d.state(), NodeState::PreOperational);
    (d, 1000)
}

fn cycle(layout: &Layout, c: u8) -> Vec<RawFrame> {
    (0..layout.cycle_frames())
        .map(|k| {
            let zeros = vec![0i16; layout.torques_in_frame(k)];
            Message::Cycle { index: k as u8, repr: CycleRepr::new(c, &zeros).unwrap() }.to_raw(layout).unwrap()
        })
        .collect()
}

fn send(d: &mut SimDrive, t: u64, frames: &[RawFrame]) -> Vec<Message> {
    let mut out = Vec::new();
    for f in frames {
        d.receive(t, f, &mut out);
    }
    let l = d.layout().unwrap();
    out.iter().map(|f| Message::from_fd_frame(&l, f).unwrap()).collect()
}

fn command(d: &mut SimDrive, t: u64, c: NodeCommand) -> Vec<Message> {
    let l = d.layout().unwrap();
    send(d, t, &[Message::NodeCommand(Target::All, c).to_raw(&l).unwrap()])
}

fn param(d: &SimDrive, id: ParamId) -> u32 {
    d.params().get(id).to_bits()
}

fn operational(d: &mut SimDrive, t: u64, layout: &Layout) -> u8 {
    command(d, t, NodeCommand::Enable);
    assert_eq!(d.state(), NodeState::Operational);
    send(d, t, &cycle(layout, 10));
    10
}

#[test]
fn d1_a_drive_starts_at_torque_exponent_minus_8_and_the_master_writes_the_joints_own() {
    // §7's default is the drive's; §1.1's table is the default arm's configuration.
    let fresh = SimDrive::new(node(6), 0, DriveOptions::default(), &[]);
    assert_eq!(fresh.params().get(ParamId::TorqueLsbExp), ParamValue::I32(-8));
    let s = armbus_sim::formats::scenario::Scenario::load("bus-fd-1khz").unwrap();
    let chain = armbus_sim::rig::assemble::builtin_chain();
    let mut rig: armbus_sim::profiles::native::rig::Rig<7> =
        armbus_sim::profiles::native::rig::rig_for(&s, &chain, "gauss").unwrap();
    while rig.master.phase() != armbus_firmware::runtime::Phase::Operational {
        rig.step().unwrap();
        assert!(rig.t_us() < 2_000_000);
    }
    let layout = Layout::r2(BusKind::Fd { brs: true });
    for (j, d) in rig.sim.drives.iter().enumerate() {
        let want = layout.command_torque(NodeId::from_index(j).unwrap()).lsb_exp;
        assert_eq!(d.params().get(ParamId::TorqueLsbExp), ParamValue::I32(i32::from(want)), "J{}", j + 1);
    }
}

#[test]
fn d2_an_old_sync_counter_is_stale_and_does_not_resynchronise() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(2, &l);
    let c = operational(&mut d, t, &l);
    send(&mut d, t + 1000, &cycle(&l, c + 1));
    let e0 = param(&d, ParamId::E2eErrorCount);
    // A frame of three cycles ago arrives late: rejected, counted once …
    let replies = send(&mut d, t + 1500, &cycle(&l, c - 2));
    assert!(replies.is_empty(), "no reply to a stale SYNC: {replies:?}");
    assert_eq!(param(&d, ParamId::E2eErrorCount), e0 + 1);
    // … and the next frame in sequence is taken as usual (a jump would have cost a second one).
    let replies = send(&mut d, t + 2000, &cycle(&l, c + 2));
    assert!(matches!(replies[..], [Message::State(_, s)] if s.counter == c + 2), "{replies:?}");
    assert_eq!(param(&d, ParamId::E2eErrorCount), e0 + 1);
    assert_eq!(d.state(), NodeState::Operational);
}

#[test]
fn d2_outside_operational_a_master_started_again_is_taken_at_once() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(2, &l);
    // A first master cycles the drive in pre-operational up to counter 90, and stops.
    for c in 80..=90u8 {
        send(&mut d, t + u64::from(c) * 1000, &cycle(&l, c));
    }
    let e0 = param(&d, ParamId::E2eErrorCount);
    // A new one starts again at 0: answered at once, nothing rejected.
    let replies = send(&mut d, t + 200_000, &cycle(&l, 0));
    assert!(matches!(replies[..], [Message::State(_, s)] if s.counter == 0), "{replies:?}");
    let replies = send(&mut d, t + 201_000, &cycle(&l, 1));
    assert!(matches!(replies[..], [Message::State(_, s)] if s.counter == 1), "{replies:?}");
    assert_eq!(param(&d, ParamId::E2eErrorCount), e0);
}

#[test]
fn d3_lost_cycles_are_a_parameter() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(2, &l);
    let c = operational(&mut d, t, &l);
    assert_eq!(param(&d, ParamId::LostCycles), 0);
    send(&mut d, t + 2000, &cycle(&l, c + 2)); // c + 1 lost
    assert_eq!(param(&d, ParamId::LostCycles), 1);
    assert_eq!(d.state(), NodeState::Operational);
}

#[test]
fn d4_a_classic_frame_of_another_cycle_counts_even_without_this_drives_torque() {
    let l = Layout::r2(BusKind::Classic);
    let (mut d, t) = drive(1, &l); // J1's torque is in frame 0 only
    let c = operational(&mut d, t, &l);
    let e0 = param(&d, ParamId::E2eErrorCount);
    let sync = cycle(&l, c + 1);
    send(&mut d, t + 1000, &sync[..1]);
    // Frame 2 (J7's) with another counter than the SYNC's: out of cycle, an e2e error.
    let wrong = Message::Cycle { index: 2, repr: CycleRepr::new(c + 5, &[0]).unwrap() }.to_raw(&l).unwrap();
    send(&mut d, t + 1000, &[wrong]);
    assert_eq!(param(&d, ParamId::E2eErrorCount), e0 + 1);
    // It counts towards e2e_error_limit (3 in a row): two more and the drive stops.
    send(&mut d, t + 1000, &[wrong, wrong]);
    assert_eq!(d.state(), NodeState::SafeState);
    assert_eq!(param(&d, ParamId::ActiveFault), FaultCode::EndToEnd as u32);
}

#[test]
fn d5_reset_fault_keeps_the_counters_reset_node_clears_them() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(3, &l);
    operational(&mut d, t, &l);
    let junk = RawFrame::new_standard(0x080, &[0xAA; 16], true, true).unwrap();
    send(&mut d, t + 100, &[junk, junk, junk]); // three e2e errors: safe state
    assert_eq!(d.state(), NodeState::SafeState);
    let (m, e) = (param(&d, ParamId::MalformedCount), param(&d, ParamId::E2eErrorCount));
    assert_eq!((m, e), (3, 3));
    command(&mut d, t + 200, NodeCommand::ResetFault);
    assert_eq!(d.state(), NodeState::PreOperational);
    assert_eq!((param(&d, ParamId::MalformedCount), param(&d, ParamId::E2eErrorCount)), (3, 3));
    assert_eq!(param(&d, ParamId::ActiveFault), 0);
    command(&mut d, t + 300, NodeCommand::ResetNode);
    d.poll(t + 300 + 1_000_000, JointSense::default(), &mut Vec::new());
    assert_eq!((param(&d, ParamId::MalformedCount), param(&d, ParamId::E2eErrorCount)), (0, 0));
}

#[test]
fn d6_an_emergency_stop_in_safe_state_is_reported_again_in_fault_it_is_not() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(4, &l);
    let estop =
        Message::EmergencyStop(EmergencyStopRepr { reason: StopReason::Operator, source: 0 }).to_raw(&l).unwrap();
    command(&mut d, t, NodeCommand::GoSafe);
    assert_eq!(d.state(), NodeState::SafeState);
    let out = send(&mut d, t + 100, &[estop]);
    assert!(
        matches!(out[..], [Message::Fault(_, f)] if f.code == FaultCode::EmergencyStop && f.state == NodeState::SafeState),
        "{out:?}"
    );
    assert_eq!(param(&d, ParamId::ActiveFault), FaultCode::EmergencyStop as u32);
    // In fault (here an internal fault), the stop changes nothing and sends nothing.
    d.detect_fault(FaultCode::OverTemperature, &mut Vec::new());
    assert_eq!(d.state(), NodeState::Fault);
    let out = send(&mut d, t + 200, &[estop]);
    assert!(out.is_empty(), "{out:?}");
    assert_eq!(param(&d, ParamId::ActiveFault), FaultCode::OverTemperature as u32);
}

#[test]
fn d7_go_safe_in_fault_is_ignored_and_the_heartbeat_keeps_the_fault() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(4, &l);
    d.detect_fault(FaultCode::Encoder, &mut Vec::new());
    let out = command(&mut d, t + 100, NodeCommand::GoSafe);
    assert!(out.is_empty());
    assert_eq!(d.state(), NodeState::Fault);
    let mut hb = Vec::new();
    d.poll(t + 1_000_000, JointSense::default(), &mut hb);
    let hb: Vec<Message> = hb.iter().map(|f| Message::from_fd_frame(&l, f).unwrap()).collect();
    assert!(
        hb.iter().any(
            |m| matches!(m, Message::Heartbeat(_, h) if h.state == NodeState::Fault && h.fault == FaultCode::Encoder)
        ),
        "{hb:?}"
    );
}

#[test]
fn d8_parameter_edge_cases() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(5, &l);
    let ask = |d: &mut SimDrive, op, id: ParamId, value: u32| {
        let req = ParamRequestRepr { op, index: id as u8, value };
        match send(d, t, &[Message::ParamRequest(node(5), req).to_raw(&l).unwrap()])[..] {
            [Message::ParamResponse(_, r)] => (r.status, r.value),
            ref other => panic!("{other:?}"),
        }
    };
    // A read's value field is ignored: the answer is the parameter's value.
    let limit = param(&d, ParamId::TorqueLimit);
    assert_eq!(ask(&mut d, ParamOp::Read, ParamId::TorqueLimit, 0xDEAD_BEEF), (ParamStatus::Ok, limit));
    // position_min must stay below position_max (either write that would break it is refused).
    let max = param(&d, ParamId::PositionMax);
    let above = ParamValue::F32(f32::from_bits(max) + 0.5).to_bits();
    assert_eq!(ask(&mut d, ParamOp::Write, ParamId::PositionMin, above).0, ParamStatus::OutOfRange);
    let min = param(&d, ParamId::PositionMin);
    assert_eq!(ask(&mut d, ParamOp::Write, ParamId::PositionMax, min).0, ParamStatus::OutOfRange);
    assert_eq!(ask(&mut d, ParamOp::Write, ParamId::PositionMax, ParamValue::F32(1.0).to_bits()).0, ParamStatus::Ok);
    // joint_count below the drive's own node id leaves it no slot: refused.
    assert_eq!(ask(&mut d, ParamOp::Write, ParamId::JointCount, 4).0, ParamStatus::OutOfRange);
    assert_eq!(ask(&mut d, ParamOp::Write, ParamId::JointCount, 5).0, ParamStatus::Ok);
}

#[test]
fn d10_an_acyclic_frame_in_fd_format_is_malformed_on_either_bus() {
    for kind in [BusKind::Fd { brs: true }, BusKind::Classic] {
        let l = Layout::r2(kind);
        let hb = [0x02u8, 0x00];
        assert_eq!(Message::parse(&l, 0x703, &hb, true), Err(Error::WrongFormat { id: 0x703, fd_required: false }));
        let (mut d, t) = drive(3, &l);
        let m0 = param(&d, ParamId::MalformedCount);
        let req = RawFrame::new_standard(0x283, &[1, 1, 0, 0, 0, 0, 0, 0], true, false).unwrap();
        assert!(send(&mut d, t, &[req]).is_empty(), "an FD parameter request is not answered");
        assert_eq!(param(&d, ParamId::MalformedCount), m0 + 1);
    }
}

#[test]
fn d11_the_watchdog_trips_at_exactly_its_periods_from_the_last_accepted_command() {
    let l = Layout::r2(BusKind::Fd { brs: true });
    let (mut d, t) = drive(2, &l);
    let c = operational(&mut d, t, &l);
    let t_last = t + 1000;
    send(&mut d, t_last, &cycle(&l, c + 1));
    // watchdog_cycles 3 × control_period 1000 µs, no rounding: 2 999 µs later still operational …
    d.poll(t_last + 2999, JointSense::default(), &mut Vec::new());
    assert_eq!(d.state(), NodeState::Operational);
    // … 3 000 µs later the watchdog has fired, with the whole periods elapsed as its detail.
    let mut out = Vec::new();
    d.poll(t_last + 3000, JointSense::default(), &mut out);
    assert_eq!(d.state(), NodeState::SafeState);
    let m: Vec<Message> = out.iter().map(|f| Message::from_fd_frame(&l, f).unwrap()).collect();
    assert!(matches!(m[..], [Message::Fault(_, f)] if f.code == FaultCode::Watchdog && f.detail == 3), "{m:?}");
}
