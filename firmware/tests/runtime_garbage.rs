//! The master under garbage: random frames (any identifier, length, bytes) mixed with well-formed
//! state replies carrying random and extreme joint values, for many cycles. The runtime must stay
//! up, never panic, and every torque it puts on the bus must be finite and within the joints'
//! limits (checked by decoding the cycle frames it sends).

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::{Master, Phase, RuntimeConfig};
use armbus_protocol::node::NodeState;
use armbus_protocol::wire::acyclic::HeartbeatRepr;
use armbus_protocol::wire::param::ParamResponseRepr;
use armbus_protocol::wire::state::StateRepr;
use armbus_protocol::{BusKind, Layout, Message, NodeId, RawFrame};
use nalgebra::SVector;

mod capture;
use capture::Capture;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn f(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

#[test]
fn garbage_frames_and_values_never_put_a_bad_torque_on_the_bus() {
    let layout = Layout::r2(BusKind::Fd { brs: true });
    let mut model = Model::<f64, 7>::r2();
    for j in &mut model.joints {
        j.torque_limit_nm = 50.0;
        j.velocity_limit_rad_s = 1e9; // let wild speeds reach the law
        j.position_limits_rad = (-1e9, 1e9);
    }
    let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0]);
    let ctl = Controller::new(model, Law::Gauss, Gains::isotropic(50.0, 0.2, 0.05));
    let reference = Reference::hold(ctl.model(), &mut Data::default(), &q0);
    let config = RuntimeConfig { command_delay_periods: 1, hold_cycles: 3, ..Default::default() };
    let mut rng = Rng(20261213);
    let mut checked = 0u64;
    let mut restarts = 0;
    let node = |j: u8| NodeId::new(j).unwrap();
    'outer: for _ in 0..20 {
        let mut m = Master::new(layout, ctl, reference, config).unwrap();
        let mut bus = Capture::default();
        let mut t = 0u64;
        let mut states = [NodeState::Boot; 7];
        let mut stores: Vec<armbus_protocol::params::ParamStore> = (0..7).map(|_| Default::default()).collect();
        for cycle in 0..5000u64 {
            m.start_cycle(t);
            m.flush(&mut bus);
            // Answer like drives, most of the time: heartbeats, parameter echoes, state replies.
            for f in std::mem::take(&mut bus.0) {
                let msg = Message::from_fd_frame(&layout, &f).expect("the master sends well-formed frames");
                match msg {
                    Message::Cycle { repr, .. } => {
                        for (j, raw) in repr.torques().iter().enumerate() {
                            let tau = layout.command_torque(node(j as u8 + 1)).decode::<f64>(i32::from(*raw));
                            assert!(tau.is_finite() && tau.abs() <= 50.0 + 1e-9, "torque {tau} on the bus");
                            checked += 1;
                        }
                        for j in 1..=7u8 {
                            if rng.next().is_multiple_of(50) {
                                continue; // a lost reply now and then
                            }
                            let v = |r: &mut Rng| match r.next() % 4 {
                                0 => r.f() * 1e6,
                                1 => 0.0,
                                _ => r.f() * 3.0,
                            };
                            let (q, qd) = (v(&mut rng), v(&mut rng));
                            let (st, _) = StateRepr::from_physical(
                                repr.counter,
                                states[usize::from(j - 1)],
                                false,
                                q,
                                qd,
                                0.0,
                                layout.measured_torque(node(j)),
                            )
                            .unwrap();
                            m.handle_frame(t, &Message::State(node(j), st).to_raw(&layout).unwrap());
                        }
                    }
                    Message::ParamRequest(n, r) => {
                        let store = &mut stores[usize::from(n.get() - 1)];
                        let (status, value) = match r.op {
                            armbus_protocol::wire::param::ParamOp::Read => store.read(r.index),
                            armbus_protocol::wire::param::ParamOp::Write => {
                                store.write(r.index, r.value, NodeState::PreOperational)
                            }
                        };
                        let resp = ParamResponseRepr { op: r.op, index: r.index, status, value };
                        m.handle_frame(t, &Message::ParamResponse(n, resp).to_raw(&layout).unwrap());
                    }
                    Message::NodeCommand(_, c) => {
                        for s in &mut states {
                            if let Ok(next) = s.on_command(c) {
                                *s = next;
                            }
                        }
                    }
                    _ => {}
                }
            }
            if cycle < 3 {
                for j in 1..=7u8 {
                    states[usize::from(j - 1)] = NodeState::PreOperational;
                    let hb = HeartbeatRepr { state: NodeState::Boot, fault: armbus_protocol::node::FaultCode::None };
                    m.handle_frame(t, &Message::Heartbeat(node(j), hb).to_raw(&layout).unwrap());
                }
            }
            // Garbage.
            for _ in 0..(rng.next() % 4) {
                let len = [0usize, 1, 2, 4, 8, 16, 64][(rng.next() % 7) as usize];
                let bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
                let id = (rng.next() % 0x800) as u16;
                let fd = rng.next().is_multiple_of(2);
                if let Some(f) = RawFrame::new_standard(id, &bytes, fd, fd) {
                    m.handle_frame(t, &f);
                }
            }
            t += 1000;
            m.end_cycle(t);
            if let Some(c) = m.last_command() {
                assert!(c.torque_nm.iter().all(|x| x.is_finite() && x.abs() <= 50.0));
            }
            if matches!(m.phase(), Phase::SafeStop | Phase::Failed) && cycle > 100 {
                restarts += 1;
                continue 'outer;
            }
        }
    }
    eprintln!("{checked} torques checked on the bus, {restarts} runs ended in a safe stop");
    assert!(checked > 0);
}
