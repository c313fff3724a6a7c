//! What the master makes of the state replies (`docs/protocol.md` §3.2, §4): a reply to another
//! cycle is stale even when its 4-bit counter matches, a position or velocity at the end of its
//! field is beyond every limit, and a drive that keeps clamping its torque stops the master.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::{Master, Phase, RuntimeConfig, StopReason};
use armbus_protocol::node::{FaultCode, NodeState};
use armbus_protocol::params::ParamStore;
use armbus_protocol::wire::acyclic::HeartbeatRepr;
use armbus_protocol::wire::param::{ParamOp, ParamResponseRepr};
use armbus_protocol::wire::state::StateRepr;
use armbus_protocol::{BusKind, Layout, Message, NodeId};
use nalgebra::SVector;

mod capture;
use capture::Capture;

/// What drive `j` (1-based) answers to SYNC `counter` in one cycle: (reply counter, limit bit,
/// velocity in rad/s); `None` for the usual reply.
type Answer = dyn FnMut(u64, u8, u8) -> Option<(u8, bool, f64)>;

/// Seven well-behaved drives in front of a master (parameter echoes, state machine, replies at
/// the start pose), with `answer` overriding replies cycle by cycle.
struct Bench {
    layout: Layout,
    master: Master<f64, 7>,
    bus: Capture,
    states: [NodeState; 7],
    stores: Vec<ParamStore>,
    t_us: u64,
    cycle: u64,
    q0: SVector<f64, 7>,
}

fn node(j: u8) -> NodeId {
    NodeId::new(j).unwrap()
}

impl Bench {
    fn new(velocity_limit_rad_s: f64) -> Self {
        let layout = Layout::r2(BusKind::Fd { brs: true });
        let mut model = Model::<f64, 7>::r2();
        for j in &mut model.joints {
            j.velocity_limit_rad_s = velocity_limit_rad_s;
        }
        let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0]);
        let ctl = Controller::new(model, Law::Gauss, Gains::isotropic(50.0, 0.2, 0.05));
        let reference = Reference::hold(ctl.model(), &mut Data::default(), &q0);
        let config = RuntimeConfig { gain_check: false, ..Default::default() };
        Self {
            layout,
            master: Master::new(layout, ctl, reference, config).unwrap(),
            bus: Capture::default(),
            states: [NodeState::Boot; 7],
            stores: (0..7).map(|_| ParamStore::default()).collect(),
            t_us: 0,
            cycle: 0,
            q0,
        }
    }

    fn step(&mut self, answer: &mut Answer) {
        let m = &mut self.master;
        m.start_cycle(self.t_us);
        m.flush(&mut self.bus);
        for f in std::mem::take(&mut self.bus.0) {
            match Message::from_fd_frame(&self.layout, &f).unwrap() {
                Message::Cycle { index: 0, repr } => {
                    for j in 1..=7u8 {
                        let (counter, limit, qd) =
                            answer(self.cycle, j, repr.counter).unwrap_or((repr.counter, false, 0.0));
                        let (st, _) = StateRepr::from_physical(
                            counter,
                            self.states[usize::from(j - 1)],
                            limit,
                            self.q0[usize::from(j - 1)],
                            qd,
                            0.0,
                            self.layout.measured_torque(node(j)),
                        )
                        .unwrap();
                        m.handle_frame(self.t_us, &Message::State(node(j), st).to_raw(&self.layout).unwrap());
                    }
                }
                Message::ParamRequest(n, r) => {
                    let store = &mut self.stores[usize::from(n.get() - 1)];
                    let (status, value) = match r.op {
                        ParamOp::Read => store.read(r.index),
                        ParamOp::Write => store.write(r.index, r.value, NodeState::PreOperational),
                    };
                    let resp = ParamResponseRepr { op: r.op, index: r.index, status, value };
                    m.handle_frame(self.t_us, &Message::ParamResponse(n, resp).to_raw(&self.layout).unwrap());
                }
                Message::NodeCommand(_, c) => {
                    for s in &mut self.states {
                        if let Ok(next) = s.on_command(c) {
                            *s = next;
                        }
                    }
                }
                _ => {}
            }
        }
        if self.cycle < 2 {
            for j in 1..=7u8 {
                self.states[usize::from(j - 1)] = NodeState::PreOperational;
                let hb = HeartbeatRepr { state: NodeState::Boot, fault: FaultCode::None };
                m.handle_frame(self.t_us, &Message::Heartbeat(node(j), hb).to_raw(&self.layout).unwrap());
            }
        }
        self.t_us += 1000;
        m.end_cycle(self.t_us);
        self.cycle += 1;
    }

    /// Steps with the usual replies until operational; returns the cycle it got there.
    fn operational(&mut self) -> u64 {
        while self.master.phase() != Phase::Operational {
            self.step(&mut |_, _, _| None);
            assert!(self.cycle < 500, "stuck in {:?} ({:?})", self.master.phase(), self.master.stop_reason());
        }
        self.cycle
    }
}

#[test]
fn a_reply_sixteen_cycles_old_is_stale_though_its_counter_field_matches() {
    let mut b = Bench::new(100.0);
    let at = b.operational();
    let before = b.master.diagnostics();
    // Drive 2 answers SYNC c with a reply latched at SYNC c − 16: the same 4-bit field.
    b.step(&mut move |cycle, j, c| (cycle == at && j == 2).then_some((c.wrapping_sub(16), false, 0.0)));
    let d = b.master.diagnostics();
    assert_eq!(d.stale_replies - before.stale_replies, 1);
    assert_eq!(d.held_states - before.held_states, 1, "the last valid state stands in for it");
    assert_eq!(b.master.phase(), Phase::Operational);
    // A second one in a row is beyond `hold_cycles` (1): the master stops on the missing reply.
    b.step(&mut |_, j, c| (j == 2).then_some((c.wrapping_sub(32), false, 0.0)));
    assert_eq!(b.master.stop_reason(), Some(StopReason::MissingReply { node: 2 }));
}

#[test]
fn a_velocity_at_the_end_of_its_field_is_beyond_every_limit() {
    // The default arm's model allows 100 rad/s, past the field's ±16 rad/s: only the field's end
    // can tell the master, and it does.
    let mut b = Bench::new(100.0);
    b.operational();
    b.step(&mut |_, j, c| (j == 6).then_some((c, false, 15.9)));
    assert_eq!(b.master.phase(), Phase::Operational, "15.9 rad/s fits the field");
    b.step(&mut |_, j, c| (j == 6).then_some((c, true, -40.0)));
    assert_eq!(b.master.stop_reason(), Some(StopReason::Limit { joint: 5 }));
    assert_eq!(b.master.diagnostics().limit_violations, 1);
}

#[test]
fn a_limit_inside_the_field_is_checked_as_it_is() {
    let mut b = Bench::new(2.0);
    b.operational();
    b.step(&mut |_, j, c| (j == 1).then_some((c, false, 1.9)));
    assert_eq!(b.master.phase(), Phase::Operational);
    b.step(&mut |_, j, c| (j == 1).then_some((c, false, -2.1)));
    assert_eq!(b.master.stop_reason(), Some(StopReason::Limit { joint: 0 }));
}

#[test]
fn a_drive_that_keeps_clamping_its_torque_stops_the_master() {
    let mut b = Bench::new(100.0);
    let start = b.operational();
    // 100 cycles (100 ms at 1 kHz, the default `limit_timeout_us`) are allowed and counted.
    for _ in 0..100 {
        b.step(&mut |_, j, c| (j == 3).then_some((c, true, 0.0)));
    }
    assert_eq!(b.master.phase(), Phase::Operational);
    assert_eq!(b.master.diagnostics().limited_replies, 100);
    // One clear cycle restarts the count.
    b.step(&mut |_, _, _| None);
    for _ in 0..100 {
        b.step(&mut |_, j, c| (j == 3).then_some((c, true, 0.0)));
    }
    assert_eq!(b.master.phase(), Phase::Operational);
    b.step(&mut |_, j, c| (j == 3).then_some((c, true, 0.0)));
    assert_eq!(b.master.stop_reason(), Some(StopReason::DriveLimiting { node: 3 }));
    assert!(b.cycle > start + 200);
}

#[test]
fn a_drive_of_another_protocol_version_is_not_configured() {
    let mut b = Bench::new(100.0);
    // Drive 4 speaks version 1: its protocol_version reads 1.
    b.stores[3].set_internal(
        armbus_protocol::params::ParamId::ProtocolVersion,
        armbus_protocol::params::ParamValue::U32(armbus_protocol::params::PROTOCOL_VERSION - 1),
    );
    for _ in 0..200 {
        b.step(&mut |_, _, _| None);
    }
    assert_eq!(b.master.stop_reason(), Some(StopReason::ConfigFailed { node: 4, index: 0x10 }));
    assert_eq!(b.master.phase(), Phase::Failed, "no torque was ever enabled");
}
